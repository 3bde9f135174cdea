"""The node array is what the traversals assume: pre-order, skip/parent links, leaf ranges,
nested boxes, depth bounded by the trail's width."""
from __future__ import annotations

import numpy as np
import pytest

import bbh
from bbh import _core
from helpers import mesh_arrays


def check_tree(bvh: bbh.BBH) -> dict:
    nt = bvh.node_table()
    n = len(nt["right"])
    leaf = nt["count"] > 0
    covered = np.zeros(bvh.tri_count, int)
    ref_leaf = []
    for i in range(n):
        if leaf[i]:
            assert nt["skip"][i] == i + 1
            ids = nt["prim_ids"][nt["first"][i]:nt["first"][i] + nt["count"][i]]
            covered[ids] += 1
            ref_leaf.append(np.full(len(ids), i))
            tri = bvh.vertices[bvh.faces[ids]].reshape(-1, 3)
            if bvh.builder != "sbvh":
                assert np.all(tri >= nt["lo"][i]) and np.all(tri <= nt["hi"][i])
        else:
            left, right = i + 1, nt["right"][i]
            assert nt["parent"][left] == i and nt["parent"][right] == i
            assert nt["skip"][left] == right  # the left subtree ends where the right begins
            assert nt["skip"][right] == nt["skip"][i]
            for c in (left, right):
                assert np.all(nt["lo"][c] >= nt["lo"][i]) and np.all(nt["hi"][c] <= nt["hi"][i])
    assert nt["parent"][0] == -1 and nt["skip"][0] == n
    if bvh.builder == "sbvh":
        assert np.all(covered >= 1)  # every triangle in a leaf, some in several
        check_parts_cover_triangles(bvh, nt, np.concatenate(ref_leaf))
    else:
        np.testing.assert_array_equal(covered, 1)  # every triangle in exactly one leaf
    return nt


# Barycentric points on a triangle: its corners, points on its edges and inside.
_BARY = np.array([(a, b, 1 - a - b) for a in np.linspace(0, 1, 7) for b in np.linspace(0, 1, 7) if a + b <= 1 + 1e-12])


def check_parts_cover_triangles(bvh: bbh.BBH, nt: dict, ref_leaf: np.ndarray) -> None:
    """Spatial splits give each leaf the box of its part of a triangle: every point of every
    triangle lies in the box of one of the leaves that reference it."""
    ref_tri = nt["prim_ids"][np.concatenate([np.arange(nt["first"][i], nt["first"][i] + nt["count"][i])
                                             for i in np.flatnonzero(nt["count"] > 0)])]
    corners = bvh.vertices[bvh.faces].astype(np.float64)  # (T, 3, 3)
    points = np.einsum("kc,tcx->tkx", np.clip(_BARY, 0, 1), corners)  # (T, K, 3)
    p = points[ref_tri]
    inside = np.all((p >= nt["lo"][ref_leaf][:, None, :]) & (p <= nt["hi"][ref_leaf][:, None, :]), axis=2)
    hit = np.zeros(points.shape[:2], bool)
    np.logical_or.at(hit, ref_tri, inside)
    assert hit.all(), f"{(~hit).sum()} points of {(~hit.all(1)).sum()} triangles outside their leaves"


@pytest.mark.parametrize("builder", bbh.BUILDERS)
def test_tree_invariants(mesh_name, builder):
    v, f = mesh_arrays(mesh_name)
    check_tree(bbh.BBH(v, f, builder=builder))


def test_median_builder_splits_on_depth_mod_3():
    v, f = mesh_arrays("suzanne")
    bvh = bbh.BBH(v, f, builder="median", leaf_size=1)
    nt = check_tree(bvh)
    depth = np.zeros(len(nt["right"]), int)
    for i in range(1, len(depth)):
        depth[i] = depth[nt["parent"][i]] + 1
    inner = nt["count"] == 0
    np.testing.assert_array_equal(nt["axis"][inner], depth[inner] % 3)
    assert np.all(nt["count"][~inner] == 1)
    assert bvh.depth == depth.max() + 1


def chain_triangles() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Small triangles at 17^k along the three axes and three diagonals (k = -9..11, so that
    Moller-Trumbore's cubic terms stay in float range): with 16 bins the farthest centroid sits
    alone in the last bin, so binned SAH peels one triangle per level and would build about
    120 levels."""
    pos = 17.0 ** np.arange(-9, 12)
    zero = 0 * pos
    centres = np.concatenate([np.stack([pos, zero, zero], 1), np.stack([zero, pos, zero], 1),
                              np.stack([zero, zero, pos], 1), np.stack([pos, pos, pos], 1),
                              np.stack([pos, pos, zero], 1), np.stack([zero, pos, pos], 1)])
    size = 0.05 * centres.max(axis=1, keepdims=True)
    corners = np.array([[-1, -1, 0], [1, -1, 0], [0, 1, 0]], np.float64)
    v = (centres[:, None, :] + size[:, None, :] * corners[None]).reshape(-1, 3).astype(np.float32)
    return v, np.arange(len(v), dtype=np.int32).reshape(-1, 3), centres.astype(np.float32), size.astype(np.float32)


@pytest.mark.parametrize("traversal", list(bbh.TRAVERSALS))
def test_trees_deeper_than_the_trail_are_capped_and_correct(traversal):
    v, f, centres, size = chain_triangles()
    bvh = bbh.BBH(v, f, builder="sah", leaf_size=1)
    # The input asks for far more levels than the trail has bits; the builder stops at 64,
    # so the traversals use every trail bit and the deepest stack.
    assert bvh.depth == _core.max_depth
    check_tree(bvh)
    # One ray straight down onto every triangle (and one just beside each, which misses).
    o = np.concatenate([centres, centres + size * np.array([3, 0, 0], np.float32)]) + size.repeat(2, 0)[:, [0]] * [0, 0, 1]
    o = o.astype(np.float32)
    d = np.tile(np.array([[0, 0, -1]], np.float32), (len(o), 1))
    hits = bvh.trace(o, d, traversal=traversal)
    ref = bbh.brute_force(v, f, o, d)
    assert ref.hit[:len(centres)].all()
    np.testing.assert_array_equal(hits.hit, ref.hit)
    np.testing.assert_array_equal(hits.prim, ref.prim)
    np.testing.assert_allclose(hits.t[ref.hit], ref.t[ref.hit], rtol=1e-6)


@pytest.mark.parametrize("builder", bbh.BUILDERS)
def test_max_depth_forces_leaves_and_stays_correct(builder):
    v, f = mesh_arrays("suzanne")
    bvh = bbh.BBH(v, f, builder=builder, max_depth=4)
    nt = check_tree(bvh)
    assert bvh.depth == 4 and nt["count"].max() > 8
    o, d = bbh.article_rays(v, 5000)
    ref = bbh.brute_force(v, f, o, d)
    for t in bbh.TRAVERSALS:
        h = bvh.trace(o, d, traversal=t)
        np.testing.assert_array_equal(h.hit, ref.hit)


def test_equal_centroids_terminate():
    """Many triangles with one centroid: no plane separates them; the build must still end."""
    k = 1000
    base = np.array([[-1, -1, 0], [1, -1, 0], [0, 2, 0]], np.float32)
    angles = np.linspace(0, np.pi, k, endpoint=False)
    rot = np.stack([np.cos(angles), -np.sin(angles), np.sin(angles), np.cos(angles)], 1).reshape(k, 2, 2)
    v = np.concatenate([np.concatenate([base[:, :2] @ r.T, base[:, 2:]], 1) for r in rot]).astype(np.float32)
    f = np.arange(3 * k, dtype=np.int32).reshape(k, 3)
    for builder in bbh.BUILDERS:
        bvh = bbh.BBH(v, f, builder=builder)
        check_tree(bvh)
        o = np.tile([[0.1, 0.2, 5.0]], (10, 1)).astype(np.float32)
        d = np.tile([[0, 0, -1.0]], (10, 1)).astype(np.float32)
        assert np.all(bvh.trace(o, d).hit)


@pytest.mark.parametrize("builder", bbh.BUILDERS)
def test_parallel_build_gives_the_sequential_tree(builder, monkeypatch):
    """The multi-threaded build splices subtrees built on other threads: same arrays as one thread."""
    v, f = bbh.named_mesh("bunny")
    tables = []
    for threads in ("1", "2", "3"):
        monkeypatch.setenv("BBH_BUILD_THREADS", threads)
        tables.append(bbh.BBH(v, f, builder=builder).node_table())
    for other in tables[1:]:
        assert other.keys() == tables[0].keys()
        for key in tables[0]:
            np.testing.assert_array_equal(other[key], tables[0][key], err_msg=key)
