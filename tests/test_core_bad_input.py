"""Bad input: clear errors naming the problem and the first offender; bad rays just miss."""
from __future__ import annotations

import numpy as np
import pytest

import bbh


def ico():
    return bbh.icosahedron()


def test_nan_vertex_is_named():
    v, f = ico()
    v[5, 1] = np.nan
    v[7, 0] = np.inf
    with pytest.raises(ValueError, match="vertex 5 is not finite"):
        bbh.BBH(v, f)


def test_float64_overflow_to_inf_is_caught():
    v, f = ico()
    v = v.astype(np.float64)
    v[3, 2] = 1e300
    with pytest.raises(ValueError, match="vertex 3"):
        bbh.BBH(v, f)


@pytest.mark.parametrize("bad,index", [(-1, 4), (12, 4)])
def test_face_index_out_of_range_is_named(bad, index):
    v, f = ico()
    f[index, 1] = bad
    with pytest.raises(ValueError, match=f"face {index} has a vertex index out of range"):
        bbh.BBH(v, f)


@pytest.mark.parametrize("vshape,fshape", [((12, 2), (20, 3)), ((12, 3), (20, 4)), ((36,), (20, 3))])
def test_wrong_shapes(vshape, fshape):
    with pytest.raises(ValueError, match="must have shape"):
        bbh.BBH(np.zeros(vshape, np.float32), np.zeros(fshape, np.int32))


def test_wrong_dtypes():
    v, f = ico()
    with pytest.raises(ValueError, match="floating point"):
        bbh.BBH(v.astype(str), f)
    with pytest.raises(ValueError, match="integers"):
        bbh.BBH(v, f.astype(np.float32))


def test_bad_options():
    v, f = ico()
    with pytest.raises(ValueError, match="unknown builder"):
        bbh.BBH(v, f, builder="octree")
    with pytest.raises(ValueError, match="leaf_size"):
        bbh.BBH(v, f, leaf_size=0)
    with pytest.raises(ValueError, match="max_depth"):
        bbh.BBH(v, f, max_depth=65)
    bvh = bbh.BBH(v, f)
    o, d = bbh.article_rays(v, 10)
    with pytest.raises(ValueError, match="unknown traversal"):
        bvh.trace(o, d, traversal="bogus")
    with pytest.raises(ValueError, match="directions"):
        bvh.trace(o, d[:5])
    with pytest.raises(ValueError, match=r"shape \(N, 3\)"):
        bvh.trace(o[:, :2], d)
    with pytest.raises(ValueError, match="tmax"):
        bvh.trace(o, d, tmax=np.ones(3, np.float32))
    with pytest.raises(ValueError, match="threads"):
        bvh.trace(o, d, threads=0)


def test_empty_mesh_builds_and_every_ray_misses():
    bvh = bbh.BBH(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32))
    assert bvh.node_count == 0
    o = np.zeros((100, 3), np.float32)
    d = np.tile([[0, 0, 1]], (100, 1)).astype(np.float32)
    for t in bbh.TRAVERSALS:
        h = bvh.trace(o, d, traversal=t, counters=True)
        assert np.all(h.prim == -1) and np.all(np.isinf(h.t))
        assert h.totals["box_tests"] == 0


@pytest.mark.parametrize("traversal", list(bbh.TRAVERSALS))
@pytest.mark.parametrize("robust", [False, True])
def test_degenerate_rays_miss(traversal, robust):
    v, f = ico()
    bvh = bbh.BBH(v, f)
    nan, inf = np.float32(np.nan), np.float32(np.inf)
    o = np.array([[0, 0, 3]] * 7, np.float32)
    d = np.array([[0, 0, 0], [nan, 0, -1], [0, 0, -inf], [0, 0, -1], [0, 0, -1], [0, 0, -1], [0, 0, -1]], np.float32)
    o[3] = [nan, 0, 3]
    o[4] = [0, inf, 3]
    tmin = np.array([0, 0, 0, 0, 0, nan, 2], np.float32)
    tmax = np.array([inf, inf, inf, inf, inf, inf, 1], np.float32)  # last: tmin > tmax
    h = bvh.trace(o, d, tmin=tmin, tmax=tmax, traversal=traversal, robust=robust)
    assert np.all(h.prim == -1) and np.all(np.isinf(h.t))
    # and the same rays made valid do hit
    ok = bvh.trace(np.array([[0, 0, 3]], np.float32), np.array([[0, 0, -1]], np.float32), traversal=traversal)
    assert ok.prim[0] >= 0


def test_axis_aligned_rays_with_signed_zero_components():
    v, f = ico()
    bvh = bbh.BBH(v, f)
    neg0 = np.float32(-0.0)
    d = np.array([[0, 0, -1], [neg0, neg0, -1], [1, 0, 0], [neg0, 1, neg0], [0, neg0, 1]], np.float32)
    o = -3 * d + np.array([0.11, 0.07, 0.05], np.float32) * (d == 0)  # off the edges: no ties
    for t in bbh.TRAVERSALS:
        h = bvh.trace(o, d, traversal=t)
        ref = bbh.brute_force(v, f, o, d)
        assert np.all(h.hit) and np.array_equal(h.prim, ref.prim)


def test_missing_mesh_file():
    with pytest.raises(FileNotFoundError, match="not found"):
        bbh.load_mesh("/nonexistent/mesh.ply")
