"""The stability suite for ours: robust mode asserted leak-free case by case, fast mode's weaknesses
measured (and printed: pytest -s), plus the individual fixes behind robust mode."""
from __future__ import annotations

import json

import numpy as np
import pytest

import bbh
from bbh.comparisons.stability import CASES, format_markdown, run_suite
from bbh.comparisons.stability import geometry as g
from bbh.comparisons.stability.cases import mitsuba_test10_rays

OURS = ["bbh-fast", "bbh-robust"]
RAYS = 20_000


@pytest.fixture(scope="module")
def ours_results():
    return run_suite(rays_per_case=RAYS, tracers=OURS, progress=False)


def _case(results, name):
    return next(c for c in results["cases"] if c["name"] == name)


@pytest.mark.parametrize("name", list(CASES))
def test_robust_passes_every_case_with_the_default_traversal(ours_results, name):
    r = _case(ours_results, name)["tracers"]["bbh-robust"]
    fast = _case(ours_results, name)["tracers"]["bbh-fast"]
    print(f"\n{name}: fast mode leaks {fast.get('leaks')}, false hits {fast.get('false_hits')}, "
          f"t err max {fast.get('t_rel_max')} of {fast['rays']} rays; robust leaks {r.get('leaks')}, "
          f"false hits {r.get('false_hits')}")
    for key in CASES[name].must_be_zero:
        assert r.get(key, 0) == 0, f"robust mode: {key} = {r.get(key)} in {name}"
    assert not r["errors"] or name == "invalid_inputs", r["errors"]


@pytest.mark.parametrize("name", list(CASES))
def test_robust_every_traversal_is_leak_free(ours_results, name):
    r = _case(ours_results, name)["tracers"]["bbh-robust"]
    for trav, counts in r["other_traversals"].items():
        assert counts.get("leaks", 0) == 0 and counts.get("false_hits", 0) == 0, (trav, counts)


def test_fast_mode_weaknesses_are_measured_not_assumed(ours_results):
    # Fast mode (Moller-Trumbore, plain slabs) is the speed baseline: its leaks are figures the
    # suite reports. Robust mode must be at least as good on every case and every count.
    for case in ours_results["cases"]:
        fast, robust = case["tracers"]["bbh-fast"], case["tracers"]["bbh-robust"]
        print(f"{case['name']}: fast leaks {fast.get('leaks')}, false {fast.get('false_hits')}")
        for key in ("leaks", "false_hits", "nan"):
            assert robust.get(key, 0) <= fast.get(key, 0), (case["name"], key)


def test_mitsuba_quad_diagonal_rays():
    v, f, o, d = mitsuba_test10_rays()
    bvh = bbh.BBH(v, f)
    robust = bvh.trace(o, d, robust=True)
    fast = bvh.trace(o, d)
    print(f"\nMitsuba test10 quad: fast mode leaks {(~fast.hit).sum()} of {len(o)}, robust {(~robust.hit).sum()}")
    assert robust.hit.all()
    ref = bbh.brute_force(v, f, o, d, precision="float64")
    assert ref.hit.all()


@pytest.mark.parametrize("zero", [0.0, -0.0])
def test_ray_inside_a_box_face_reaches_the_edge(zero):
    # A ray in the plane z = 1 of the cube's top face, moving along +y with zero x and z
    # components, meets the side face y = 1 exactly on its top edge. The slab test with a safe
    # inverse alone would leave every box whose top is z = 1 at t = 0.
    v, f = g.cube(2)
    o = np.array([[0.3, -0.2, 1.0], [-0.25, 0.5, 1.0], [0.5, 0.0, 1.0]], np.float32)
    d = np.array([[zero, 1.0, zero]] * 3, np.float32)
    ref = bbh.brute_force(v, f, o, d, precision="float64")
    assert ref.hit.all()
    for trav in ("baseline", "cutoff", "dirheur", "ordered"):
        h = bbh.BBH(v, f).trace(o, d, robust=True, traversal=trav)
        assert h.hit.all(), trav
        np.testing.assert_allclose(h.t, ref.t, rtol=1e-6)


@pytest.mark.parametrize("offset", [0.0, 1e7])
@pytest.mark.parametrize("zero", [0.0, -0.0])
def test_fast_mode_rays_inside_a_box_face_hit_as_its_brute_force(zero, offset):
    # The same rays in fast mode, on the cube at the world's origin and moved to 1e7 (where
    # float32 rounds many directions' components to 0): stored boxes have their faces one float
    # step out (builder.h: stored_box), so an origin on a face is inside the box and every
    # traversal hits as the float32 brute force (no boxes) and float64 do. Before, fast mode's
    # slab test left every box whose top is z = 1 at t = 0 and the rays missed.
    v, f = g.cube(2)
    v = (v.astype(np.float64) + offset).astype(np.float32)
    o = (np.array([[0.3, -0.2, 1.0], [-0.25, 0.5, 1.0], [0.5, 0.0, 1.0]]) + offset).astype(np.float32)
    d = np.array([[zero, 1.0, zero]] * 3, np.float32)
    ref64 = bbh.brute_force(v, f, o, d, precision="float64")
    ref = bbh.brute_force(v, f, o, d)
    assert ref64.hit.all() and ref.hit.all()
    for trav in ("baseline", "cutoff", "dirheur", "ordered", "wide", "wide8"):
        h = bbh.BBH(v, f, builder="sah").trace(o, d, traversal=trav)
        assert h.hit.all(), trav
        np.testing.assert_array_equal(h.t, ref.t, err_msg=trav)


def test_degenerate_triangles_never_hit_in_float64_or_robust():
    # Collinear float vertices whose sheared, rounded images are not collinear.
    v = np.array([[0, 0, 0], [0.1, 0.2, 0.3], [0.2, 0.4, 0.6],      # collinear if 0.2f, 0.4f, 0.6f are 2x 0.1f, 0.2f, 0.3f
                  [1, 1, 1], [1, 1, 1], [2, 3, 4],                  # repeated vertex
                  [0.5, 0.25, 0.125], [1.5, 0.75, 0.375], [1.0, 0.5, 0.25]], np.float32)
    tri = v.reshape(-1, 3, 3).astype(np.float64)
    exact = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1) == 0
    f = np.arange(9, dtype=np.int32).reshape(-1, 3)[exact]
    rng = np.random.default_rng(3)
    k = rng.integers(0, len(f), 3000)
    s = rng.random(3000).astype(np.float32)
    target = v[f[k, 0]] + s[:, None] * (v[f[k, 2]] - v[f[k, 0]])
    o, d = g.aim(target + g.unit_vectors(rng, 3000), target)
    assert not bbh.brute_force(v, f, o, d, precision="float64").hit.any()
    h = bbh.BBH(v, f).trace(o, d, robust=True)
    assert not h.hit.any() and not np.isnan(h.t).any()


def test_robust_equals_float64_classification_on_grazing_rays():
    parts = CASES["grazing_thin"].build(20_000, np.random.default_rng(11))
    p = parts[0]
    ref = bbh.brute_force(p.vertices, p.faces, p.origins, p.directions, precision="float64")
    h = bbh.BBH(p.vertices, p.faces).trace(p.origins, p.directions, robust=True)
    fast = bbh.BBH(p.vertices, p.faces).trace(p.origins, p.directions)
    print(f"\ngrazing: fast mode disagrees with float64 on {(fast.hit != ref.hit).sum()} of {p.rays} rays")
    assert (h.hit == ref.hit).all()
    assert (h.prim[h.hit] == ref.prim[h.hit]).all()


def test_deep_sah_tree_hits_the_depth_cap_and_matches_brute_force():
    p = CASES["deep_trees"].build(2000, np.random.default_rng(5))[0]
    deep = bbh.BBH(p.vertices, p.faces, builder="sah", sah_bins=2)
    assert deep.depth == bbh.core._core.max_depth  # the chain needs more levels: a leaf is forced
    assert bbh.BBH(p.vertices, p.faces, builder="sah").depth > 32
    for robust in (False, True):
        ref = bbh.brute_force(p.vertices, p.faces, p.origins, p.directions, robust=robust)
        for trav in bbh.TRAVERSALS:
            h = deep.trace(p.origins, p.directions, robust=robust, traversal=trav)
            assert (h.prim == ref.prim).all() and ((h.t == ref.t) | ~ref.hit).all(), (robust, trav)


def test_suite_json_and_markdown_with_every_tracer():
    r = run_suite(rays_per_case=300, cases=["quad_diagonal", "invalid_inputs"], progress=False)
    json.dumps(r)  # serialisable as it stands
    assert r["tracers"] == ["bbh-fast", "bbh-robust", "mitsuba-llvm", "mitsuba-llvm-robust", "embreex",
                            "embreex-fast"]
    quad = _case(r, "quad_diagonal")
    test10 = next(p for p in quad["parts"] if p["name"] == "mitsuba_test10")
    print(f"\nMitsuba test10 rays leaking: " + ", ".join(f"{t} {v['leaks']}" for t, v in test10["tracers"].items()))
    assert test10["tracers"]["bbh-robust"]["leaks"] == 0
    assert test10["tracers"]["mitsuba-llvm-robust"]["leaks"] == 0
    md = format_markdown(r)
    table_rows = [line for line in md.splitlines() if line.startswith("| ") and "tracer" not in line]
    assert len(table_rows) == 2 * len(r["tracers"])
    assert "bbh stability --rays 300" in md


def test_bad_arguments_are_clear_errors():
    with pytest.raises(ValueError, match="unknown case"):
        run_suite(10, cases=["nope"], progress=False)
    with pytest.raises(ValueError, match="unknown tracer"):
        run_suite(10, tracers=["nope"], progress=False)
    with pytest.raises(ValueError, match="at least 1"):
        run_suite(0, progress=False)


def test_cli_json(capsys):
    from bbh.cli import main

    assert main(["stability", "--rays", "200", "--case", "degenerate", "--tracers", "bbh-robust", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["cases"][0]["tracers"]["bbh-robust"]["false_hits"] == 0
    assert main(["stability", "--rays", "10", "--tracers", "nope"]) == 2
