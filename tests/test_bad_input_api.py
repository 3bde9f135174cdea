"""Bad or edge inputs through the Python API (issue 14): clear errors instead of nanobind
signature dumps, strict booleans, the scene's own bbh_* settings, owned report folders,
render-size checks, grazing judged by the float64 reference."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import bbh
from bbh.outdir import claim_output_dir, mark_output_dir, remove_stale
from bbh.params import check_int_range, parse_bool

ROOT = Path(__file__).resolve().parents[1]
ICO_PLY = ROOT / "scenes" / "assets" / "icosahedron.ply"


# -- core parameters: ValueError naming the parameter, before C++ ---------------------------------
@pytest.mark.parametrize("kwargs,needle", [
    ({"leaf_size": 1e10}, "leaf_size"), ({"leaf_size": 0}, "leaf_size"), ({"leaf_size": 2.5}, "leaf_size"),
    ({"sah_bins": -1}, "sah_bins"), ({"sah_bins": 5e7}, "sah_bins"), ({"sah_bins": 1}, "sah_bins"),
    ({"max_depth": 2**40}, "max_depth"), ({"sah_traversal_cost": float("nan")}, "sah_traversal_cost"),
    ({"sah_traversal_cost": -1.0}, "sah_traversal_cost"),
])
def test_bbh_build_parameters(kwargs, needle):
    v, f = bbh.icosahedron()
    with pytest.raises(ValueError, match=needle):
        bbh.BBH(v, f, builder="sah", **kwargs)


@pytest.mark.parametrize("threads", [2**40, -1, 0, 1e10, 2.5])
def test_trace_threads_out_of_range(threads):
    v, f = bbh.icosahedron()
    o, d = bbh.article_rays(v, 10)
    with pytest.raises(ValueError, match="threads"):
        bbh.BBH(v, f).trace(o, d, threads=threads)
    with pytest.raises(ValueError, match="threads"):
        bbh.brute_force(v, f, o, d, threads=threads)


@pytest.mark.parametrize("kwargs,needle", [({"seed": 10**20}, "seed"), ({"seed": -1}, "seed"),
                                           ({"n": 10**20}, "rays")])
def test_article_rays_ranges(kwargs, needle):
    v, _ = bbh.icosahedron()
    args = {"n": 10, **kwargs}
    with pytest.raises(ValueError, match=needle):
        bbh.article_rays(v, args.pop("n"), **args)


def test_bbh_vertices_do_not_alias_the_callers_array():
    v, f = bbh.icosahedron()
    bvh = bbh.BBH(v, f)
    assert not np.shares_memory(bvh.vertices, v) and not np.shares_memory(bvh.faces, f)
    v *= 2  # the caller changes its array: the tree (and its vertices) keep the built mesh
    o, d = np.array([[0, 0, 5]], np.float32), np.array([[0, 0, -1]], np.float32)
    ref = bbh.brute_force(bvh.vertices, bvh.faces, o, d)
    assert bvh.trace(o, d).t[0] == ref.t[0]


def test_load_mesh_out_of_range_index_names_the_file(tmp_path):
    p = tmp_path / "bad_index.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
    with pytest.raises(ValueError, match="bad_index.obj"):
        bbh.load_mesh(p)


# -- strict booleans --------------------------------------------------------------------------------
@pytest.mark.parametrize("value,expected", [(True, True), (False, False), ("true", True), ("false", False),
                                            (" TRUE ", True), ("False", False)])
def test_parse_bool_accepts(value, expected):
    assert parse_bool(value, "robust") is expected


@pytest.mark.parametrize("value", ["no", "yes", "0", "1", "", "off", 1, 0, None, 1.0])
def test_parse_bool_rejects_naming_the_parameter(value):
    with pytest.raises(ValueError, match="robust"):
        parse_bool(value, "robust")


@pytest.mark.parametrize("value", [10**20, -3, 2.5, "7", None])
def test_check_int_range(value):
    with pytest.raises(ValueError, match="--x"):
        check_int_range(value, "--x", 0, 100)


def test_integrator_string_booleans_are_parsed_strictly():
    import bbh.mitsuba  # noqa: F401
    from bbh.mitsuba.variants import use_variant

    mi = use_variant("llvm_ad_rgb")
    assert mi.load_dict({"type": "bbh_path", "robust": "false"}).params["robust"] is False
    assert mi.load_dict({"type": "bbh_path", "robust": "true"}).params["robust"] is True
    assert mi.load_dict({"type": "bbh_path", "robust": True}).params["robust"] is True
    for bad in ("no", "0", "on"):
        with pytest.raises(Exception, match="robust"):
            mi.load_dict({"type": "bbh_path", "robust": bad})


# -- the scene's own bbh_* settings ----------------------------------------------------------------
def _bbh_scene(tmp_path, params: str) -> Path:
    p = tmp_path / "own.xml"
    p.write_text(f'''<scene version="3.0.0"><default name="res" value="8"/>
<integrator type="bbh_path">{params}</integrator>
<sensor type="perspective"><transform name="to_world"><lookat origin="0,0,5" target="0,0,0" up="0,1,0"/></transform>
<sampler type="independent"><integer name="sample_count" value="2"/></sampler>
<film type="hdrfilm"><integer name="width" value="$res"/><integer name="height" value="$res"/></film></sensor>
<shape type="ply"><string name="filename" value="{ICO_PLY}"/></shape>
<emitter type="constant"/></scene>''')
    return p


def test_render_honours_the_scenes_bbh_settings(tmp_path):
    from bbh.mitsuba.render import render_file

    p = _bbh_scene(tmp_path, '<string name="traversal" value="baseline"/><string name="builder" value="median"/>'
                             '<boolean name="robust" value="true"/>')
    r = render_file(p)
    assert "builder median" in r.parts["mesh BBH"] and "traversal baseline" in r.parts["mesh BBH"]
    assert r.parts["robust mode"].startswith("on")
    # Explicit arguments win, the rest stays the scene's.
    r = render_file(p, traversal="ordered", robust=False)
    assert "builder median" in r.parts["mesh BBH"] and "traversal ordered" in r.parts["mesh BBH"]
    assert r.parts["robust mode"].startswith("off")
    p = _bbh_scene(tmp_path, '<string name="accel" value="mitsuba"/><string name="robust" value="false"/>')
    r = render_file(p)
    assert "accel=mitsuba" in r.parts["mesh BBH"]
    assert "accel=mitsuba" not in render_file(p, accel="bbh").parts["mesh BBH"]


def test_cli_render_reports_the_scenes_settings(tmp_path, capfd):
    from bbh.cli import main

    p = _bbh_scene(tmp_path, '<string name="traversal" value="baseline"/><string name="builder" value="median"/>'
                             '<boolean name="robust" value="true"/>')
    assert main(["render", str(p), "-o", str(tmp_path / "o.exr")]) == 0
    out = capfd.readouterr().out
    assert "builder median" in out and "traversal baseline" in out and "on: watertight" in out
    assert main(["render", str(p), "-o", str(tmp_path / "o.exr"), "--no-robust", "--builder", "sah"]) == 0
    out = capfd.readouterr().out
    assert "builder sah" in out and "traversal baseline" in out and "off: fast" in out


def test_scene_string_robust_false_is_false(tmp_path):
    from bbh.mitsuba.render import render_file

    r = render_file(_bbh_scene(tmp_path, '<string name="robust" value="false"/>'))
    assert r.parts["robust mode"].startswith("off")


def test_mono_variant_writes_a_png(tmp_path):
    from bbh.mitsuba.render import render_file, write_outputs

    r = render_file(ROOT / "scenes" / "icosahedron.xml", res=8, spp=1, variant="llvm_ad_mono")
    exr, png = write_outputs(r, tmp_path / "mono.exr")
    import matplotlib.image as mpimg

    assert exr.is_file() and mpimg.imread(str(png)).shape[:2] == (8, 8)
    render_file(ROOT / "scenes" / "icosahedron.xml", res=8, spp=1)  # back to the default variant


# -- render size: memory estimate and passes -------------------------------------------------------
def test_render_passes_fit_or_refuse():
    from bbh.mitsuba.preflight import BYTES_PER_PIXEL, BYTES_PER_SAMPLE, render_passes

    per = BYTES_PER_SAMPLE["bbh"]
    assert render_passes(100, 100, 16, "bbh_path", None) == [16]
    assert render_passes(100, 100, 16, "bbh_path", 10**12) == [16]
    # Room for about 5 samples per pixel: passes of at most that many, adding up to 16.
    avail = int((100 * 100 * (5 * per + BYTES_PER_PIXEL)) / 0.8) + 1
    passes = render_passes(100, 100, 16, "bbh_path", avail)
    assert sum(passes) == 16 and max(passes) <= 5 and len(passes) == 4
    with pytest.raises(ValueError, match=r"20000x20000.*GiB.*available"):
        render_passes(20000, 20000, 1, "bbh_path", 8 * 2**30)
    assert render_passes(20000, 20000, 1, "path", 64 * 2**30) == [1]  # native path: far less per sample


def test_render_in_passes_matches_the_sample_count(tmp_path, monkeypatch):
    """Forced into passes, a render still averages to the same image (in expectation) and
    traces every sample: the rays traced equal one render's."""
    from bbh.mitsuba import preflight
    from bbh.mitsuba.render import render_file

    scene = ROOT / "scenes" / "icosahedron.xml"
    one = render_file(scene, res=16, spp=8, integrator="bbh_path")  # the wavefront route: ~400 bytes/sample
    monkeypatch.setattr(preflight, "available_memory", lambda: int(16 * 16 * (3 * 400 + 64) / 0.8) + 1)
    split = render_file(scene, res=16, spp=8, integrator="bbh_path")
    assert split.rays > 0 and abs(split.rays - one.rays) < 0.2 * one.rays
    assert abs(split.image.mean() - one.image.mean()) < 0.15 * one.image.mean()


# -- report folders ---------------------------------------------------------------------------------
def test_report_folder_ownership(tmp_path):
    marker = ".m"
    new = claim_output_dir(tmp_path / "new", marker, "bbh report")
    assert new.is_dir()
    (new / "figures").mkdir()
    (new / "figures" / "a.png").write_bytes(b"x")
    mark_output_dir(new, marker, "bbh report", ["figures/a.png", "README.md"])
    (new / "figures" / "mine.png").write_bytes(b"mine")  # the user's own file in the report's folder
    claim_output_dir(new, marker, "bbh report")  # its own folder: fine
    remove_stale(new, marker, keep=set(), pattern="figures/*.png")
    assert not (new / "figures" / "a.png").exists() and (new / "figures" / "mine.png").read_bytes() == b"mine"
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "README.md").write_text("mine")
    with pytest.raises(ValueError, match="--force"):
        claim_output_dir(foreign, marker, "bbh report")
    claim_output_dir(foreign, marker, "bbh report", force=True)
    with pytest.raises(ValueError, match="is a file"):
        claim_output_dir(foreign / "README.md", marker, "bbh report", force=True)


def test_project_report_folder_is_marked_as_the_reports_own():
    from comparisons.report import REPORT_MARKER

    claim_output_dir(ROOT / "report", REPORT_MARKER, "bbh report")


# -- diff: grazing by the float64 reference --------------------------------------------------------
def _arrays(hit, cos, n):
    from comparisons.hit_agreement import HitArrays

    hit = np.asarray(hit)
    return HitArrays(shape=np.where(hit, 0, -1), prim=np.where(hit, 0, -1), t=np.where(hit, 1.0, np.inf),
                     u=np.full(n, 0.3), v=np.full(n, 0.3), cos=np.asarray(cos, float), is_triangle=hit.copy())


def test_a_miss_is_grazing_only_if_the_reference_ray_grazes():
    from comparisons.hit_agreement import classify

    n = 4
    theirs = _arrays([True] * 4, [0.0, 0.0, 0.5, 5e-4], n)  # a broken (zero) normal on rays 0, 1
    ours = _arrays([False] * 4, [np.nan] * 4, n)
    ref_cos = np.array([0.7, 1e-4, 0.5, 5e-4])  # the float64 reference: only rays 1 and 3 graze
    s = classify(theirs, ours, graze_cos=ref_cos)
    assert s["disagreements"] == {"edge": 0, "grazing": 2, "coincident": 0, "neither": 2}
    assert list(s["classes"]) == [4, 2, 4, 2]
    old = classify(theirs, ours)  # without the reference: the tracer's own normal decides
    assert old["disagreements"]["grazing"] == 3


def test_reference_graze_cos_uses_the_float64_hit():
    from comparisons.scene_diff import reference_graze_cos

    v, f = bbh.icosahedron()

    class Accel:
        bvh = bbh.BBH(v * np.float32(1e13), f)

    o = np.array([[1e11, 2e11, -3e13], [0, 0, -3e13]], np.float32)
    d = np.array([[0, 0, 1], [0, 1, 0]], np.float32)
    cos = reference_graze_cos(Accel, o, d, np.array([True, True]), ())
    assert cos[0] > 0.3 and np.isnan(cos[1])  # ray 0 hits squarely, ray 1 misses everything
