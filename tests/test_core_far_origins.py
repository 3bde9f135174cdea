"""Fast mode traces rays whose origin lies far from the mesh (beyond 2^6 extents of its box:
bbh/frame.h, kFarOriginBits) through the robust tests, whose classification is the float64
reference's; nearer origins keep the fast tests.

Issue 24: from ~1e9 away, a unit icosahedron got 529 fast hits where float64 finds 26 (515
false, some passing 100 units from the mesh); Mitsuba (Embree) made 3 false hits. With the
bunny and origins 1e5 away fast mode made 333 false hits in 5,000 rays against Embree's 36.
Mitsuba (Embree) is the bar here: fast mode must be no worse than it.
"""
from __future__ import annotations

import numpy as np
import pytest

import bbh
from helpers import mesh_arrays

FAR_ORIGIN_EXTENTS = 2.0**6  # bbh/frame.h: kFarOriginBits


def far_rays(v: np.ndarray, n: int, distance: float, seed: int):
    """n rays from `distance` (in units of the mesh box's largest side) away from its centre,
    aimed at random points of its box."""
    rng = np.random.default_rng(seed)
    lo, hi = v.min(axis=0).astype(np.float64), v.max(axis=0).astype(np.float64)
    extent = float((hi - lo).max())
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    o = 0.5 * (lo + hi) + u * extent * distance
    d = lo + rng.random((n, 3)) * (hi - lo) - o
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return o.astype(np.float32), d.astype(np.float32)


def errors(hits, ref):
    return int((hits.hit & ~ref.hit).sum()), int((~hits.hit & ref.hit).sum())  # false hits, leaks


def mitsuba_hits(v, f, o, d):
    from bbh.comparisons.peers.mitsuba_native import MitsubaNativePeer

    return MitsubaNativePeer(v, f).trace(o, d)


def test_issue_unit_icosahedron_from_1e9():
    v, f = bbh.icosahedron()
    o, d = far_rays(v, 2000, 1e9 / float(np.ptp(v, axis=0).max()), seed=1)
    ref = bbh.brute_force(v, f, o, d, precision="float64")
    assert 0 < ref.hit.sum() < 200
    bvh = bbh.BBH(v, f, builder="sah")
    for traversal in bbh.TRAVERSALS:
        h = bvh.trace(o, d, traversal=traversal)
        np.testing.assert_array_equal(h.hit, ref.hit, err_msg=traversal)  # the robust classification
        # (which triangle: front and back faces lie within float32's rounding of t from 1e9)
        np.testing.assert_allclose(h.t[h.hit], ref.t[h.hit], rtol=2e-7, err_msg=traversal)
    mitsuba = mitsuba_hits(v, f, o, d)
    assert errors(h, ref)[0] <= errors(mitsuba, ref)[0]


def test_issue_bunny_from_1e5():
    v, f = mesh_arrays("bunny")
    o, d = far_rays(v, 5000, 1e5 / float(np.ptp(v, axis=0).max()), seed=2)
    ref = bbh.brute_force(v, f, o, d, precision="float64")
    assert ref.hit.sum() > 500
    fast = bbh.BBH(v, f, builder="sah").trace(o, d, traversal="wide8")
    assert errors(fast, ref) == (0, 0)
    false_hits, leaks = errors(mitsuba_hits(v, f, o, d), ref)
    print(f"\nbunny from 1e5: Mitsuba (Embree) false hits {false_hits}, leaks {leaks}; fast mode 0, 0")


@pytest.mark.parametrize("mesh", ["ico", "suzanne"])
@pytest.mark.parametrize("distance", [2.0**4, 2.0**12, 2.0**18, 2.0**24, 2.0**30])
def test_no_worse_than_embree_at_any_distance(mesh, distance):
    """Near origins keep the fast tests, whose errors there are Embree's kind; far ones take the
    robust tests: at every distance fast mode's false hits and leaks stay within Mitsuba's."""
    v, f = mesh_arrays(mesh)
    o, d = far_rays(v, 3000, distance, seed=int(np.log2(distance)))
    ref = bbh.brute_force(v, f, o, d, precision="float64")
    # (from 2^30 extents float32's direction rounding alone moves a ray by ~64 extents: few hit)
    assert ref.hit.sum() > 5
    fast = bbh.BBH(v, f, builder="sah").trace(o, d, traversal="wide8")
    ours, theirs = errors(fast, ref), errors(mitsuba_hits(v, f, o, d), ref)
    assert ours[0] <= theirs[0] and ours[1] <= max(theirs[1], 1), (ours, theirs)
    if distance > 2 * FAR_ORIGIN_EXTENTS:
        assert ours == (0, 0)


@pytest.mark.parametrize("scale", [1e-20, 1.0, 1e20])
def test_the_region_fast_mode_serves(scale):
    """Origins outside the tree's fast_origins box get robust mode's hits bitwise, on every
    traversal; origins inside get the fast tests (their own float32 brute force, bitwise). The box
    is the mesh's grown by 2^6 extents on every side."""
    v0, f = mesh_arrays("suzanne")
    v = (v0.astype(np.float64) * scale).astype(np.float32)
    bvh = bbh.BBH(v, f, builder="sah")
    (lo, hi) = (np.array(x, np.float64) for x in bvh._tree.fast_origins)
    vlo, vhi = v.min(axis=0).astype(np.float64), v.max(axis=0).astype(np.float64)
    grow = FAR_ORIGIN_EXTENTS * float((vhi - vlo).max())
    np.testing.assert_allclose(lo, vlo - grow, rtol=1e-6)
    np.testing.assert_allclose(hi, vhi + grow, rtol=1e-6)
    rng = np.random.default_rng(5)
    n = 2000
    target = vlo + rng.random((n, 3)) * (vhi - vlo)
    corner = np.where(rng.random((n, 3)) < 0.5, lo, hi)  # origins near the box's corners
    inside = np.arange(n) % 2 == 0
    o = corner * np.where(inside, 1 - 1e-3, 1 + 1e-3)[:, None] + 0.5 * (vlo + vhi) * 1e-3
    o, d = o.astype(np.float32), target - o
    d = (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)
    o64 = o.astype(np.float64)
    assert np.all(np.all((o64 >= lo) & (o64 <= hi), axis=1) == inside)
    ref = bbh.brute_force(v, f, o, d, precision="float64")
    assert ref.hit.mean() > 0.2
    fast_bf = bbh.brute_force(v, f, o, d)
    for traversal in bbh.TRAVERSALS:
        fast = bvh.trace(o, d, traversal=traversal)
        robust = bvh.trace(o, d, traversal=traversal, robust=True)
        np.testing.assert_array_equal(fast.prim[~inside], robust.prim[~inside], err_msg=traversal)
        np.testing.assert_array_equal(fast.t[~inside], robust.t[~inside], err_msg=traversal)
        np.testing.assert_array_equal(fast.prim, fast_bf.prim, err_msg=traversal)
        np.testing.assert_array_equal(fast.t, fast_bf.t, err_msg=traversal)
        np.testing.assert_array_equal(fast.hit[~inside], ref.hit[~inside], err_msg=traversal)
    assert np.any(fast.t[inside] != robust.t[inside])  # the near ones really took the fast tests
    ours, theirs = errors(fast, ref), errors(mitsuba_hits(v, f, o, d), ref)  # 64 extents away
    assert ours[0] <= theirs[0] and ours[1] <= max(theirs[1], 1), (ours, theirs)


def test_issue_mitsuba_bunny_scaled_by_1e_20_seen_from_1e_6():
    """Inside Mitsuba: a bunny scaled by 1e-20 through to_world and seen from 1e-6 away got 5,025
    false hits over `bbh` shapes and none over Mitsuba's own mesh."""
    import bbh.mitsuba  # noqa: F401  (makes the plugin loadable)
    from bbh.mitsuba.variants import use_variant

    mi = use_variant("llvm_ad_rgb")
    import drjit as dr

    from bbh.data import mesh_dir

    BUNNY_PLY = str(mesh_dir() / "bunny.ply")
    T = mi.ScalarTransform4f
    to_world = T().scale(1e-20)
    native = mi.load_dict({"type": "scene", "m": {"type": "ply", "filename": BUNNY_PLY, "to_world": to_world}})
    ours = mi.load_dict({"type": "scene", "m": {"type": "bbh", "filename": BUNNY_PLY, "to_world": to_world}})
    mesh = native.shapes()[0]
    v = np.array(mi.traverse(mesh)["vertex_positions"], np.float32).reshape(-1, 3)
    f = np.array(mi.traverse(mesh)["faces"], np.int32).reshape(-1, 3)
    o, d = far_rays(v, 3000, 1e-6 / float(np.ptp(v, axis=0).max()), seed=7)
    # from ~1e15 extents the float32 directions alone scatter the rays over 1e7 extents: float64
    # finds (almost) no hit, and every hit a tracer reports is false
    ref = bbh.brute_force(v, f, o, d, precision="float64")
    ray = mi.Ray3f(mi.Point3f(np.ascontiguousarray(o.T)), mi.Vector3f(np.ascontiguousarray(d.T)))
    for scene, label in ((native, "mitsuba"), (ours, "bbh")):
        pi = scene.ray_intersect_preliminary(ray)
        hit = np.array(pi.is_valid())
        dr.eval(pi.t)
        false_hits, leaks = int((hit & ~ref.hit).sum()), int((~hit & ref.hit).sum())
        print(f"\n{label}: false hits {false_hits}, leaks {leaks} of {len(o)} rays")
        if label == "bbh":
            assert false_hits == 0 and leaks == 0
