"""The CUDA backend as far as a machine without a GPU can check it: the module and its CUDA
functions load and fail cleanly, CUDA arrays without a device give a clear ValueError, and
the way results are written into Dr.Jit arrays works (exercised on Dr.Jit's LLVM backend
with the CPU kernel). The traversal the kernels run is the CPU one, covered by the core tests.
The tests marked `gpu` run only where bbh.cuda.available() is true (scripts/gpu_check.sh
runs them there); elsewhere they are skipped, not passed.
"""
import os
import shutil

import numpy as np
import pytest

import bbh
from bbh import _core, cuda

GPU_OK, GPU_WHY = cuda.available()
needs_gpu = pytest.mark.skipif(not GPU_OK, reason=f"no usable CUDA device: {GPU_WHY}")


def nvcc_present() -> bool:
    """Whether the build could have found nvcc (CMake looks at CUDACXX, PATH, /usr/local/cuda);
    BBH_EXPECT_CUDA=0/1 overrides for builds configured with BBH_CUDA=OFF or an odd nvcc."""
    forced = os.environ.get("BBH_EXPECT_CUDA")
    if forced is not None:
        return forced == "1"
    return bool(os.environ.get("CUDACXX") or shutil.which("nvcc") or os.path.exists("/usr/local/cuda/bin/nvcc"))


class FakeCudaArray:
    """Claims to live on CUDA device 0 (DLPack device type 2) and holds nothing."""

    def __dlpack_device__(self):
        return (2, 0)

    def __dlpack__(self, stream=None):
        raise AssertionError("the data of a fake CUDA array must never be read")


@pytest.fixture(scope="module")
def ico():
    v, f = bbh.icosahedron()
    return bbh.BBH(v, f), v, f


def test_cuda_compiled_when_nvcc_was_present():
    assert _core.cuda_compiled == nvcc_present()


def test_available_gives_a_clean_reason():
    ok, why = cuda.available()
    assert isinstance(ok, bool) and isinstance(why, str)
    assert why.strip() and "\n" not in why and "Traceback" not in why
    if not _core.cuda_compiled:
        assert not ok and "compiled without CUDA" in why
    usable, reason, count = _core.cuda_status()
    assert usable == ok and reason == why and count >= 0
    if not ok and _core.cuda_compiled and not os.path.exists("/dev/nvidiactl"):
        assert "driver" in why or "device" in why


def test_cuda_array_without_device_raises_value_error(ico):
    if GPU_OK:
        pytest.skip("a CUDA device is usable here")
    bvh, _, _ = ico
    with pytest.raises(ValueError, match="CUDA arrays but the GPU path cannot run") as e:
        bvh.trace(FakeCudaArray(), np.zeros((1, 3), np.float32))
    assert GPU_WHY in str(e.value)
    with pytest.raises(ValueError, match="GPU path cannot run"):
        bvh.trace(np.zeros((1, 3), np.float32), FakeCudaArray(), any_hit=True)


def test_upload_without_device_fails_cleanly(ico):
    if GPU_OK:
        pytest.skip("a CUDA device is usable here")
    bvh, _, _ = ico
    with pytest.raises(RuntimeError, match="CUDA: ") as e:
        _core.cuda_upload(bvh._tree, 0, bbh.TRAVERSALS["dirheur"])
    if not _core.cuda_compiled:
        assert "compiled without CUDA" in str(e.value)


def test_unknown_cuda_array_library_is_refused():
    with pytest.raises(ValueError, match="not supported"):
        cuda._library(FakeCudaArray())


def test_device_totals_read_once():
    class CountingAdapter:
        reads = 0

        def to_numpy(self, a):
            CountingAdapter.reads += 1
            return np.asarray(a)

    totals = cuda.DeviceTotals(np.array([10, 7, 300, 40], np.uint64), CountingAdapter())
    assert dict(totals) == {"rays": 10, "hits": 7, "box_tests": 300, "tri_tests": 40}
    assert totals["hits"] == 7 and len(totals) == 4 and CountingAdapter.reads == 1


def test_drjit_result_buffers_are_fresh_and_written_in_place(ico):
    """The GPU path allocates results with the _DrJit adapter and lets the kernel write into
    them through DLPack. The same steps on Dr.Jit's LLVM backend, with the CPU kernel writing:
    every buffer is distinct, of the variant's types, and Dr.Jit sees the written values."""
    import drjit as dr
    from drjit.llvm.ad import Array3f, Float, Int, UInt

    bvh, v, _ = ico
    o, d = bbh.article_rays(v, 2000, seed=3)
    adapter = cuda._DrJit(Array3f(o.T))
    assert (adapter.Float, adapter.Int32, adapter.UInt32) == (Float, Int, UInt)
    t, u, w = (adapter.empty(len(o), "f32") for _ in range(3))
    prim, box, tri = adapter.empty(len(o), "i32"), adapter.empty(len(o), "u32"), adapter.empty(len(o), "u32")
    buffers = [t, u, w, prim, box, tri]
    assert len({b.index for b in buffers}) == len(buffers)  # distinct variables before any export
    pointers = {np.from_dlpack(b).ctypes.data for b in buffers}
    assert len(pointers) == len(buffers)
    tid = bbh.TRAVERSALS["dirheur"]
    (ox, oy, oz), (dx, dy, dz) = o.T, d.T
    _core.trace(bvh._tree, ox=ox, oy=oy, oz=oz, dx=dx, dy=dy, dz=dz, tmin=None, tmax=None, tmin_default=0.0,
                tmax_default=float("inf"), t=t, u=u, v=w, prim=prim, box_tests=box, tri_tests=tri, traversal=tid,
                any_hit=False, robust=False, counters=True, threads=1)
    ref = bvh.trace(o, d, counters=True, threads=1)
    assert ref.hit.sum() > 0
    # Read back through Dr.Jit arithmetic, so a stale or shared buffer would show.
    np.testing.assert_array_equal(np.array(prim + 0), ref.prim)
    np.testing.assert_array_equal(np.array(dr.select(dr.isfinite(t), t, -1.0)),
                                  np.where(ref.hit, ref.t, -1.0).astype(np.float32))
    np.testing.assert_array_equal(np.array(box * 1), ref.box_tests)
    assert np.array(dr.sum(tri)).item() == int(ref.tri_tests.sum())


# --- run only on a machine with a usable GPU (scripts/gpu_check.sh runs them there) ---

def _gpu_libraries():
    libs = []
    for name in ("torch", "cupy"):
        try:
            __import__(name)
            libs.append(name)
        except ImportError:
            pass
    return libs


def _to_device(lib, a):
    if lib == "torch":
        import torch

        return torch.from_numpy(np.ascontiguousarray(a)).cuda()
    import cupy

    return cupy.asarray(a)


def _host(lib, a):
    return a.cpu().numpy() if lib == "torch" else a.get()


@needs_gpu
@pytest.mark.parametrize("traversal", list(bbh.TRAVERSALS))
@pytest.mark.parametrize("mode", [{}, {"robust": True}, {"any_hit": True}])
def test_gpu_matches_cpu(traversal, mode):
    libs = _gpu_libraries()
    if not libs:
        pytest.skip("neither PyTorch nor CuPy is installed")
    v, f = bbh.named_mesh("suzanne")
    bvh = bbh.BBH(v, f)
    o, d = bbh.article_rays(v, 20000, seed=5)
    ref = bvh.trace(o, d, traversal=traversal, counters=True, **mode)
    for lib in libs:
        g = bvh.trace(_to_device(lib, o), _to_device(lib, d), traversal=traversal, counters=True, **mode)
        np.testing.assert_array_equal(_host(lib, g.prim), ref.prim)
        np.testing.assert_allclose(_host(lib, g.t), ref.t, rtol=1e-6)
        np.testing.assert_array_equal(_host(lib, g.box_tests).astype(np.uint32), ref.box_tests)
        assert dict(g.totals) == dict(ref.totals)


@needs_gpu
def test_gpu_drjit_arrays_in_and_out():
    import drjit as dr

    if not dr.has_backend(dr.JitBackend.CUDA):
        pytest.skip("Dr.Jit has no CUDA backend here")
    from drjit.cuda.ad import Array3f, Float, Int, UInt

    v, f = bbh.named_mesh("ico")
    bvh = bbh.BBH(v, f)
    o, d = bbh.article_rays(v, 5000, seed=9)
    ref = bvh.trace(o, d, counters=True)
    # Unevaluated inputs and an unevaluated read of the results: ordering is on Dr.Jit's stream.
    idx = dr.arange(UInt, len(o))
    lazy_o, lazy_d = dr.gather(Array3f, Array3f(o.T), idx), dr.gather(Array3f, Array3f(d.T), idx)
    g = bvh.trace(lazy_o, lazy_d, tmax=Float(np.inf), counters=True)
    assert (type(g.t), type(g.prim), type(g.box_tests)) == (Float, Int, UInt)
    np.testing.assert_array_equal(np.array(g.prim + 0), ref.prim)
    np.testing.assert_allclose(np.array(g.t), ref.t, rtol=1e-6)
    assert dict(g.totals) == dict(ref.totals)
