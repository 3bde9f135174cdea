"""Counters: deterministic, and the article's two tweaks lower both counts on every mesh."""
from __future__ import annotations

import numpy as np
import pytest

import bbh
from bbh.bench import run_article_bench
from helpers import mesh_arrays, mesh_rays


@pytest.mark.parametrize("traversal", list(bbh.TRAVERSALS))
def test_counters_do_not_depend_on_thread_count(traversal):
    v, f = mesh_arrays("bunny")
    o, d = mesh_rays("bunny")
    bvh = bbh.BBH(v, f)
    one = bvh.trace(o, d, traversal=traversal, counters=True, threads=1)
    many = bvh.trace(o, d, traversal=traversal, counters=True, threads=3)
    np.testing.assert_array_equal(one.box_tests, many.box_tests)
    np.testing.assert_array_equal(one.tri_tests, many.tri_tests)
    assert one.totals == many.totals


def test_article_bench_is_reproducible_and_thread_independent():
    v, f = mesh_arrays("suzanne")
    bvh = bbh.BBH(v, f)
    a = run_article_bench(bvh, "suzanne", "dirheur", 50_000, seed=5, threads=1, production=False)
    b = run_article_bench(bvh, "suzanne", "dirheur", 50_000, seed=5, threads=2, production=False)
    c = run_article_bench(bvh, "suzanne", "dirheur", 50_000, seed=6, threads=2, production=False)
    assert (a.hits, a.box_tests, a.triangle_tests) == (b.hits, b.box_tests, b.triangle_tests)
    assert (a.box_tests, a.triangle_tests) != (c.box_tests, c.triangle_tests)


def test_bench_rays_are_the_rays_article_rays_returns():
    v, f = mesh_arrays("ico")
    bvh = bbh.BBH(v, f)
    o, d = bbh.article_rays(v, 20_000, seed=9)
    traced = bvh.trace(o, d, counters=True)
    bench = run_article_bench(bvh, "ico", "dirheur", 20_000, seed=9, production=False)
    assert bench.hits == int(traced.hit.sum())
    assert bench.box_tests == traced.totals["box_tests"]
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, rtol=1e-6)


@pytest.mark.parametrize("builder", bbh.BUILDERS)
def test_each_tweak_lowers_both_counts(mesh_name, builder):
    # One triangle per leaf, as in the article: the SAH default (leaves of up to 8) leaves the
    # icosahedron a two-level tree in which there is nothing for the heuristic to reorder.
    v, f = mesh_arrays(mesh_name)
    bvh = bbh.BBH(v, f, builder=builder, leaf_size=1)
    rows = {t: run_article_bench(bvh, mesh_name, t, 100_000, production=False) for t in ("baseline", "cutoff", "dirheur")}
    assert rows["baseline"].box_per_ray > rows["cutoff"].box_per_ray > rows["dirheur"].box_per_ray
    assert rows["baseline"].tri_per_ray > rows["cutoff"].tri_per_ray > rows["dirheur"].tri_per_ray
    assert rows["baseline"].hits == rows["cutoff"].hits == rows["dirheur"].hits


def test_counts_count_what_the_article_counts():
    """Baseline visits every node whose parent's box was hit: on a single-leaf tree one box
    test and every triangle per ray; counts are per ray exactly."""
    v, f = bbh.icosahedron()
    bvh = bbh.BBH(v, f, leaf_size=len(f))
    assert bvh.node_count == 1
    o, d = bbh.article_rays(v, 1000)
    h = bvh.trace(o, d, traversal="baseline", counters=True)
    assert np.all(h.box_tests == 1)
    assert np.all(h.tri_tests[h.hit] == len(f))
