"""The sbvh builder: spatial splits where long triangles cross many small ones, within their
budget, with the hits of brute force on every traversal, robust mode and any-hit queries
included, and after a refit."""
from __future__ import annotations

import numpy as np
import pytest

import bbh
from bbh.comparisons.builder_benchmark import bunny_with_slivers
from helpers import random_rays
from test_core_agreement import assert_same_closest_hits
from test_core_structure import check_tree


@pytest.fixture(scope="module")
def slivers():
    v, f = bunny_with_slivers()
    o, d = random_rays(v, 4_000)
    return v, f, o, d, bbh.brute_force(v, f, o, d), bbh.brute_force(v, f, o, d, robust=True)


def test_spatial_splits_cut_the_slivers_box_tests_within_the_budget(slivers):
    v, f, o, d, _, _ = slivers
    sah, sbvh = bbh.BBH(v, f, builder="sah"), bbh.BBH(v, f, builder="sbvh")
    refs = sbvh._tree.ref_count
    assert sah._tree.ref_count == len(f)
    assert len(f) < refs <= len(f) + int(0.3 * len(f))  # split some, within the 30 % budget
    check_tree(sbvh)
    cost = {name: t.trace(o, d, traversal="wide8", counters=True) for name, t in (("sah", sah), ("sbvh", sbvh))}
    assert cost["sbvh"].box_tests.mean() < 0.8 * cost["sah"].box_tests.mean()
    assert cost["sbvh"].tri_tests.mean() < 0.8 * cost["sah"].tri_tests.mean()


@pytest.mark.parametrize("traversal", list(bbh.TRAVERSALS))
def test_a_tree_with_spatial_splits_finds_the_brute_force_hits(slivers, traversal):
    v, f, o, d, ref, robust_ref = slivers
    bvh = bbh.BBH(v, f, builder="sbvh")
    assert_same_closest_hits(bvh.trace(o, d, traversal=traversal), ref, f"slivers/sbvh/{traversal}")
    robust = bvh.trace(o, d, traversal=traversal, robust=True)
    assert_same_closest_hits(robust, robust_ref, f"slivers/sbvh/{traversal}/robust")
    # A triangle referenced twice is still one hit: any-hit finds a hit exactly where there is one.
    tmax = np.where(ref.hit, ref.t * 1.5, 1e3).astype(np.float32)
    anyhit = bvh.trace(o, d, traversal=traversal, any_hit=True, tmax=tmax)
    np.testing.assert_array_equal(anyhit.hit, ref.hit)


@pytest.mark.parametrize("move", [0.002, 0.05])  # the bunny is about 0.15 across
def test_a_refitted_tree_with_spatial_splits_finds_the_new_hits(slivers, move):
    v, f, o, d, _, _ = slivers
    bvh = bbh.BBH(v, f, builder="sbvh")
    moved = (v + np.random.default_rng(5).normal(size=v.shape) * move).astype(np.float32)
    bvh.refit(moved)
    check_tree(bvh)  # each triangle's parts, clipped to its references' regions, still cover it
    assert_same_closest_hits(bvh.trace(o, d, traversal="wide8"), bbh.brute_force(moved, f, o, d), "slivers/sbvh/refit")


def test_a_refit_in_place_keeps_the_split_parts_tight(slivers):
    v, f = slivers[:2]
    bvh = bbh.BBH(v, f, builder="sbvh")
    o, d = slivers[2:4]
    before = bvh.trace(o, d, traversal="wide8", counters=True)
    built = bvh.sah_cost("wide8")
    bvh.refit(v)
    after = bvh.trace(o, d, traversal="wide8", counters=True)
    # The cut references are clipped to their regions again, not bounded whole (which cost 7x).
    assert bvh.sah_cost("wide8") == pytest.approx(built, rel=0.01)
    assert after.box_tests.mean() <= before.box_tests.mean() * 1.01
    np.testing.assert_array_equal(after.t, before.t)
    np.testing.assert_array_equal(after.prim, before.prim)
