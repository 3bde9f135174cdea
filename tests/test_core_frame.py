"""The tree's 2^k frame is bounded by the mesh's extents (bbh/frame.h, builder.h: tree_frame), so
that Moller-Trumbore's products of two and three coordinates cannot overflow for any ray fast
mode serves.

Issue 24: sized to the typical triangle, the frame scaled a stack of 3,000 triangles shrinking
0.97x each (sizes 1 to 2e-40) by ~2^66: the large triangles' products overflowed and fast mode
missed all 1,500 rays, with every traversal, as did the float32 brute force that shares the
frame. The frame-free float32 reference (brute_force(frame=False)) shares none of it.
"""
from __future__ import annotations

import numpy as np
import pytest

import bbh
from bbh.comparisons.stability.cases_fast_mode import shrinking_stack

PRODUCT_BITS, COORD_BITS = 118, 119  # bbh/frame.h: kProductBits, kCoordBits


def stack_rays(v: np.ndarray, n: int, seed: int, tilt: float = 0.0):
    """n rays from 2 units above the stack's top, down (tilted by up to `tilt` rad) at points
    within 0.4 of its axis (all over the largest triangle)."""
    rng = np.random.default_rng(seed)
    top = float(v[:, 2].max())
    r = 0.4 * np.sqrt(rng.random(n))  # the largest triangle holds the disc of radius 1/sqrt(5)
    a = rng.uniform(0, 2 * np.pi, n)
    target = np.stack([r * np.cos(a), r * np.sin(a), np.zeros(n)], 1)
    d = np.tile([0.0, 0.0, -1.0], (n, 1))
    d[:, :2] = rng.uniform(-tilt, tilt, (n, 2))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = target - d * ((top + 2.0) / -d[:, 2])[:, None]
    return o.astype(np.float32), d.astype(np.float32)


def assert_matches_float64(hits, ref, label):
    np.testing.assert_array_equal(hits.hit, ref.hit, err_msg=label)
    same = hits.prim == ref.prim
    assert same.mean() > 0.999, f"{label}: {(~same).sum()} rays report another triangle than float64"
    rel = np.abs(hits.t[hits.hit] - ref.t[hits.hit]) / ref.t[hits.hit]
    assert rel.max() <= 1e-6, f"{label}: relative t error {rel.max():.2g}"


# The stack (3000 x 0.97), its 2500-triangle variant, the one that worked before (2000),
# and other shrink factors down to ~1e-40.
@pytest.mark.parametrize("count,shrink", [(3000, 0.97), (2500, 0.97), (2000, 0.97), (1800, 0.95), (870, 0.9),
                                          (430, 0.8)])
def test_shrinking_stack_hits_as_float64_does(count, shrink):
    v, f = shrinking_stack(count, shrink)
    o, d = stack_rays(v, 1500, seed=count)
    ref = bbh.brute_force(v, f, o, d, precision="float64")
    assert ref.hit.all()
    plain = bbh.brute_force(v, f, o, d, frame=False)  # the textbook float32 answer
    assert_matches_float64(plain, ref, "frame-free float32 brute force")
    in_frame = bbh.brute_force(v, f, o, d)
    assert_matches_float64(in_frame, ref, "float32 brute force in the tree's frame")
    for builder in ("median", "sah"):
        bvh = bbh.BBH(v, f, builder=builder)
        for traversal in bbh.TRAVERSALS:
            for robust in (False, True):
                h = bvh.trace(o, d, traversal=traversal, robust=robust)
                assert_matches_float64(h, ref, f"{count}x{shrink} {builder}/{traversal} robust={robust}")
                if not robust:  # the tree's arithmetic is its brute force's, bitwise
                    np.testing.assert_array_equal(h.prim, in_frame.prim)
                    np.testing.assert_array_equal(h.t, in_frame.t)


def test_tilted_rays_through_the_stack():
    v, f = shrinking_stack(3000, 0.97)
    o, d = stack_rays(v, 2000, seed=4, tilt=0.2)
    ref = bbh.brute_force(v, f, o, d, precision="float64")
    assert ref.hit.mean() > 0.9
    bvh = bbh.BBH(v, f, builder="sah")
    for traversal in ("dirheur", "wide", "wide8"):
        assert_matches_float64(bvh.trace(o, d, traversal=traversal), ref, traversal)


@pytest.mark.parametrize("low,high", [(-14, 8), (-31, -9), (15, 37)])
def test_triangles_over_many_decades_at_their_own_scales(low, high):
    """A chain of triangles of sizes 10^low..10^high (22 decades), each at a distance of its own
    size from the world's origin, rays from near each: the largest extents bound the frame, and
    the smallest triangles keep normal products (frame.h)."""
    sizes = 10.0 ** np.arange(low, high + 1, dtype=np.float64)
    tri = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    v = (tri[None] * sizes[:, None, None] + sizes[:, None, None] * np.array([2.0, 2.0, 2.0])).reshape(-1, 3)
    v = v.astype(np.float32)
    f = np.arange(len(v), dtype=np.int32).reshape(-1, 3)
    rng = np.random.default_rng(low + 100)
    k = rng.integers(0, len(sizes), 3000)
    b = 0.1 + 0.7 * rng.dirichlet(np.ones(3), len(k))
    target = (v.astype(np.float64)[f[k]] * b[:, :, None]).sum(axis=1)
    o = target + sizes[k, None] * np.array([0.9, 0.5, 0.7]) * rng.uniform(0.5, 2.0, len(k))[:, None]
    d = target - o
    o, d = o.astype(np.float32), (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)
    ref = bbh.brute_force(v, f, o, d, precision="float64")
    assert ref.hit.mean() > 0.99
    bvh = bbh.BBH(v, f, builder="sah")
    for traversal in ("baseline", "dirheur", "wide", "wide8"):
        assert_matches_float64(bvh.trace(o, d, traversal=traversal), ref, f"10^{low}..10^{high} {traversal}")


def expected_frame_exp(v: np.ndarray, f: np.ndarray) -> int:
    """The rule a refit must reproduce (builder.h: tree_frame), with e(x) the exponent for which
    2^(e-1) <= x < 2^e: k = min(floor((118 - e(E) - 2 e(S)) / 3), 119 - e(M)), clamped to
    [-125, 125]; M the largest |coordinate|, E the largest side of the mesh's box, S the
    largest side of any triangle's box."""
    tri = v.astype(np.float64)[f]
    e = lambda x: int(np.frexp(x)[1])  # noqa: E731
    big = float(np.abs(tri).max())
    extent = float((tri.reshape(-1, 3).max(axis=0) - tri.reshape(-1, 3).min(axis=0)).max())
    side = float((tri.max(axis=1) - tri.min(axis=1)).max()) or extent
    k = min((PRODUCT_BITS - e(extent) - 2 * e(side)) // 3, COORD_BITS - e(big))
    return min(max(k, -125), 125)


@pytest.mark.parametrize("mesh", ["ico", "suzanne", "bunny", "stack", "offset"])
@pytest.mark.parametrize("scale", [1e-35, 1e-12, 1.0, 3.0, 1e12, 1e33])
def test_frame_rule(mesh, scale):
    """k keeps E S^2 below 2^118 and every coordinate below 2^119 in the frame, as large as
    both allow (bbh/frame.h)."""
    if mesh == "stack":
        v, f = shrinking_stack(1000, 0.95)
    else:
        from helpers import mesh_arrays

        v, f = mesh_arrays("suzanne" if mesh == "offset" else mesh)
        if mesh == "offset":
            v = v + np.float32(1e4)
    v = (v.astype(np.float64) * scale).astype(np.float32)
    tree = bbh.BBH(v, f)._tree
    k = expected_frame_exp(v, f)
    assert tree.frame_exp == k
    tri = v.astype(np.float64)[f] * 2.0**k
    extent = float(np.ptp(tri.reshape(-1, 3), axis=0).max())
    side = float((tri.max(axis=1) - tri.min(axis=1)).max())
    assert extent * side**2 < 2.0**PRODUCT_BITS and float(np.abs(tri).max()) < 2.0**COORD_BITS
    if abs(k) < 125:  # as large as allowed: one more binade would break a bound
        assert extent * side**2 * 8 >= 2.0 ** (PRODUCT_BITS - 6) or float(np.abs(tri).max()) * 2 >= 2.0 ** COORD_BITS


@pytest.mark.parametrize("move", ["scaled_1e-20", "scaled_1e15", "offset_1e5", "stack"])
def test_refit_takes_the_frame_and_limits_a_build_would(move):
    """A refit to moved vertices chooses the frame and fast mode's far-origin region by the
    build's rule (refit.cpp calls builder.h's tree_frame), so the refitted tree's fast hits are
    bitwise its float32 brute force's, far origins included."""
    from helpers import mesh_arrays

    if move == "stack":  # the frame then follows the largest triangle, which the refit grows
        v0, f = shrinking_stack(1000, 0.95)
        v1 = v0.copy()
        v1[:3] *= np.float32(64.0)
    else:
        v0, f = mesh_arrays("suzanne")
        kind, amount = move.split("_")
        v1 = (v0.astype(np.float64) * float(amount) if kind == "scaled" else v0 + float(amount)).astype(np.float32)
    bvh = bbh.BBH(v0, f, builder="sah")
    o0, d0 = stack_rays(v0, 16, seed=1)
    for traversal in bbh.TRAVERSALS:  # every layout exists before the refit
        bvh.trace(o0, d0, traversal=traversal)
    frame_before = bvh._tree.frame_exp
    bvh.refit(v1)
    fresh = bbh.BBH(v1, f, builder="sah")._tree
    assert bvh._tree.frame_exp == fresh.frame_exp == expected_frame_exp(v1, f)
    assert move == "offset_1e5" or bvh._tree.frame_exp != frame_before  # the refit really changed it
    np.testing.assert_array_equal(np.array(bvh._tree.fast_origins), np.array(fresh.fast_origins))
    # near and far origins (up to 2^10 extents: beyond the fast region's 2^6)
    lo, hi = v1.min(axis=0).astype(np.float64), v1.max(axis=0).astype(np.float64)
    rng = np.random.default_rng(11)
    n = 3000
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    o = 0.5 * (lo + hi) + u * float((hi - lo).max()) * 2.0 ** rng.uniform(0, 10, (n, 1))
    d = lo + rng.random((n, 3)) * (hi - lo) - o
    o, d = o.astype(np.float32), (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)
    ref = bbh.brute_force(v1, f, o, d)
    assert ref.hit.mean() > 0.2
    for traversal in bbh.TRAVERSALS:
        h = bvh.trace(o, d, traversal=traversal)
        np.testing.assert_array_equal(h.t, ref.t, err_msg=f"{move} {traversal}")
        assert (h.prim == ref.prim).mean() > 0.999, f"{move} {traversal}"
