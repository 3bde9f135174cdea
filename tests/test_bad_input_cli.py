"""Ordinary user errors on the command line: one `bbh <cmd>: error: ...` line naming the argument or
file, exit status 2, never a traceback (issue 14). Each row is a reproduction from the issue."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from bbh.cli import main

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "scenes"
ICO_PLY = SCENES / "assets" / "icosahedron.ply"
SENSOR = ('<sensor type="perspective"><transform name="to_world"><lookat origin="0,0,5" target="0,0,0" '
          'up="0,1,0"/></transform><sampler type="independent"><integer name="sample_count" value="$spp"/>'
          '</sampler><film type="hdrfilm"><integer name="width" value="$res"/><integer name="height" '
          'value="$res"/></film></sensor>')


def scene_text(body: str, root: str = "scene", sensor: bool = True) -> str:
    return (f'<{root} version="3.0.0"><default name="spp" value="2"/><default name="res" value="8"/>'
            f'<default name="max_depth" value="3"/>{SENSOR if sensor else ""}{body}</{root}>')


PATH = '<integrator type="path"><integer name="max_depth" value="$max_depth"/></integrator>'
ICO = f'<shape type="ply" id="ico"><string name="filename" value="{ICO_PLY}"/></shape>'


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    rng = __import__("numpy").random.default_rng(0)
    (d / "garbage.ply").write_bytes(bytes(rng.integers(0, 256, 300, dtype="uint8")))
    (d / "garbage.obj").write_bytes(bytes(rng.integers(0, 256, 300, dtype="uint8")))
    texts = {
        "ok": scene_text(PATH + ICO),
        "plyg": scene_text('<shape type="ply" id="g"><string name="filename" value="garbage.ply"/></shape>'),
        "objg": scene_text('<shape type="obj" id="g"><string name="filename" value="garbage.obj"/></shape>'),
        "nosensor": scene_text(ICO, sensor=False),
        "root": scene_text(ICO, root="shape"),
        "typo": scene_text('<integrator type="pth"/>' + ICO),
        "bsdftypo": scene_text('<shape type="sphere"><bsdf type="difuse"/></shape>'),
        "volpath": scene_text('<integrator type="volpath"/>' + ICO),
        "badtrav": scene_text('<integrator type="bbh_path"><string name="traversal" value="sideways"/>'
                              '</integrator>' + ICO),
        "badbool": scene_text('<integrator type="bbh_path"><string name="robust" value="no"/></integrator>' + ICO),
        "badhide": scene_text('<integrator type="bbh_path"><string name="hide_emitters" value="yes"/>'
                              '</integrator>' + ICO),
        "unknown": scene_text('<integrator type="bbh_path"><string name="counters" value="no"/></integrator>' + ICO),
        "empty": "",
        "text": "hello, not XML",
    }
    for name, t in texts.items():
        (d / f"{name}.xml").write_text(t)
    (d / "afile").write_text("x")
    (d / "adir").mkdir()
    (d / "foreign").mkdir()
    (d / "foreign" / "README.md").write_text("my notes")
    return d


def run_cli(argv, capfd):
    rc = main([str(a) for a in argv])
    out, err = capfd.readouterr()
    return rc, out, err


def assert_one_line_error(rc, out, err, command, *needles):
    text = out + err
    assert "Traceback" not in text, text
    assert rc == 2, text
    lines = [l for l in err.splitlines() if l.startswith(f"bbh {command}: error: ")]
    assert len(lines) == 1, err
    for n in needles:
        assert n in lines[0], lines[0]


# (argv with {d} for the fixture folder, words the error line must contain)
RENDER_CASES = [
    (["{d}/adir"], ["adir", "is a directory"]),
    (["{d}/absent.xml"], ["absent.xml", "not found"]),
    (["{d}/empty.xml"], ["empty.xml", "not a Mitsuba XML scene"]),
    (["{d}/text.xml", "--res", "8"], ["text.xml", "not a Mitsuba XML scene"]),
    (["{d}/root.xml"], ["root.xml", "<shape>", "<scene>"]),
    (["{d}/nosensor.xml"], ["nosensor.xml", "no <sensor>"]),
    (["{d}/typo.xml"], ["Plugin \"pth\" not found"]),
    (["{d}/bsdftypo.xml"], ["Plugin \"difuse\" not found"]),
    (["{d}/ok.xml", "-D", "max_depth=abc"], ["ok.xml", "max_depth='abc'", "expected an integer"]),
    (["{d}/ok.xml", "-D", "nothere=3"], ["-D nothere", "$nothere"]),
    (["{d}/ok.xml", "-D", "=3"], ["-D expects name=value"]),
    (["{d}/plyg.xml"], ["garbage.ply", "invalid PLY header"]),
    (["{d}/objg.xml"], ["objg.xml", "obj"]),
    (["{d}/badtrav.xml"], ["traversal='sideways'"]),
    (["{d}/badbool.xml"], ["robust='no'", "boolean"]),
    (["{d}/badhide.xml"], ["badhide.xml", "hide_emitters", "boolean"]),
    (["{d}/volpath.xml"], []),  # no bbh_ twin: renders with volpath over bbh shapes (the plugin route)
    (["{d}/unknown.xml"], ["unknown.xml", "unreferenced property", "counters"]),
    (["{d}/ok.xml", "--spp", "0"], ["--spp", "at least 1"]),
    (["{d}/ok.xml", "--spp", "-1"], ["--spp", "at least 1"]),
    (["{d}/ok.xml", "--res", "0"], ["--res", "at least 1"]),
    (["{d}/ok.xml", "--seed", "-1"], ["--seed"]),
    (["{d}/ok.xml", "--seed", str(10**20)], ["--seed"]),
    (["{d}/ok.xml", "-o", "{d}/img.png"], ["img.png", ".exr"]),
    (["{d}/ok.xml", "-o", "{d}/noext"], ["noext", ".exr"]),
    (["{d}/ok.xml", "-o", "{d}/adir"], ["adir", ".exr"]),
    (["{d}/ok.xml", "-o", "{d}/x.exr/"], []),  # a trailing slash: Path drops it, x.exr is written
    (["{d}/ok.xml", "-o", "{d}/adir.exr"], []),
    (["{d}/ok.xml", "-o", "{d}/afile/x.exr"], ["afile", "is a file"]),
    (["{d}/ok.xml", "--res", "20000", "--spp", "1"], ["20000x20000", "GiB", "available"]),
]


@pytest.mark.parametrize("argv,needles", RENDER_CASES, ids=[" ".join(c[0]).replace("{d}/", "") for c in RENDER_CASES])
def test_render_errors(files, capfd, argv, needles, tmp_path):
    argv = ["render"] + [a.format(d=files) for a in argv]
    if "-o" not in argv:
        argv += ["-o", str(tmp_path / "out.exr")]
    if not needles:  # rows that must render (the path is fine)
        (files / "adir.exr").mkdir(exist_ok=True) if argv[-1].endswith("adir.exr") else None
        rc, out, err = run_cli(argv, capfd)
        assert "Traceback" not in out + err
        if argv[-1].endswith("adir.exr"):
            assert_one_line_error(rc, out, err, "render", "adir.exr", "is a directory")
        else:
            assert rc == 0, err
        return
    before = snapshot(files, tmp_path)
    assert_one_line_error(*run_cli(argv, capfd), "render", *needles)
    assert snapshot(files, tmp_path) == before  # no file touched


def test_render_output_in_read_only_folder(files, capfd):
    if os.geteuid() == 0:
        pytest.skip("root writes into read-only folders")
    ro = files / "ro"
    ro.mkdir(exist_ok=True)
    ro.chmod(0o555)
    try:
        assert_one_line_error(*run_cli(["render", files / "ok.xml", "-o", ro / "x.exr"], capfd), "render",
                              "not writable")
    finally:
        ro.chmod(0o755)


def test_render_cuda_variant_without_gpu(files, capfd, tmp_path):
    rc, out, err = run_cli(["render", files / "ok.xml", "--variant", "cuda_ad_rgb", "-o", tmp_path / "c.exr"], capfd)
    assert "Traceback" not in out + err
    if rc != 0:  # no GPU here: a clear error naming the variant
        assert_one_line_error(rc, out, err, "render", "cuda_ad_rgb")


@pytest.mark.parametrize("integrator", ["bbh_path", "path"])
def test_scene_spp_zero_is_refused_not_sigfpe(files, tmp_path, integrator):
    """-D spp=0 on a scene whose sampler reads $spp killed the process with SIGFPE (exit 136)
    inside mi.render, with Mitsuba's own path too; run in a child process so a crash cannot
    take the test session down."""
    r = subprocess.run([sys.executable, "-m", "bbh.cli", "render", str(files / "ok.xml"), "-D", "spp=0",
                        "--integrator", integrator, "-o", str(tmp_path / "z.exr")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stdout + r.stderr
    assert "sample_count 0" in r.stderr


def test_debug_flag_and_environment_show_the_traceback(files, capfd, monkeypatch):
    with pytest.raises(ValueError, match="at least 1"):
        main(["render", str(files / "ok.xml"), "--spp", "0", "--debug"])
    with pytest.raises(ValueError, match="at least 1"):
        main(["--debug", "render", str(files / "ok.xml"), "--spp", "0"])
    monkeypatch.setenv("BBH_DEBUG", "1")
    with pytest.raises(ValueError, match="at least 1"):
        main(["render", str(files / "ok.xml"), "--spp", "0"])
    capfd.readouterr()


def test_cli_entry_point_prints_no_traceback(files):
    r = subprocess.run([sys.executable, "-m", "bbh.cli", "render", str(files / "adir")], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "is a directory" in r.stderr


DIFF_CASES = [
    (["{d}/ok.xml", "--seed", "-1"], ["--seed"]),
    (["{d}/ok.xml", "--res", "4"], ["--res", "at least 8"]),
    (["{d}/ok.xml", "--replicates", "1"], ["--replicates"]),
    (["{d}/ok.xml", "--out", "{d}/afile"], ["afile", "is a file"]),
    (["{d}/adir"], ["adir", "is a directory"]),
]


@pytest.mark.parametrize("argv,needles", DIFF_CASES, ids=[" ".join(c[0]).replace("{d}/", "") for c in DIFF_CASES])
def test_diff_errors(files, capfd, argv, needles, tmp_path):
    argv = [a.format(d=files) for a in argv]
    if "--out" not in argv:
        argv += ["--out", tmp_path / "diff"]
    assert_one_line_error(*run_cli(["diff", *argv], capfd), "diff", *needles)


def test_diff_of_a_scene_without_twin_says_what_it_compared(files, tmp_path):
    """volpath has no bbh_ twin: the diff compares volpath over both tracers and says that the
    bbh_* comparisons were left out, instead of passing on integrators the scene does not use."""
    import json

    from bbh.cli import main

    out = tmp_path / "diff"
    rc = main(["diff", str(files / "volpath.xml"), "--res", "8", "--spp", "2", "--replicates", "2",
               "--random-rays", "64", "--out", str(out), "--json"])
    summary = json.loads((out / "summary.json").read_text())
    assert rc == 0 and summary["passed"]
    assert "no bbh_ twin of volpath" in summary["compared"]
    assert list(summary["images"]) == ["volpath over bbh shapes vs over Mitsuba's meshes (same seed)"]


BENCH_CASES = [
    (["--threads", "-1"], ["--threads"]),
    (["--threads", "100000"], ["--threads"]),
    (["--repeats", "0", "--throughput"], ["--repeats"]),
    (["--rays", str(10**20)], ["--rays"]),
    (["--rays", "0"], ["--rays"]),
    (["--seed", str(10**20)], ["--seed"]),
    (["--seed", "-1"], ["--seed"]),
    (["--leaf-size", str(10**10)], ["--leaf-size"]),
    (["--leaf-size", "0"], ["--leaf-size"]),
    (["--sah-cost", "nan"], ["--sah-cost"]),
    (["--builders", "median,nope", "--table"], ["nope"]),
]


@pytest.mark.parametrize("argv,needles", BENCH_CASES, ids=[" ".join(c[0]) for c in BENCH_CASES])
def test_bench_errors(capfd, argv, needles):
    assert_one_line_error(*run_cli(["bench", "--rays", "1000", *argv] if "--rays" not in argv else
                                   ["bench", *argv], capfd), "bench", *needles)


@pytest.mark.parametrize("argv", [["--rays", "1e20"], ["--seed", "1e20"], ["--threads", "x"]])
def test_bench_non_integers_are_argparse_errors(capfd, argv):
    with pytest.raises(SystemExit) as e:
        main(["bench", *argv])
    out, err = capfd.readouterr()
    assert e.value.code == 2 and "Traceback" not in out + err and "invalid int value" in err


def test_report_out_is_an_existing_file(files, capfd):
    assert_one_line_error(*run_cli(["report", "--quick", "--out", files / "afile", "--sections", "article"], capfd),
                          "report", "afile", "is a file")


def test_report_refuses_a_folder_it_did_not_write(files, capfd):
    before = (files / "foreign" / "README.md").read_text()
    assert_one_line_error(*run_cli(["report", "--quick", "--out", files / "foreign", "--sections", "article"], capfd),
                          "report", "foreign", "--force")
    assert (files / "foreign" / "README.md").read_text() == before


@pytest.mark.parametrize("sections", [",", " , ", ""])
def test_report_sections_naming_nothing(files, capfd, tmp_path, sections):
    assert_one_line_error(*run_cli(["report", "--quick", "--out", tmp_path / "r", "--sections", sections], capfd),
                          "report", "--sections")


def test_report_unknown_section(capfd, tmp_path):
    assert_one_line_error(*run_cli(["report", "--quick", "--out", tmp_path / "r", "--sections", "nope"], capfd),
                          "report", "nope")


@pytest.mark.parametrize("argv,needles", [(["--rays", "0"], ["--rays"]), (["--rays", "-5"], ["--rays"]),
                                          (["--tracers", "nope"], ["nope"]), (["--seed", "-1"], ["--seed"])])
def test_stability_errors(capfd, argv, needles):
    assert_one_line_error(*run_cli(["stability", "--case", "quad_diagonal", *argv], capfd), "stability", *needles)


def test_nanobind_signature_dump_is_reduced_to_one_line(capfd, monkeypatch):
    """A value that slips past the checks into C++ gives nanobind's many-line signature dump:
    the CLI prints its first line only."""
    from bbh import _core
    from bbh.cli import bench as bench_cli

    def call_with_bad_type(args):
        _core.article_rays(-1, 0, 0.0, 0.0, 0.0, 1.0, None, None, 0)

    monkeypatch.setattr(bench_cli, "run", call_with_bad_type)
    rc, out, err = run_cli(["bench", "--rays", "10"], capfd)
    assert_one_line_error(rc, out, err, "bench", "incompatible function arguments")
    assert len(err.splitlines()) == 1


# -- issue 24 ---------------------------------------------------------------------------------------
def snapshot(*folders) -> dict:
    """Every file under the folders: (size, mtime, bytes) by path; links as their target."""
    import os

    out = {}
    for folder in folders:
        for p in sorted(Path(folder).rglob("*")):
            if p.is_symlink():
                out[str(p)] = ("link", os.readlink(p))
            elif p.is_file():
                out[str(p)] = (p.stat().st_size, p.stat().st_mtime_ns, p.read_bytes())
            elif p.is_dir():
                out[str(p)] = "dir"
    return out


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """A scene that reads an environment map, a bitmap texture and an included file (which names
    a texture of its own), with links to them; and a user's photo.png."""
    import os
    import shutil

    d = tmp_path_factory.mktemp("inputs")
    (d / "assets").mkdir()
    shutil.copy(SCENES / "assets" / "sky.exr", d / "assets" / "sky.exr")
    from bbh.mitsuba.image_files import write_png

    import numpy as np

    write_png(np.full((4, 4, 3), 0.5, np.float32), d / "tex.png")
    write_png(np.full((4, 4, 3), 0.2, np.float32), d / "assets" / "inc_tex.png")
    (d / "part.xml").write_text('<scene version="3.0.0"><bsdf type="diffuse" id="incbsdf"><texture type="bitmap" '
                                'name="reflectance"><string name="filename" value="assets/inc_tex.png"/></texture>'
                                '</bsdf></scene>')
    (d / "reads.xml").write_text(scene_text(
        '<default name="texture" value="tex.png"/>' + PATH + '<include filename="part.xml"/>'
        f'<shape type="ply"><string name="filename" value="{ICO_PLY}"/><ref id="incbsdf"/></shape>'
        '<shape type="rectangle"><transform name="to_world"><translate z="-2"/></transform><bsdf type="diffuse">'
        '<texture type="bitmap" name="reflectance"><string name="filename" value="$texture"/></texture></bsdf></shape>'
        '<emitter type="envmap"><string name="filename" value="assets/sky.exr"/></emitter>'))
    os.symlink("assets/sky.exr", d / "link.exr")
    os.symlink("assets", d / "alink")
    os.link(d / "assets" / "sky.exr", d / "hard.exr")
    (d / "photo.png").write_bytes(b"\x89PNG\r\n\x1a\nthe user's own photo")
    return d


# (argv with {d} for the fixture folder, words the error line must contain)
INPUT_CASES = [
    (["-o", "{d}/assets/sky.exr"], ["the scene reads", "sky.exr", "envmap"]),
    (["-o", "{d}/tex.exr"], ["the scene reads", "tex.png", "bitmap"]),  # named through $texture
    (["-o", "{d}/assets/inc_tex.exr"], ["the scene reads", "inc_tex.png", "part.xml"]),
    (["-o", "{d}/link.exr"], ["the scene reads", "link.exr", "that is", "sky.exr"]),
    (["-o", "{d}/alink/sky.exr"], ["the scene reads", "alink/sky.exr"]),
    (["-o", "{d}/hard.exr"], ["the scene reads", "hard.exr"]),
    (["-o", "{d}/fresh.exr", "-D", "texture=assets/inc_tex.png"], []),  # nothing in the way: renders
    (["-o", "{d}/photo.exr"], ["photo.png", "not written by bbh", "--force"]),
    (["-o", "{d}/assets/sky.exr", "--force"], ["the scene reads"]),  # --force never overrides this one
]


@pytest.mark.parametrize("argv,needles", INPUT_CASES, ids=[" ".join(c[0]).replace("{d}/", "") for c in INPUT_CASES])
def test_render_never_overwrites_what_it_must_not(inputs, capfd, argv, needles):
    argv = ["render", inputs / "reads.xml"] + [a.format(d=inputs) for a in argv]
    before = snapshot(inputs)
    rc, out, err = run_cli(argv, capfd)
    if not needles:
        assert rc == 0, err
        for f in ("fresh.exr", "fresh.png"):
            (inputs / f).unlink()
        assert snapshot(inputs) == before
        return
    assert_one_line_error(rc, out, err, "render", *needles)
    assert snapshot(inputs) == before  # no file touched


def test_render_replaces_only_images_bbh_wrote(inputs, capfd, tmp_path, monkeypatch):
    from bbh.image_marks import written_by_bbh

    scene = inputs / "reads.xml"
    photo = tmp_path / "photo.png"
    photo.write_bytes(b"mine")
    assert_one_line_error(*run_cli(["render", scene, "-o", tmp_path / "photo.exr"], capfd), "render", "--force")
    assert photo.read_bytes() == b"mine" and not (tmp_path / "photo.exr").exists()
    assert run_cli(["render", scene, "-o", tmp_path / "photo.exr", "--force"], capfd)[0] == 0
    assert written_by_bbh(photo) and written_by_bbh(tmp_path / "photo.exr")
    # bbh's own PNG and EXR: replaced without --force.
    first = photo.read_bytes()
    assert run_cli(["render", scene, "-o", tmp_path / "photo.exr", "--seed", "5"], capfd)[0] == 0
    assert written_by_bbh(photo) and photo.read_bytes() != first
    # Without -o, the EXR is not the user's choice either: out/<scene>.exr must be bbh's.
    monkeypatch.chdir(tmp_path)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "reads.exr").write_bytes(b"someone else's")
    assert_one_line_error(*run_cli(["render", scene], capfd), "render", "reads.exr", "not written by bbh")
    assert (tmp_path / "out" / "reads.exr").read_bytes() == b"someone else's"
    # The user named -o: the EXR itself may be replaced, the PNG beside it only if bbh's.
    (tmp_path / "named.exr").write_bytes(b"old render")
    assert run_cli(["render", scene, "-o", tmp_path / "named.exr"], capfd)[0] == 0
    assert written_by_bbh(tmp_path / "named.exr")


def test_image_marks_read_headers_only(tmp_path):
    from bbh.image_marks import exr_strings, png_text, written_by_bbh

    (tmp_path / "short.png").write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00")
    (tmp_path / "junk.exr").write_bytes(b"\x76\x2f\x31\x01\x02\x00\x00\x00name\x00string\x00\xff\xff\xff\x7f")
    (tmp_path / "text.png").write_text("not an image")
    for name in ("short.png", "junk.exr", "text.png", "absent.png"):
        assert not written_by_bbh(tmp_path / name)
    assert png_text(tmp_path / "short.png") == {} and exr_strings(tmp_path / "junk.exr") == {}


@pytest.fixture(scope="module")
def scenes10(tmp_path_factory):
    d = tmp_path_factory.mktemp("errors10")
    (d / "nofaces.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                                    b"property float z\nelement face 0\nproperty list uchar int vertex_indices\n"
                                    b"end_header\n0 0 0\n1 0 0\n0 1 0\n")
    (d / "binary.obj").write_bytes(bytes(__import__("numpy").random.default_rng(5).integers(0, 256, 512, "uint8")))
    (d / "curve.txt").write_text("-1 0 0 0.1\n-0.4 0.5 0 0.1\n0.4 -0.5 0 0.1\n1 0 0 0.1\n")
    light = '<emitter type="constant"/>'
    texts = {
        "ok": scene_text(PATH + ICO + light),
        "nofaces": scene_text('<shape type="ply" id="flat"><string name="filename" value="nofaces.ply"/></shape>' + light),
        "binobj": scene_text('<shape type="obj" id="b"><string name="filename" value="binary.obj"/></shape>' + light),
        "noshapes": scene_text(light),
        "spheres": scene_text('<shape type="sphere"/><shape type="disk"/>' + light),
        "curve": scene_text('<shape type="bsplinecurve" id="hair"><string name="filename" value="curve.txt"/></shape>'
                            + ICO + light),
    }
    for name, t in texts.items():
        (d / f"{name}.xml").write_text(t)
    return d


DIFF_SMALL = ["--res", "8", "--spp", "2", "--replicates", "2", "--random-rays", "64"]
ERROR10_CASES = [
    (["render", "{d}/nofaces.xml"], ["nofaces.ply", "3 vertices but no faces"]),
    (["render", "{d}/nofaces.xml", "--integrator", "bbh_path"], ["nofaces.ply", "no faces"]),
    (["diff", "{d}/nofaces.xml", *DIFF_SMALL], ["nofaces.ply", "no faces"]),
    (["render", "{d}/ok.xml", "-D", "res=0"], ["film is 0x0", "$res"]),
    (["render", "{d}/ok.xml", "-D", "res=0", "--integrator", "bbh_path"], ["film is 0x0"]),
    (["render", "{d}/binobj.xml"], ["binary.obj", "not a text OBJ"]),
    (["diff", "{d}/noshapes.xml", *DIFF_SMALL], ["noshapes.xml", "no shapes"]),
    (["diff", "{d}/spheres.xml", *DIFF_SMALL], ["no triangle meshes", "Sphere, Disk", "the BBH would trace nothing"]),
    (["diff", "{d}/curve.xml", *DIFF_SMALL], ["curve.xml", "BSplineCurve 'hair'", "cannot trace it"]),
    (["render", "{d}/curve.xml", "--integrator", "bbh_direct"], ["BSplineCurve 'hair'", "cannot trace it"]),
    (["bench", "--mesh", "ico", "--rays", "1000000000000"], ["--rays 1,000,000,000,000", "more than"]),
    (["bench", "--mesh", "ico", "--rays", "3000000000"], ["--rays 3,000,000,000", "more than"]),
    (["stability", "--rays", "20000000"], ["--rays 20,000,000", "more than"]),
    (["diff", "{d}/ok.xml", "--random-rays", "5000000000"], ["--random-rays", "more than"]),
]


@pytest.mark.parametrize("argv,needles", ERROR10_CASES, ids=[" ".join(c[0]).replace("{d}/", "") for c in ERROR10_CASES])
def test_errors_name_their_cause(scenes10, capfd, tmp_path, monkeypatch, argv, needles):
    monkeypatch.chdir(tmp_path)  # default outputs (out/...) land here, and must not appear
    argv = [a.format(d=scenes10) for a in argv]
    if argv[0] == "render":
        argv += ["-o", str(tmp_path / "o.exr")]
    if argv[0] == "diff":
        argv += ["--out", str(tmp_path / "diff")]
    before = snapshot(scenes10)
    assert_one_line_error(*run_cli(argv, capfd), argv[0], *needles)
    assert snapshot(scenes10) == before and not list(tmp_path.iterdir())


def test_throughput_rays_that_cannot_fit_in_memory(capfd, monkeypatch):
    from bbh import resources

    monkeypatch.setattr(resources, "available_memory", lambda: 2 * 2**30)
    assert_one_line_error(*run_cli(["bench", "--throughput", "--rays", "20000000"], capfd), "bench",
                          "--rays 20,000,000", "GiB", "available")


@pytest.mark.parametrize("value", ["false", "no", "off", "0", "", "FALSE"])
def test_bbh_debug_off_words_mean_off(files, capfd, monkeypatch, value):
    monkeypatch.setenv("BBH_DEBUG", value)
    assert_one_line_error(*run_cli(["render", files / "ok.xml", "--spp", "0"], capfd), "render", "--spp")


@pytest.mark.parametrize("value", ["yes", "on", "TRUE"])
def test_bbh_debug_on_words_mean_on(files, capfd, monkeypatch, value):
    monkeypatch.setenv("BBH_DEBUG", value)
    with pytest.raises(ValueError, match="at least 1"):
        main(["render", str(files / "ok.xml"), "--spp", "0"])
    capfd.readouterr()


def test_bbh_debug_unclear_value_is_an_error(files, capfd, monkeypatch, tmp_path):
    monkeypatch.setenv("BBH_DEBUG", "maybe")
    rc, out, err = run_cli(["render", files / "ok.xml", "-o", tmp_path / "x.exr"], capfd)
    assert_one_line_error(rc, out, err, "render", "BBH_DEBUG='maybe'")
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("env,needle", [("BBH_ISA=bogus", "BBH_ISA='bogus': unknown instruction set"),
                                        ("BBH_ISA=avx2x", "expected one of scalar, default, avx2, avx512"),
                                        ("BBH_PACKETS=maybe", "BBH_PACKETS='maybe'")])
def test_bad_core_environment_is_a_cli_error(files, tmp_path, env, needle):
    name, value = env.split("=")
    r = subprocess.run([sys.executable, "-m", "bbh.cli", "render", str(files / "ok.xml"), "-o", str(tmp_path / "x.exr")],
                       capture_output=True, text=True, timeout=300, env={**os.environ, name: value})
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert [l for l in r.stderr.splitlines() if l.startswith("bbh render: error: ")] == \
        [l for l in r.stderr.splitlines() if "error" in l]
    assert needle in r.stderr and not list(tmp_path.iterdir())


def test_non_utf8_paths_are_refused_before_any_work(files, capfd, tmp_path, monkeypatch):
    """A path whose bytes are not UTF-8 (as Python decodes argv: surrogate escapes) gave nanobind's
    "incompatible function arguments", for -o only after the render."""
    import shutil

    from bbh.data import mesh_dir

    monkeypatch.setenv("BBH_MESH_DIR", str(mesh_dir()))  # main() sets it from --mesh-dir: restored after

    bad_dir = Path(os.fsdecode(bytes(tmp_path) + b"/caf\xe9"))
    bad_dir.mkdir()
    scene = bad_dir / "scene.xml"
    shutil.copy(files / "ok.xml", scene)
    cases = [
        (["render", scene, "-o", tmp_path / "a.exr"], "render", ["scene", "caf\\xe9", "not valid UTF-8"]),
        (["render", files / "ok.xml", "-o", bad_dir / "a.exr"], "render", ["-o", "caf\\xe9", "not valid UTF-8"]),
        (["render", files / "ok.xml", "-o", tmp_path / ("r\udcfe.exr")], "render", ["-o", "r\\xfe.exr"]),
        (["diff", scene, "--out", tmp_path / "d"], "diff", ["scene", "not valid UTF-8"]),
        (["diff", files / "ok.xml", "--out", bad_dir / "d"], "diff", ["--out", "not valid UTF-8"]),
        (["--mesh-dir", bad_dir, "render", files / "ok.xml", "-o", tmp_path / "b.exr"], "render",
         ["mesh folder", "not valid UTF-8"]),
    ]
    for argv, command, needles in cases:
        before = snapshot(tmp_path)
        start = __import__("time").monotonic()
        assert_one_line_error(*run_cli(argv, capfd), command, *needles)
        assert snapshot(tmp_path) == before
        assert __import__("time").monotonic() - start < 30  # refused before rendering


def test_diff_out_follows_the_marker_rule(files, capfd, tmp_path):
    """bbh diff --out: new, empty, or written by an earlier bbh diff (a .bbh-diff marker); a
    folder of the user's files, or one whose marker cannot be read, is refused."""
    from bbh.cli.diff import DIFF_MARKER

    small = ["--res", "8", "--spp", "2", "--replicates", "2", "--random-rays", "64"]
    user = tmp_path / "mine"
    user.mkdir()
    (user / "summary.json").write_text("my summary")
    (user / "ok_primary_hit_disagreements.png").write_bytes(b"my figure")
    before = snapshot(user)
    assert_one_line_error(*run_cli(["diff", files / "ok.xml", "--out", user, *small], capfd), "diff", "mine",
                          "--force", DIFF_MARKER)
    (user / DIFF_MARKER).write_bytes(b"\x00garbage")
    before = snapshot(user)
    assert_one_line_error(*run_cli(["diff", files / "ok.xml", "--out", user, *small], capfd), "diff",
                          "no readable")
    assert snapshot(user) == before
    ours = tmp_path / "ours"
    assert run_cli(["diff", files / "ok.xml", "--out", ours, *small], capfd)[0] == 0
    listed = __import__("json").loads((ours / DIFF_MARKER).read_text())["files"]
    assert "summary.json" in listed and all((ours / f).is_file() for f in listed)
    (ours / "notes.txt").write_text("mine too")
    assert run_cli(["diff", files / "ok.xml", "--out", ours, *small, "--seed", "3"], capfd)[0] == 0  # its own folder
    assert (ours / "notes.txt").read_text() == "mine too"
    assert run_cli(["diff", files / "ok.xml", "--out", user, *small, "--force"], capfd)[0] == 0
    assert (user / "summary.json").read_text() != "my summary"
