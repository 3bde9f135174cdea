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
    from bbh.mitsuba.image_files import write_outputs
    from bbh.mitsuba.render import render_file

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


# -- issue 24: a hit always has a finite t below tmax (item 6) --------------------------------------
def _all_isas():
    from bbh.core import set_isa, supported_isas

    previous = bbh.core.isa()
    try:
        for name in supported_isas():
            set_isa(name)
            yield name
    finally:
        set_isa(previous)


# (origin z, direction z): the icosahedron is 4 to 6 units away along the ray, so t is about
# distance / |d|: beyond the largest float for tiny directions (subnormal and normal ones).
OVERFLOWING_RAYS = [(5.0, -1e-39), (3.0, -2.5e-40), (40.0, -7e-38), (2.0, -1e-45), (1e4, -2e-35)]


@pytest.mark.parametrize("oz,dz", OVERFLOWING_RAYS)
def test_a_hit_whose_t_overflows_float32_is_a_miss(oz, dz):
    v, f = bbh.icosahedron()
    n = 8  # a full packet of the 8-wide traversal, and one-ray walks
    o = np.tile(np.array([[0.1, 0.2, oz]], np.float32), (n, 1))
    d = np.tile(np.array([[0.0, 0.0, dz]], np.float32), (n, 1))
    ref = bbh.brute_force(v, f, o.astype(np.float64), d.astype(np.float64), precision="float64")
    expect_hit = (oz - 1.0) / -np.float64(dz) < np.finfo(np.float32).max  # t of the near side, roughly
    assert (ref.prim >= 0).all() == expect_hit and np.isfinite(ref.t[ref.prim >= 0]).all()
    assert (ref.t[ref.prim >= 0] < np.finfo(np.float32).max).all()
    for precision in ("float32", "float64"):
        for robust in (False, True):
            h = bbh.brute_force(v, f, o, d, robust=robust, precision=precision)
            assert np.array_equal(h.prim, ref.prim) and np.isfinite(h.t[h.prim >= 0]).all()
    trees = {b: bbh.BBH(v, f, builder=b) for b in ("median", "sah")}
    for _ in _all_isas():
        for packets in (True, False):
            old = bbh.core.set_packets(packets)
            try:
                for bvh in trees.values():
                    for traversal in bbh.TRAVERSALS:
                        for robust in (False, True):
                            for tmax in (None, np.full(n, np.inf, np.float32), 3.4e38):
                                h = bvh.trace(o, d, traversal=traversal, robust=robust, tmax=tmax)
                                assert np.array_equal(h.prim, ref.prim), (traversal, robust, tmax)
                                hit = h.prim >= 0
                                assert np.isfinite(h.t[hit]).all() and not np.isfinite(h.t[~hit]).any()
            finally:
                bbh.core.set_packets(old)


def test_tiny_directions_that_fit_still_hit_at_the_right_t():
    """The cap is at the largest float, not below it: a direction of 1e-37 puts the mesh at
    t ~ 4e37, a finite float32, and every path finds it there."""
    v, f = bbh.icosahedron()
    o = np.array([[0.1, 0.2, 5.0], [-0.2, 0.1, 9.0]], np.float32)
    d = np.array([[0.0, 0.0, -1e-37], [0.0, 0.0, -3e-38]], np.float32)
    ref = bbh.brute_force(v, f, o, d, precision="float64")
    assert (ref.prim >= 0).all()
    for traversal in bbh.TRAVERSALS:
        h = bbh.BBH(v, f, builder="sah").trace(o, d, traversal=traversal)
        assert np.array_equal(h.prim, ref.prim)
        np.testing.assert_allclose(h.t, ref.t, rtol=1e-5)


# -- issue 24: flags of the Python API are booleans (item 7) ----------------------------------------
@pytest.mark.parametrize("kwargs", [{"any_hit": "no"}, {"robust": "false"}, {"counters": "False"},
                                    {"any_hit": 0}, {"robust": 1}, {"counters": None}, {"any_hit": [True]}])
def test_trace_flags_must_be_booleans(kwargs):
    v, f = bbh.icosahedron()
    o, d = bbh.article_rays(v, 50)
    name = next(iter(kwargs))
    with pytest.raises(TypeError, match=name):
        bbh.BBH(v, f).trace(o, d, **kwargs)


@pytest.mark.parametrize("kwargs", [{"any_hit": "False"}, {"robust": "yes"}, {"any_hit": 1.0}])
def test_brute_force_flags_must_be_booleans(kwargs):
    v, f = bbh.icosahedron()
    o, d = bbh.article_rays(v, 50)
    with pytest.raises(TypeError, match=next(iter(kwargs))):
        bbh.brute_force(v, f, o, d, **kwargs)


def test_numpy_booleans_are_flags():
    v, f = bbh.icosahedron()
    o, d = bbh.article_rays(v, 500, seed=4)
    bvh = bbh.BBH(v, f)
    for value in (True, False):
        a = bvh.trace(o, d, any_hit=np.bool_(value), robust=np.array(value), counters=np.bool_(value))
        b = bvh.trace(o, d, any_hit=value, robust=value, counters=value)
        assert np.array_equal(a.prim, b.prim) and np.array_equal(a.t, b.t)


def test_other_api_flags_must_be_booleans(tmp_path):
    from bbh.bench import run_article_bench
    from bbh.mitsuba.render import render_file

    v, f = bbh.icosahedron()
    with pytest.raises(TypeError, match="enabled"):
        bbh.core.set_packets("no")
    with pytest.raises(TypeError, match="robust"):
        run_article_bench(bbh.BBH(v, f), "ico", "dirheur", 100, robust="false")
    with pytest.raises(TypeError, match="production"):
        run_article_bench(bbh.BBH(v, f), "ico", "dirheur", 100, production=0)
    with pytest.raises(TypeError, match="robust"):
        render_file(ROOT / "scenes" / "icosahedron.xml", res=8, spp=1, robust="no")
    with pytest.raises(TypeError, match="native_builtins"):
        render_file(ROOT / "scenes" / "icosahedron.xml", res=8, spp=1, native_builtins="false")


# -- issue 24: long traces report progress, ray counts that cannot fit are refused (item 9) ---------
def test_trace_and_bench_report_progress():
    from bbh.bench import run_article_bench

    v, f = bbh.named_mesh("bunny")
    bvh = bbh.BBH(v, f, builder="sah")
    o, d = bbh.article_rays(v, 400_000, seed=9)
    seen = []
    hits = bvh.trace(o, d, traversal="dirheur", counters=True, threads=1, progress=lambda k, n: seen.append((k, n)))
    assert seen, "a trace of several tenths of a second polls at least once"
    assert all(n == len(o) for _, n in seen) and [k for k, _ in seen] == sorted(k for k, _ in seen)
    assert 0 < seen[-1][0] <= len(o)
    assert np.array_equal(hits.prim, bvh.trace(o, d, traversal="dirheur", counters=True, threads=1).prim)
    seen = []
    r = run_article_bench(bvh, "bunny", "dirheur", 300_000, threads=1, progress=lambda k, n: seen.append((k, n)))
    assert seen[-1] == (600_000, 600_000) and r.rays == 300_000  # counting and production runs
    with pytest.raises(TypeError, match="progress"):
        bvh.trace(o[:10], d[:10], progress="yes")


def test_an_error_raised_by_progress_stops_the_trace():
    v, f = bbh.named_mesh("bunny")
    bvh = bbh.BBH(v, f, builder="sah")
    o, d = bbh.article_rays(v, 400_000, seed=2)

    def stop(done, total):
        raise RuntimeError(f"stopped at {done} of {total}")

    with pytest.raises(RuntimeError, match="stopped at"):
        bvh.trace(o, d, traversal="baseline", counters=True, threads=1, progress=stop)


def test_ray_counts_that_cannot_fit_are_refused(monkeypatch):
    from bbh import resources

    v, _ = bbh.icosahedron()
    monkeypatch.setattr(resources, "available_memory", lambda: 10 * 2**20)
    with pytest.raises(ValueError, match=r"n \(rays\) 1,000,000.*GiB.*available"):
        bbh.article_rays(v, 1_000_000)
    assert bbh.article_rays(v, 1000)[0].shape == (1000, 3)
    with pytest.raises(ValueError, match="--rays 2,000,000,000: more than"):
        resources.check_ray_count(2 * 10**9, "--rays")
    assert resources.check_ray_count(10**9, "--rays") == 10**9


# -- issue 24: errors that name their cause (item 10) ------------------------------------------------
@pytest.mark.parametrize("tmin", [np.array(1.0), np.array(1.0, np.float32), np.float64(1.0)])
def test_zero_dimensional_tmin_is_a_scalar(tmin):
    v, f = bbh.icosahedron()
    o, d = bbh.article_rays(v, 300, seed=5)
    bvh = bbh.BBH(v, f)
    assert np.array_equal(bvh.trace(o, d, tmin=tmin).t, bvh.trace(o, d, tmin=1.0).t)
    assert np.array_equal(bbh.brute_force(v, f, o, d, tmax=np.array(2.5)).t, bbh.brute_force(v, f, o, d, tmax=2.5).t)
    with pytest.raises(ValueError, match="tmax must be a number"):
        bvh.trace(o, d, tmax=np.array("far"))


def _env_run(env: dict, code: str):
    import os
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-c", code], env={**os.environ, **env}, capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize("env,needle", [({"BBH_ISA": "bogus"}, "BBH_ISA='bogus': unknown"),
                                        ({"BBH_ISA": "AVX2"}, "BBH_ISA='AVX2': unknown"),
                                        ({"BBH_PACKETS": "maybe"}, "BBH_PACKETS='maybe'"),
                                        ({"BBH_PACKETS": "2"}, "BBH_PACKETS='2'")])
def test_bad_environment_settings_are_errors(env, needle):
    """What set_isa rejects, BBH_ISA may not silently ignore (nor BBH_PACKETS a non-switch)."""
    r = _env_run(env, "import bbh\ntry:\n    bbh.BBH(*bbh.icosahedron())\nexcept ValueError as e:\n    print(e)\n"
                      "try:\n    bbh.core.set_isa(%r)\nexcept ValueError as e:\n    print('set_isa:', e)\n"
                 % env.get("BBH_ISA", "avx2"))
    assert needle in r.stdout, r.stdout + r.stderr
    if "BBH_ISA" in env:
        assert "set_isa: unknown ISA" in r.stdout  # the same names are rejected by set_isa


@pytest.mark.parametrize("env,packets", [({"BBH_PACKETS": "0"}, False), ({"BBH_PACKETS": "off"}, False),
                                         ({"BBH_PACKETS": "TRUE"}, True), ({"BBH_ISA": "scalar"}, None)])
def test_good_environment_settings_apply(env, packets):
    r = _env_run(env, "import bbh\nbbh.BBH(*bbh.icosahedron())\nprint(bbh.core.packets(), bbh.core.isa())")
    assert r.returncode == 0, r.stderr
    got_packets, isa = r.stdout.split()
    if packets is not None:
        assert got_packets == str(packets)
    else:
        assert isa == "scalar"


def test_mesh_files_that_hide_their_cause(tmp_path):
    rng = np.random.default_rng(11)
    cases = {
        "noise.obj": (bytes(rng.integers(0, 256, 700, dtype="uint8")), "not a text OBJ"),
        "nul.obj": (b"v 0 0 0\nv 1 0 0\0\nv 0 1 0\nf 1 2 3\n", "not a text OBJ"),
        "nofaces.obj": (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\n", "no faces"),
        "nofaces.ply": (b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                        b"property float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n1 1 0\n", "4 vertices but no faces"),
        "zerofaces.ply": (b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\n"
                          b"property float y\nproperty float z\nelement face 0\nproperty list uchar int vertex_indices\n"
                          b"end_header\n" + bytes(12), "1 vertices but no faces"),
    }
    for name, (data, needle) in cases.items():
        (tmp_path / name).write_bytes(data)
        with pytest.raises(ValueError, match=needle) as e:
            bbh.load_mesh(tmp_path / name)
        assert name in str(e.value)
    # A Latin-1 comment is not binary data: the file loads (trimesh alone asked for charset_normalizer).
    (tmp_path / "latin1.obj").write_bytes("# caf\xe9 cr\xe8me\nv 0 0 0\nv 2 0 0\nv 0 2 0\nf 1 2 3\n".encode("latin-1"))
    v, f = bbh.load_mesh(tmp_path / "latin1.obj")
    assert f.tolist() == [[0, 1, 2]] and v[1].tolist() == [2, 0, 0]


def test_an_unreadable_marker_means_the_folder_is_not_ours(tmp_path):
    from bbh.outdir import owned_files

    marker = ".m"
    for content in (b"{not json", b"\xff\xfe", b'{"written_by": "bbh report"}', b'{"files": "a.png"}', b"[]"):
        d = tmp_path / f"d{len(list(tmp_path.iterdir()))}"
        d.mkdir()
        (d / "summary.json").write_text("the user's")
        (d / marker).write_bytes(content)
        assert owned_files(d, marker) is None
        with pytest.raises(ValueError, match="no readable .m marker"):
            claim_output_dir(d, marker, "bbh diff")
        assert (d / "summary.json").read_text() == "the user's"


def test_shape_plugin_leaf_size_range():
    """mesh_accel refuses out-of-range leaf sizes that reach it (the error names leaf_size)."""
    import bbh.mitsuba  # noqa: F401
    from bbh.mitsuba.variants import use_variant

    mi = use_variant("llvm_ad_rgb")
    for bad in (0, 1025, 5000, -7):
        with pytest.raises(Exception, match="leaf_size must be between 1 and 1024"):
            mi.load_dict({"type": "bbh", "filename": str(ICO_PLY), "leaf_size": bad})
    mi.load_dict({"type": "bbh", "filename": str(ICO_PLY), "leaf_size": 3})


@pytest.mark.parametrize("bad", [2**32 + 4, -1, 0, 1025])
def test_shape_plugin_leaf_size_is_not_wrapped(bad):
    import bbh.mitsuba  # noqa: F401
    from bbh.mitsuba.variants import use_variant

    mi = use_variant("llvm_ad_rgb")
    with pytest.raises(Exception, match="leaf_size"):
        mi.load_dict({"type": "bbh", "filename": str(ICO_PLY), "leaf_size": bad})


# -- issue 24: a scene's own bbh shapes are kept as written (item 5) ---------------------------------
def _own_bbh_scene(tmp_path) -> Path:
    p = tmp_path / "own_bbh.xml"
    p.write_text(f'''<scene version="3.0.0">
<integrator type="path"><integer name="max_depth" value="3"/></integrator>
<sensor type="perspective"><transform name="to_world"><lookat origin="0,0,6" target="0,0,0" up="0,1,0"/></transform>
<sampler type="independent"><integer name="sample_count" value="4"/></sampler>
<film type="hdrfilm"><integer name="width" value="12"/><integer name="height" value="12"/><rfilter type="box"/></film></sensor>
<shape type="bbh" id="mine">
  <shape type="ply"><string name="filename" value="{ICO_PLY}"/>
    <transform name="to_world"><translate x="-1.2"/></transform></shape>
  <string name="traversal" value="baseline"/><string name="builder" value="median"/>
  <bsdf type="diffuse"><rgb name="reflectance" value="0.2, 0.7, 0.3"/></bsdf>
</shape>
<shape type="bbh" id="from_file"><string name="filename" value="{ICO_PLY}"/>
  <transform name="to_world"><translate y="1.5"/></transform></shape>
<shape type="ply" id="plain"><string name="filename" value="{ICO_PLY}"/>
  <transform name="to_world"><translate x="1.2"/></transform></shape>
<emitter type="constant"/></scene>''')
    return p


def test_render_keeps_the_scenes_own_bbh_shapes(tmp_path):
    from bbh.mitsuba.loading import load_scene
    from bbh.mitsuba.render import render_file

    p = _own_bbh_scene(tmp_path)
    _, scene, edits = load_scene(p, bbh_shapes={"traversal": "wide8", "builder": "sah", "robust": False},
                                 for_integrators=False)
    assert edits.own_bbh == ["mine", "from_file"]
    assert [sid for sid, _ in edits.wrapped] == ["plain"]  # only the plain mesh is wrapped
    assert sorted(s.id() for s in scene.shapes()) == ["from_file", "mine", "plain"]
    assert all(s.class_name() == "BBHShape" for s in scene.shapes())
    r = render_file(p, seed=3)
    assert "kept as written: 2 (mine, from_file)" in r.parts["scene's bbh shapes"]
    assert "wrapping 1 meshes (20 triangles)" in r.parts["mesh BBH"]
    ref = render_file(p, seed=3, accel="mitsuba")  # the own shapes stay bbh shapes there too
    assert "kept as written" in ref.parts["scene's bbh shapes"]
    assert np.abs(r.image - ref.image).max() < 1e-3 * max(float(ref.image.max()), 1e-6) + 1e-5
