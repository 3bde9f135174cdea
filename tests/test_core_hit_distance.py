"""Fast mode's hit distance: Moller-Trumbore's t divides two dot products that both cancel where
a ray grazes its triangle (a relative error of about 2^-24 / cos), so once the hit triangle is
known its t is recomputed as the float64 distance to the triangle's plane, rounded once
(triangle.h: refined_t).

Issue 24: on camera rays into a scene of small bricks, fast mode's t differed from float64 with
a 99.9th percentile of 4.7e-6 (max 6.2e-5) against Embree's 3.5e-7; same-seed renders then
diverged on 1.5 % of their pixels. Mitsuba (Embree) is the bar.
"""
from __future__ import annotations

import numpy as np
import pytest

import bbh
from bbh.comparisons.stability.cases_fast_mode import bricks, camera_rays
from helpers import mesh_arrays, plane_t

HALF_ULP = 2.0**-24


def rel_t_errors(hits, ref):
    both = hits.hit & ref.hit & (hits.prim == ref.prim)
    return np.abs(hits.t[both].astype(np.float64) - ref.t[both]) / ref.t[both]


def mitsuba_errors(v, f, o, d, ref):
    from bbh.comparisons.peers.mitsuba_native import MitsubaNativePeer

    return rel_t_errors(MitsubaNativePeer(v, f).trace(o, d), ref)


@pytest.fixture(scope="module")
def brick_scene():
    v, f = bricks(3000, np.random.default_rng(24))  # 36,000 triangles
    o, d = camera_rays(96 * 96, (0.0, -9.0, 1.5), (0.0, 0.0, 0.2))
    return v, f, o, d, bbh.brute_force(v, f, o, d, precision="float64")


@pytest.mark.parametrize("traversal", ["dirheur", "wide", "wide8"])
def test_brick_camera_rays_t_tail_within_embree(brick_scene, traversal):
    v, f, o, d, ref = brick_scene
    hits = bbh.BBH(v, f, builder="sah").trace(o, d, traversal=traversal)
    err = rel_t_errors(hits, ref)
    assert len(err) > 0.9 * ref.hit.sum()
    theirs = mitsuba_errors(v, f, o, d, ref)
    p999, their_p999 = np.quantile(err, 0.999), np.quantile(theirs, 0.999)
    print(f"\n{traversal}: t error p99.9 {p999:.2g} (Mitsuba {their_p999:.2g}), max {err.max():.2g} "
          f"(Mitsuba {theirs.max():.2g})")
    assert p999 <= their_p999
    assert err.max() <= 1.1 * HALF_ULP  # float64's t rounded once (the reference's own error aside)


def test_grazing_rays_on_long_thin_triangles():
    """The stability suite's grazing rays (1e-6..1e-1 rad to long thin triangles): where fast
    mode hits the reference's triangle, its t is float64's rounded once."""
    from bbh.comparisons.stability import CASES

    p = CASES["grazing_thin"].build(20_000, np.random.default_rng(3))[0]
    ref = bbh.brute_force(p.vertices, p.faces, p.origins, p.directions, precision="float64")
    hits = bbh.BBH(p.vertices, p.faces, builder="sah").trace(p.origins, p.directions, traversal="wide8")
    err = rel_t_errors(hits, ref)
    assert len(err) > 1000
    assert err.max() <= 1.1 * HALF_ULP, err.max()


@pytest.mark.parametrize("offset", [1e2, 1e4])
def test_large_origin_offset(offset):
    """The brick scene and its camera moved by offset on every axis."""
    v, f = bricks(1500, np.random.default_rng(5))
    v = (v.astype(np.float64) + offset).astype(np.float32)
    o, d = camera_rays(64 * 64, np.array([0.0, -9.0, 1.5]) + offset, np.array([0.0, 0.0, 0.2]) + offset)
    ref = bbh.brute_force(v, f, o, d, precision="float64")
    hits = bbh.BBH(v, f, builder="sah").trace(o, d, traversal="wide8")
    err = rel_t_errors(hits, ref)
    assert len(err) > 0.9 * ref.hit.sum() > 500
    assert err.max() <= 1.1 * HALF_ULP, err.max()
    assert np.quantile(err, 0.999) <= np.quantile(mitsuba_errors(v, f, o, d, ref), 0.999)


@pytest.mark.parametrize("mesh", ["bunny", "suzanne", "ico"])
def test_t_is_the_float64_plane_distance_on_every_traversal(mesh):
    """Every traversal (and the float32 brute force) reports the same refined t: the plane
    distance of its hit triangle in float64, rounded once; u and v stay the test's own."""
    from helpers import mesh_rays

    v, f = mesh_arrays(mesh)
    o, d = mesh_rays(mesh)
    o, d = o[:20000], d[:20000]
    bvh = bbh.BBH(v, f, builder="sah")
    bf = bbh.brute_force(v, f, o, d)
    exact = plane_t(v, f, bf.prim[bf.hit], o[bf.hit], d[bf.hit])
    np.testing.assert_array_less(np.abs(bf.t[bf.hit] - exact), np.spacing(np.float32(exact)))
    for traversal in bbh.TRAVERSALS:
        h = bvh.trace(o, d, traversal=traversal)
        same = h.prim == bf.prim
        assert same.mean() > 0.9999, traversal
        np.testing.assert_array_equal(h.t[same], bf.t[same], err_msg=traversal)
