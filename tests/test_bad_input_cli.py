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
    assert_one_line_error(*run_cli(argv, capfd), "render", *needles)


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
