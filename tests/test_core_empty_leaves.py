"""Leaves that would be mostly empty space are split (builder.cpp: mostly_empty), and the batch
loop's sparse packets (one or two lanes on, as Embree sends them) trace as the full batch does.

A floor and a back wall in one leaf make a box the size of the room: every ray that starts inside
enters it and tests all four triangles, although SAH's surface areas would keep them together.
Split, each panel has a thin box of its own that rays heading elsewhere pass by."""
from __future__ import annotations

import numpy as np
import pytest

import bbh
from helpers import mesh_arrays, mesh_rays


def floor_and_wall():
    """Two perpendicular quads (four triangles) sharing an edge: a floor at y = 0, a wall at z = 0."""
    v = np.array([[-1, 0, 0], [1, 0, 0], [1, 0, 2], [-1, 0, 2],   # floor
                  [-1, 2, 0], [1, 2, 0]], np.float32)            # wall above the floor's back edge
    f = np.array([[0, 1, 2], [0, 2, 3], [0, 1, 5], [0, 5, 4]], np.uint32)
    return v, f


def rays_inside(n=4000, seed=3):
    rng = np.random.default_rng(seed)
    o = rng.uniform([-0.9, 0.1, 0.1], [0.9, 1.9, 1.9], size=(n, 3)).astype(np.float32)
    d = rng.normal(size=(n, 3)).astype(np.float32)
    return o, d


@pytest.mark.parametrize("builder", ["sah", "sbvh"])
def test_a_floor_and_a_wall_get_leaves_of_their_own(builder):
    v, f = floor_and_wall()
    bvh = bbh.BBH(v, f, builder=builder)
    assert bvh.leaf_count == 2, "the room-sized leaf was kept"
    o, d = rays_inside()
    h = bvh.trace(o, d, traversal="wide8", counters=True)
    ref = bbh.brute_force(v, f, o, d)
    np.testing.assert_array_equal(h.prim >= 0, ref.prim >= 0)
    both = ref.prim >= 0
    np.testing.assert_allclose(h.t[both], ref.t[both], rtol=1e-6)
    # Rays heading up and forward cross neither panel's box: no triangle tests at all.
    away = (d[:, 1] > 0) & (d[:, 2] > 0)
    assert away.any()
    assert np.all(h.tri_tests[away] == 0)
    # The others test only the panel they cross (two triangles), never all four.
    assert np.all(h.tri_tests <= 2)


def test_compact_leaves_stay_whole():
    """The rule leaves alone leaves whose triangles fill their box (the icosahedron's 20
    triangles stay in the leaves that SAH makes)."""
    v, f = mesh_arrays("ico")
    assert bbh.BBH(v, f, builder="sah").leaf_count == 3


@pytest.mark.parametrize("mesh_name", ["suzanne", "bunny"])
@pytest.mark.parametrize("any_hit", [False, True])
@pytest.mark.parametrize("robust", [False, True])
def test_sparse_packets_trace_as_the_full_batch(mesh_name, any_hit, robust):
    """Embree hands the plugin packets of eight with few lanes on; one or two lanes take the
    one-ray path (wide8_batch.h), three or more the packet's set-up: either way each lane's hit
    is bitwise the one the unmasked batch returns."""
    v, f = mesh_arrays(mesh_name)
    o, d = mesh_rays(mesh_name)
    o, d = o[:16000], d[:16000]
    bvh = bbh.BBH(v, f, builder="sah")
    full = bvh.trace(o, d, traversal="wide8", any_hit=any_hit, robust=robust)
    rng = np.random.default_rng(5)
    for on in (1, 2, 3, 8):
        mask = np.zeros(len(o), bool)
        for g in range(0, len(o), 8):
            mask[g + rng.choice(8, on, replace=False)] = True
        h = bvh.trace(o, d, traversal="wide8", any_hit=any_hit, robust=robust, active=mask)
        assert np.all(h.prim[~mask] == -1), f"{on} lanes on: an inactive lane was traced"
        np.testing.assert_array_equal(h.hit[mask], full.hit[mask], err_msg=f"{on} lanes on")
        if not any_hit:
            for name in ("t", "u", "v", "prim"):
                np.testing.assert_array_equal(getattr(h, name)[mask], getattr(full, name)[mask],
                                              err_msg=f"{on} lanes on: {name}")
