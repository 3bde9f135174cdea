"""Inactive rays cost nothing: an active mask, tmax <= tmin (the integrators' maxt = 0) and
tmax = -inf all skip the root, so counters show zero box and triangle tests for them."""
from __future__ import annotations

import numpy as np
import pytest

import bbh
from helpers import mesh_arrays, mesh_rays


def _inside_rays(v, n=2000, seed=1):
    """Rays from inside the mesh's box: every one would cost box tests if it were traced."""
    rng = np.random.default_rng(seed)
    lo, hi = v.min(axis=0), v.max(axis=0)
    o = rng.uniform(lo, hi, size=(n, 3)).astype(np.float32)
    d = rng.normal(size=(n, 3)).astype(np.float32)
    return o, d


@pytest.mark.parametrize("traversal", list(bbh.TRAVERSALS))
@pytest.mark.parametrize("robust", [False, True])
def test_inactive_lanes_cost_zero_box_tests(traversal, robust):
    v, f = mesh_arrays("ico")
    bvh = bbh.BBH(v, f, builder="sah", leaf_size=1)
    o, d = _inside_rays(v)
    n = len(o)
    live = bvh.trace(o, d, traversal=traversal, robust=robust, counters=True)
    assert np.all(live.box_tests > 0), "the check needs rays that cost box tests when traced"
    lane = np.arange(n)
    active = lane % 3 != 0
    masked_tmax = np.where(lane % 3 == 1, np.float32(0.0), np.float32(np.inf)).astype(np.float32)
    cases = {
        "active mask": dict(active=active),
        "maxt = 0": dict(tmax=masked_tmax),
        "tmax = -inf": dict(tmax=np.where(active, np.inf, -np.inf).astype(np.float32)),
        "tmax < tmin": dict(tmin=np.where(active, 0, 2).astype(np.float32), tmax=np.where(active, np.inf, 1).astype(np.float32)),
    }
    for label, kw in cases.items():
        h = bvh.trace(o, d, traversal=traversal, robust=robust, counters=True, **kw)
        off = ~active if label != "maxt = 0" else masked_tmax == 0
        assert np.all(h.box_tests[off] == 0), f"{label}: inactive lanes were traced"
        assert np.all(h.tri_tests[off] == 0), label
        assert np.all(h.prim[off] == -1) and np.all(np.isinf(h.t[off])), label
        # active lanes are untouched by their neighbours' masks
        on = ~off
        np.testing.assert_array_equal(h.prim[on], live.prim[on], err_msg=label)
        np.testing.assert_array_equal(h.box_tests[on], live.box_tests[on], err_msg=label)
        assert h.totals["box_tests"] == int(live.box_tests[on].sum()), label


def test_active_mask_accepts_bool_and_integer_arrays_and_checks_length():
    v, f = mesh_arrays("suzanne")
    o, d = mesh_rays("suzanne")
    o, d = o[:5000], d[:5000]
    bvh = bbh.BBH(v, f, builder="sah")
    ref = bvh.trace(o, d, traversal="wide")
    mask = np.zeros(len(o), bool)
    mask[::2] = True
    for m in (mask, mask.astype(np.int32), mask.astype(np.uint8)):
        h = bvh.trace(o, d, traversal="wide", active=m)
        np.testing.assert_array_equal(h.prim[mask], ref.prim[mask])
        assert np.all(h.prim[~mask] == -1)
    with pytest.raises(ValueError, match="active"):
        bvh.trace(o, d, active=mask[:-1])
