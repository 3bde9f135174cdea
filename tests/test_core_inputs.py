"""Array inputs: NumPy layouts and Dr.Jit arrays are read without copies where possible."""
from __future__ import annotations

import numpy as np

import bbh
from bbh.arrays import components as _components


def test_numpy_float32_rows_are_viewed_not_copied():
    a = np.random.default_rng(0).normal(size=(100, 3)).astype(np.float32)
    x, y, z = _components(a, "origins")
    assert np.shares_memory(x, a) and np.shares_memory(z, a)


def test_transposed_and_float64_inputs_give_the_same_hits():
    v, f = bbh.icosahedron()
    bvh = bbh.BBH(v, f)
    o, d = bbh.article_rays(v, 2000)
    ref = bvh.trace(o, d)
    soa_o = np.ascontiguousarray(o.T).T  # (N,3) view of a (3,N) buffer: strided components
    assert not soa_o.flags.c_contiguous
    h = bvh.trace(soa_o, d.astype(np.float64))
    np.testing.assert_array_equal(h.prim, ref.prim)
    np.testing.assert_array_equal(h.t, ref.t)


def test_drjit_arrays_are_accepted():
    import mitsuba as mi

    mi.set_variant("llvm_ad_rgb")
    v, f = bbh.icosahedron()
    bvh = bbh.BBH(v, f)
    o, d = bbh.article_rays(v, 2000)
    ref = bvh.trace(o, d)
    ray = mi.Ray3f(mi.Point3f(np.ascontiguousarray(o.T)), mi.Vector3f(np.ascontiguousarray(d.T)))
    h = bvh.trace(ray.o, ray.d, tmax=ray.maxt)  # maxt is a size-1 literal: broadcast
    np.testing.assert_array_equal(h.prim, ref.prim)
    np.testing.assert_array_equal(h.t, ref.t)
    # a literal origin (one camera position for all rays) is broadcast, not rejected
    cam = bvh.trace(mi.Point3f(0, 0, 3), ray.d)
    ref_cam = bvh.trace(np.tile([[0, 0, 3]], (2000, 1)).astype(np.float32), d)
    np.testing.assert_array_equal(cam.prim, ref_cam.prim)
