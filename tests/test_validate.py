"""`bbh validate`: which files are scenes (fragments skipped), usage errors (exit 2), a small real
run over Mitsuba's render-test scenes and a project scene at a low sample budget, a reference
made to fail, a bbh render made to differ (exit 1), and the cache of finished tasks."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import bbh  # noqa: F401
from bbh.cli import main
from bbh.comparisons.validate.corpus import find_scenes

ROOT = Path(__file__).resolve().parents[1]
CORPUS = ROOT / "data" / "mitsuba-test-scenes"
SCENES = CORPUS / "tests" / "scenes"
needs_corpus = pytest.mark.skipif(not SCENES.is_dir(), reason="data/mitsuba-test-scenes is missing "
                                                               "(scripts/setup.sh copies it from ../shared)")
SMALL = ["bsdf_spheres/test_arealight_path.xml", "spot_light/test_spot_direct.xml"]
LOW = ["--spp-budget", "20000", "--no-progress"]


def run(argv, capfd):
    rc = main(argv)
    out, err = capfd.readouterr()
    return rc, out, err


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


# ---------------------------------------------------------------- which files are scenes

SCENE = "<scene version='3.0.0'>{}</scene>"


def test_fragments_are_skipped(tmp_path):
    (tmp_path / "g" / "parts").mkdir(parents=True)
    (tmp_path / "g" / "a_path.xml").write_text(SCENE.format('<include filename="parts/shared.xml"/>'))
    (tmp_path / "g" / "parts" / "shared.xml").write_text(SCENE.format('<include filename="deeper.xml"/>'))
    (tmp_path / "g" / "parts" / "deeper.xml").write_text(SCENE.format(""))
    (tmp_path / "g" / "b_direct.xml").write_text(SCENE.format(""))
    (tmp_path / "g" / "bsdf_only.xml").write_text("<bsdf type='diffuse'/>")
    (tmp_path / "g" / "broken.xml").write_text("<scene")
    c = find_scenes([tmp_path])
    assert [n for _, n in c.scenes] == ["g/a_path.xml", "g/b_direct.xml"]
    why = {p.name: r for p, r in c.skipped}
    assert set(why) == {"shared.xml", "deeper.xml", "bsdf_only.xml", "broken.xml"}
    assert "included by" in why["shared.xml"] and "included by" in why["deeper.xml"]
    assert "<bsdf>" in why["bsdf_only.xml"] and "not XML" in why["broken.xml"]
    # A file named on the command line is rendered even if a scene includes it; twice is once.
    c = find_scenes([tmp_path / "g" / "parts" / "deeper.xml", tmp_path / "g" / "parts" / "deeper.xml"])
    assert [n for _, n in c.scenes] == ["parts/deeper.xml"]
    with pytest.raises(ValueError, match="<bsdf>"):
        find_scenes([tmp_path / "g" / "bsdf_only.xml"])
    # Searched alone, parts/ has one scene: shared.xml (deeper.xml is what it includes).
    assert [n for _, n in find_scenes([tmp_path / "g" / "parts"]).scenes] == ["parts/shared.xml"]


@needs_corpus
def test_the_corpus_has_41_scenes_and_its_fragments_are_skipped():
    c = find_scenes([SCENES])
    names = [n for _, n in c.scenes]
    assert len(names) == 41 and names == sorted(names)
    skipped = sorted(p.relative_to(SCENES).as_posix() for p, _ in c.skipped)
    assert skipped == ["bsdf_spheres/fragments/single_sphere.xml", "bsdf_spheres/fragments/sphere_grid.xml",
                       "participating_media/include/preamble.xml",
                       "participating_media/include/test-scene-base-no-bg.xml",
                       "participating_media/include/test-scene-base.xml"]


# ---------------------------------------------------------------- usage errors

@pytest.mark.parametrize("argv, needle", [
    (["validate", "no/such/folder"], "no such file or folder"),
    (["validate", "{tmp}/frag.xml"], "root element is <bsdf>"),
    (["validate", "{tmp}/only_fragments"], "no scene to render"),
    (["validate", "{tmp}", "--workers", "0"], "--workers must be at least 1"),
    (["validate", "{tmp}", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "not both"),
    (["validate", "{tmp}", "--spp", "0"], "--spp must be"),
    (["validate", "{tmp}", "--spp-budget", "0"], "--spp-budget must be"),
    (["validate", "{tmp}", "--replicates", "1"], "--replicates must be at least 2"),
    (["validate", "{tmp}", "--variant", "cuda_ad_rgb"], "scalar_* and llvm_*"),
    (["validate", "{tmp}/s_path.xml", "--out", "{tmp}/frag.xml"], "is a file"),
    (["validate", "{tmp}/s_path.xml", "--out", "{tmp}/theirs"], "not written by bbh validate"),
])
def test_usage_errors_exit_2(argv, needle, tmp_path, capfd):
    (tmp_path / "frag.xml").write_text("<bsdf type='diffuse'/>")
    (tmp_path / "only_fragments").mkdir()
    (tmp_path / "only_fragments" / "f.xml").write_text("<bsdf type='diffuse'/>")
    (tmp_path / "s_path.xml").write_text(SCENE.format(""))
    (tmp_path / "theirs").mkdir()
    (tmp_path / "theirs" / "notes.txt").write_text("mine")
    rc, out, err = run([a.replace("{tmp}", str(tmp_path)) for a in argv], capfd)
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bbh validate: error:") and needle in lines[0], err
    assert (tmp_path / "theirs" / "notes.txt").read_text() == "mine"


# ---------------------------------------------------------------- real runs

@needs_corpus
def test_small_real_run(tmp_path, capfd):
    out = tmp_path / "out"
    ico = ROOT / "scenes" / "icosahedron.xml"  # no reference: the two renders are tested against each other
    rc, stdout, err = run(["validate", *[str(SCENES / s) for s in SMALL], str(ico), "--out", str(out), *LOW], capfd)
    s = summary(out)
    assert rc == 0, stdout + err
    rows = {r["scene"]: r for r in s["rows"]}
    assert list(rows) == SMALL + ["scenes/icosahedron.xml"] and s["complete"] and s["done"] == 3
    for name in SMALL:
        r = rows[name]
        assert r["layout"] == "render test" and r["native"]["verdict"] == r["bbh"]["verdict"] == "pass"
        assert r["spp"] == 20000 // 2304 and r["pixels"] == 2304 and r["meshes_wrapped"] >= 1
        st = r["bbh"]["stats"]
        assert st["passed"] and st["passing_fraction"] >= 0.9975 and st["alpha"] == pytest.approx(4.362e-6, rel=1e-3)
        assert r["ratio"] == pytest.approx(r["bbh"]["seconds"] / r["native"]["seconds"])
        assert {"reference", "native", "bbh"} <= set(r["images"]) and "bbh_error" not in r["images"]
    assert rows["spot_light/test_spot_direct.xml"]["integrator"] == "direct"
    ico_row = rows["scenes/icosahedron.xml"]
    assert ico_row["layout"] == "pairwise" and ico_row["native"]["verdict"] == "reference"
    assert ico_row["bbh"]["verdict"] == "pass" and ico_row["bbh"]["stats"]["same seed"]["passed"]
    for r in rows.values():
        assert all((out / f).is_file() for f in r["images"].values())
    page = (out / "index.html").read_text()
    assert all(name in page for name in rows) and "<img" in page
    table = (out / "table.md").read_text()
    assert "meshes wrapped" in table and "bsdf_spheres/test_arealight_path.xml" in table
    assert "bsdf_spheres/test_arealight_path.xml" in stdout and "PASSED" in stdout
    host = rows[SMALL[0]]["host"]
    assert s["totals"][host]["scenes"] == 3 and s["engine"]["executed"] == 3
    # The cache: the same run again executes nothing and gives the same rows.
    rc, stdout, _ = run(["validate", *[str(SCENES / s) for s in SMALL], str(ico), "--out", str(out), *LOW, "--json"],
                        capfd)
    again = json.loads(stdout)
    assert rc == 0 and again["engine"]["executed"] == 0 and again["engine"]["cached"] == 3
    assert [r["bbh"]["seconds"] for r in again["rows"]] == [r["bbh"]["seconds"] for r in s["rows"]]
    # --fresh runs them again.
    rc, stdout, _ = run(["validate", str(SCENES / SMALL[0]), "--out", str(out), *LOW, "--json", "--fresh"], capfd)
    assert json.loads(stdout)["engine"]["executed"] == 1


def copy_group(dst: Path, scene: str) -> Path:
    """A render-test scene with its group folder (references included) and the shared data, in
    Mitsuba's layout under dst; returns the copied scene."""
    group = Path(scene).parent.name
    shutil.copytree(SCENES / group, dst / "tests" / "scenes" / group)
    shutil.copytree(CORPUS / "common", dst / "common")
    return dst / "tests" / "scenes" / scene


@needs_corpus
def test_an_altered_reference_fails_both_renders(tmp_path, capfd):
    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    scene = copy_group(tmp_path / "data", SMALL[1])
    ref = scene.parent / "refs" / "test_spot_ref_rgb.exr"
    img = np.array(mi.Bitmap(str(ref)), dtype=np.float32)
    mi.Bitmap(img * np.float32(1.5) + np.float32(0.05)).write(str(ref))
    out = tmp_path / "out"
    rc, stdout, err = run(["validate", str(scene), "--out", str(out), *LOW], capfd)
    row = summary(out)["rows"][0]
    assert row["native"]["verdict"] == row["bbh"]["verdict"] == "fail"
    assert row["bbh"]["stats"]["passing_fraction"] < 0.9
    assert rc == 0, "both fail alike: the bbh verdict is not worse than the native one"
    assert (out / row["images"]["native_error"]).is_file() and (out / row["images"]["bbh_error"]).is_file()
    assert "bbh_error" in (out / "index.html").read_text()


def _brighter_bbh(monkeypatch):
    """Makes every bbh render 30 % brighter (the fault `bbh validate` must catch)."""
    from bbh.mitsuba import render as render_mod

    real = render_mod.render_file

    def render_file(*args, **kw):
        r = real(*args, **kw)
        if kw.get("accel") == "bbh":
            r.image = r.image * np.float32(1.3)
        return r

    monkeypatch.setattr(render_mod, "render_file", render_file)


@needs_corpus
def test_a_bbh_render_that_differs_exits_1(tmp_path, capfd, monkeypatch):
    _brighter_bbh(monkeypatch)
    out = tmp_path / "out"
    ico = ROOT / "scenes" / "icosahedron.xml"
    rc, stdout, err = run(["validate", str(SCENES / SMALL[1]), str(ico), "--out", str(out), *LOW], capfd)
    assert rc == 1, stdout + err
    rows = summary(out)["rows"]
    assert [r["native"]["verdict"] for r in rows] == ["pass", "reference"]
    assert [r["bbh"]["verdict"] for r in rows] == ["fail", "fail"] and all(r["worse"] for r in rows)
    assert not rows[1]["bbh"]["stats"]["in expectation"]["passed"]
    assert summary(out)["counts"]["worse"] == 2 and "FAILED" in stdout
    assert all((out / r["images"]["bbh_error"]).is_file() for r in rows)


def test_a_scene_that_fails_to_load_is_an_error_row(tmp_path, capfd):
    scene = tmp_path / "broken_path.xml"
    scene.write_text(SCENE.format('<shape type="obj"><string name="filename" value="missing.obj"/></shape>'
                                  '<sensor type="perspective"><film type="hdrfilm"><integer name="width" value="8"/>'
                                  '<integer name="height" value="8"/></film></sensor>'))
    out = tmp_path / "out"
    rc, stdout, err = run(["validate", str(scene), "--out", str(out), *LOW], capfd)
    row = summary(out)["rows"][0]
    assert row["native"]["verdict"] == row["bbh"]["verdict"] == "error"
    assert "missing.obj" in row["native"]["error"] and "missing.obj" in row["bbh"]["error"]
    assert rc == 0 and "missing.obj" in stdout  # both sides fail alike; the reason is printed


@needs_corpus
def test_cache_keys_follow_the_inputs_and_bundles_carry_them(tmp_path):
    """A task's key changes with any file the scene reads (here its reference image) and with the
    settings; the --ship-data bundle holds those files in their layout, empty <path> folders too."""
    from bbh.comparisons.engine.files import unpack
    from bbh.comparisons.validate.run import plan
    from bbh.comparisons.validate.scene_check import Settings

    scene = copy_group(tmp_path / "data", SMALL[1])
    jobs, keys, _ = plan([scene], Settings())
    assert plan([scene], Settings())[1] == keys
    assert plan([scene], Settings(spp_budget=1000))[1] != keys
    ref = scene.parent / "refs" / "test_spot_ref_rgb.exr"
    ref.write_bytes(ref.read_bytes() + b"\0")
    assert plan([scene], Settings())[1] != keys
    jobs, _, _ = plan([scene], Settings(), ship_data=True)
    places = unpack(jobs[0].data, tmp_path / "unpacked")
    copied = places[0]
    assert copied.name == scene.name and copied.read_bytes() == scene.read_bytes()
    assert (copied.parent / "refs" / "test_spot_ref_rgb.exr").read_bytes() == ref.read_bytes()
    assert (copied.parent / "textures" / "de_bruijn_pattern.png").is_file()  # a texture the scene names
    assert (copied.parent / "../../../common").resolve().is_dir()  # its <path>, though no file is used there


@needs_corpus
def test_mitsubas_extra_integrators_are_planned():
    from bbh.comparisons.validate.scene_check import plan_rows

    assert plan_rows(SCENES / SMALL[0], "llvm_ad_rgb") == ["path"]
    assert plan_rows(SCENES / SMALL[0], "llvm_ad_rgb", "mitsuba") == ["path", "prb", "prb_projective"]
    assert plan_rows(SCENES / SMALL[1], "llvm_ad_rgb", "mitsuba") == ["direct", "direct_projective"]
    assert plan_rows(ROOT / "scenes" / "icosahedron.xml", "llvm_ad_rgb", "mitsuba") == [None]  # its own
