"""Every builder and traversal returns the brute-force closest hit on every mesh."""
from __future__ import annotations

import numpy as np
import pytest

import bbh
from helpers import mesh_arrays, mesh_rays, reference_hits


def assert_same_closest_hits(hits: bbh.Hits, ref: bbh.Hits, label: str) -> None:
    np.testing.assert_array_equal(hits.hit, ref.hit, err_msg=f"{label}: hit/miss differs from brute force")
    both = ref.hit
    np.testing.assert_allclose(hits.t[both], ref.t[both], rtol=1e-6, err_msg=f"{label}: t differs")
    # A different triangle is only allowed for an exact tie in t (a ray through a shared edge).
    other = both & (hits.prim != ref.prim)
    assert np.all(np.abs(hits.t[other] - ref.t[other]) <= 1e-6 * ref.t[other]), f"{label}: non-tie prim change"
    assert other.mean() < 1e-3, f"{label}: {other.sum()} ties is implausibly many"
    # The same triangle gives the same barycentrics: the intersector is shared code.
    same = both & (hits.prim == ref.prim)
    np.testing.assert_allclose(hits.u[same], ref.u[same], atol=1e-6)
    np.testing.assert_allclose(hits.v[same], ref.v[same], atol=1e-6)


@pytest.mark.slow  # the bunny's brute-force reference: about 40 s on 2 cores
@pytest.mark.parametrize("builder", bbh.BUILDERS)
@pytest.mark.parametrize("traversal", list(bbh.TRAVERSALS))
def test_traversal_matches_brute_force(mesh_name, builder, traversal):
    v, f = mesh_arrays(mesh_name)
    o, d = mesh_rays(mesh_name)
    bvh = bbh.BBH(v, f, builder=builder)
    hits = bvh.trace(o, d, traversal=traversal)
    assert_same_closest_hits(hits, reference_hits(mesh_name), f"{mesh_name}/{builder}/{traversal}")


@pytest.mark.parametrize("traversal", list(bbh.TRAVERSALS))
def test_counting_mode_returns_the_same_hits(traversal):
    v, f = mesh_arrays("suzanne")
    o, d = mesh_rays("suzanne")
    bvh = bbh.BBH(v, f)
    a = bvh.trace(o, d, traversal=traversal)
    b = bvh.trace(o, d, traversal=traversal, counters=True)
    np.testing.assert_array_equal(a.prim, b.prim)
    np.testing.assert_array_equal(a.t, b.t)
    assert b.box_tests is not None and b.box_tests.sum() == b.totals["box_tests"]
    assert b.tri_tests.sum() == b.totals["tri_tests"]
    assert a.box_tests is None and a.totals["box_tests"] == 0  # production mode counts nothing


@pytest.mark.parametrize("traversal", list(bbh.TRAVERSALS))
def test_any_hit_reports_a_real_hit_for_every_ray_that_hits(traversal):
    v, f = mesh_arrays("suzanne")
    o, d = mesh_rays("suzanne")
    bvh = bbh.BBH(v, f)
    closest = bvh.trace(o, d, traversal=traversal)
    anyh = bvh.trace(o, d, traversal=traversal, any_hit=True, counters=True)
    np.testing.assert_array_equal(anyh.hit, closest.hit)
    assert np.all(anyh.t[anyh.hit] >= closest.t[anyh.hit])
    full = bvh.trace(o, d, traversal=traversal, counters=True)
    assert anyh.totals["tri_tests"] < full.totals["tri_tests"]


def test_tmin_tmax_limit_the_accepted_range():
    v, f = mesh_arrays("ico")
    o, d = mesh_rays("ico")
    bvh = bbh.BBH(v, f)
    first = bvh.trace(o, d)
    hit = first.hit
    # tmax just below the first hit: that hit is excluded, so it is either a miss or farther.
    capped = bvh.trace(o, d, tmax=np.where(hit, first.t * 0.999, np.inf).astype(np.float32))
    assert not np.any(capped.hit[hit])  # a convex mesh: nothing is nearer than the first hit
    # tmin just past the first hit: the ray leaves through the far side of the convex mesh.
    beyond = bvh.trace(o, d, tmin=np.where(hit, first.t * 1.001, 0).astype(np.float32))
    assert np.all(beyond.t[hit] > first.t[hit])
    ref = bbh.brute_force(v, f, o, d, tmin=np.where(hit, first.t * 1.001, 0).astype(np.float32))
    np.testing.assert_array_equal(beyond.prim, ref.prim)
