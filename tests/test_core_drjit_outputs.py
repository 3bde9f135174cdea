"""trace(output='drjit') on the CPU: the core writes the hits into Dr.Jit LLVM buffers, which
reach the plugin as the very arrays allocated (no NumPy -> Dr.Jit step), bitwise equal to the
NumPy path; Dr.Jit rays are read in place on the way in."""
from __future__ import annotations

import bbh
import bbh.mitsuba  # noqa: F401
import drjit as dr
import mitsuba as mi
import numpy as np
import pytest
from bbh.arrays import ray_components
from bbh.mitsuba.accel import BBHSceneAccel
from bbh.mitsuba.convert import hits_to_drjit

FIELDS = ("t", "u", "v", "prim", "box_tests", "tri_tests")


@pytest.fixture(autouse=True)
def _llvm():
    mi.set_variant("llvm_ad_rgb")


def _rays(n=3000):
    v, f = bbh.icosahedron()
    o, d = bbh.article_rays(v, n)
    return bbh.BBH(v, f, builder="sah"), o, d


def _ptr(a) -> int:
    return np.from_dlpack(a).ctypes.data


@pytest.mark.parametrize("traversal", ["wide8", "dirheur"])
def test_drjit_outputs_equal_numpy_outputs_bitwise(traversal):
    bvh, o, d = _rays()
    ref = bvh.trace(o, d, traversal=traversal, counters=True)
    ray = mi.Ray3f(mi.Point3f(np.ascontiguousarray(o.T)), mi.Vector3f(np.ascontiguousarray(d.T)))
    h = bvh.trace(ray.o, ray.d, tmax=ray.maxt, traversal=traversal, counters=True, output="drjit")
    kinds = {"t": mi.Float, "u": mi.Float, "v": mi.Float, "prim": mi.Int32, "box_tests": mi.UInt32,
             "tri_tests": mi.UInt32}
    for k in FIELDS:
        got = getattr(h, k)
        assert isinstance(got, kinds[k]), k
        assert np.array(got).tobytes() == getattr(ref, k).tobytes(), k
    assert h.totals == ref.totals
    # Dr.Jit's own kernels read what the core wrote (no stale copy on the Dr.Jit side).
    hit = ref.prim >= 0
    assert dr.count(h.prim >= 0)[0] == hit.sum()
    assert dr.sum(dr.select(h.prim >= 0, h.t, 0.0))[0] == pytest.approx(float(ref.t[hit].sum()), rel=1e-5)
    # Each field has its own buffer (dr.empty alone is one shared literal until evaluated).
    assert len({_ptr(getattr(h, k)) for k in FIELDS}) == len(FIELDS)


def test_hits_to_drjit_passes_the_allocated_arrays_through():
    bvh, o, d = _rays(500)
    h = bvh.trace(mi.Point3f(np.ascontiguousarray(o.T)), mi.Vector3f(np.ascontiguousarray(d.T)),
                  counters=True, output="drjit")
    before = {k: _ptr(getattr(h, k)) for k in FIELDS}
    out = hits_to_drjit(h, mi)
    for k in FIELDS:
        assert getattr(out, k) is getattr(h, k), k
        assert _ptr(getattr(out, k)) == before[k], k


def test_scene_accel_gets_the_cores_drjit_arrays(monkeypatch):
    scene = mi.load_dict({"type": "scene", "cube": {"type": "cube"}})
    accel = BBHSceneAccel(scene, mi)
    seen = []
    trace = accel.bvh.trace
    monkeypatch.setattr(accel.bvh, "trace", lambda *a, **k: seen.append(trace(*a, **k)) or seen[-1])
    n = 64
    x = dr.linspace(mi.Float, -0.5, 0.5, n)
    ray = mi.Ray3f(mi.Point3f(x, 0.25, 5.0), mi.Vector3f(0, 0, -1))
    h = accel.trace_hits(ray)
    assert h.t is seen[0].t and h.prim is seen[0].prim and h.u is seen[0].u and h.v is seen[0].v
    assert np.allclose(np.array(h.t), 4.0) and bool(dr.all(h.prim >= 0))
    assert bool(dr.all(accel.ray_test(ray)))


def test_drjit_rays_are_read_in_place():
    _, o, d = _rays(100)
    ray_o, ray_d = mi.Point3f(np.ascontiguousarray(o.T)), mi.Vector3f(np.ascontiguousarray(d.T))
    dr.eval(ray_o, ray_d)
    oc, dc, n = ray_components(ray_o, ray_d)
    assert n == 100
    for view, src in zip(oc + dc, (ray_o.x, ray_o.y, ray_o.z, ray_d.x, ray_d.y, ray_d.z)):
        assert view.ctypes.data == _ptr(src)


def test_drjit_output_with_literal_origin_and_active_mask():
    bvh, _, d = _rays(1000)
    cam = np.tile([[0, 0, 3]], (1000, 1)).astype(np.float32)
    active = np.arange(1000) % 3 != 0
    ref = bvh.trace(cam, d, active=active)
    h = bvh.trace(mi.Point3f(0, 0, 3), mi.Vector3f(np.ascontiguousarray(d.T)), active=mi.Bool(active),
                  output="drjit")
    assert dr.width(h.t) == 1000
    for k in ("t", "u", "v", "prim"):
        assert np.array(getattr(h, k)).tobytes() == getattr(ref, k).tobytes(), k


def test_output_argument_is_checked():
    bvh, o, d = _rays(10)
    with pytest.raises(ValueError, match="output"):
        bvh.trace(o, d, output="torch")
    with pytest.raises(ValueError, match="Dr.Jit rays"):
        bvh.trace(o, d, output="drjit")
    h = bvh.trace(o, d, output="numpy")
    assert isinstance(h.t, np.ndarray) and isinstance(h.prim, np.ndarray)
