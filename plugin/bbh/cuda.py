"""GPU path of bvh.trace: CUDA arrays in, the same BBH_HD traversal in CUDA kernels.

Rays given as Dr.Jit CUDA arrays (``cuda_ad_*`` variants), PyTorch or CuPy CUDA tensors are
read in place through DLPack (strided float32 components, as on the CPU); the results are
device arrays of the same library, allocated here. The tree is copied to the device once per
BBH and device (cached on the object, freed with it).

Stream ordering: the kernel is queued on the stream of the library the rays come from
(Dr.Jit's per-thread stream, ``torch.cuda.current_stream()``, CuPy's current stream), so it runs
after the work that produced the rays and before anything that later reads the results on that
stream; trace() returns without waiting. ``Hits.totals`` reads its four numbers back (one
synchronisation) on first access only.
"""
from __future__ import annotations

import ctypes
import functools
import os
import sys
from collections.abc import Mapping

from . import _core
from .arrays import is_drjit, on_cuda_device, split_range
from .hit_arrays import drjit_empty
from .hits import Hits
from .names import traversal_id
from .params import check_flag

_TOTAL_KEYS = ("rays", "hits", "box_tests", "tri_tests")


@functools.lru_cache(maxsize=1)
def _status() -> tuple[bool, str]:
    if not _core.cuda_compiled:
        return False, "this build of mitsuba-bbh was compiled without CUDA (nvcc was not found at build time)"
    try:
        usable, reason, _count = _core.cuda_status()
    except Exception as e:  # the C++ side never raises; this is belt and braces
        return False, f"querying CUDA failed: {e}"
    return bool(usable), str(reason)


def available() -> tuple[bool, str]:
    """(usable, reason): whether a CUDA device can run the kernels; if not, why (no build
    with CUDA, no driver, no device, too old a device). Never raises."""
    return _status()


def _library(a) -> str:
    """Which array library a CUDA array belongs to: 'drjit', 'torch' or 'cupy'."""
    if is_drjit(a):
        return "drjit"
    module = type(a).__module__.split(".")[0]
    if module in ("torch", "cupy"):
        return module
    raise ValueError(f"CUDA arrays of type {type(a).__module__}.{type(a).__name__} are not supported "
                     "(expected Dr.Jit, PyTorch or CuPy arrays)")


class _DrJit:
    """Dr.Jit CUDA arrays. Results are fresh buffers of their own (hit_arrays.drjit_empty) that the
    kernel fills in place, of the variant's own types (Float, Int32, UInt32)."""

    name = "drjit"

    def __init__(self, sample):
        import drjit as dr

        self.dr = dr
        self.Float = type(sample.x) if dr.size_v(sample) == 3 else type(sample)
        self.Int32 = dr.int32_array_t(self.Float)
        self.UInt32 = dr.uint32_array_t(self.Float)
        self.UInt64 = dr.uint64_array_t(self.Float)

    def components(self, a, name):
        dr = self.dr
        if not (dr.is_array_v(a) and dr.size_v(a) == 3 and dr.depth_v(a) == 2):
            raise ValueError(f"{name} must be a Dr.Jit 3-vector (e.g. mi.Point3f, ray.o), got {type(a).__name__}")
        comps = tuple(dr.detach(c) for c in (a.x, a.y, a.z))
        for c in comps:
            self.check_float(c, name)
        dr.eval(*comps)
        return comps

    def check_float(self, c, name):
        dr = self.dr
        if dr.type_v(c) != dr.VarType.Float32 or dr.depth_v(c) != 1 or not dr.is_cuda_v(c):
            raise ValueError(f"{name} must be Dr.Jit CUDA float32 arrays, got {type(c).__name__}")

    def per_ray(self, x, name):
        dr = self.dr
        if not dr.is_array_v(x):
            raise ValueError(f"{name} must be a scalar or a Dr.Jit CUDA Float like the rays, got {type(x).__name__}")
        x = dr.detach(x)
        self.check_float(x, name)
        dr.eval(x)
        return x

    def empty(self, n, kind):
        # The host path's helper: each array its own buffer from the start (dr.empty + dr.eval
        # leaves one undefined variable that arrays of one size and type share until exported).
        return drjit_empty({"f32": self.Float, "i32": self.Int32, "u32": self.UInt32, "u64": self.UInt64}[kind], n)

    def stream(self, sample):
        return _drjit_cuda_stream()

    def to_numpy(self, a):
        import numpy as np

        return np.array(a)


class _Torch:
    name = "torch"

    def __init__(self, sample):
        import torch

        self.torch = torch
        self.device = sample.device

    def components(self, a, name):
        torch = self.torch
        if not isinstance(a, torch.Tensor) or a.ndim != 2 or a.shape[1] != 3:
            raise ValueError(f"{name} must be a CUDA tensor of shape (N, 3), got {getattr(a, 'shape', type(a))}")
        if a.dtype != torch.float32:
            if not a.dtype.is_floating_point:
                raise ValueError(f"{name} must be floating point, got dtype {a.dtype}")
            a = a.float()
        if a.device != self.device:
            raise ValueError(f"{name} is on {a.device}, the other rays on {self.device}")
        a = a.detach()
        return a[:, 0], a[:, 1], a[:, 2]

    def per_ray(self, x, name):
        torch = self.torch
        if not isinstance(x, torch.Tensor) or x.device != self.device or x.ndim != 1:
            raise ValueError(f"{name} must be a scalar or a 1-D tensor on {self.device}")
        return x.detach().float()

    def empty(self, n, kind):
        torch = self.torch
        # PyTorch has no full uint32/uint64 support: the counters are int32 (they stay far below
        # 2**31), the totals int64 (below 2**63).
        dtype = {"f32": torch.float32, "i32": torch.int32, "u32": torch.int32, "u64": torch.int64}[kind]
        return torch.empty(n, dtype=dtype, device=self.device)

    def stream(self, sample):
        return int(self.torch.cuda.current_stream(self.device).cuda_stream)

    def to_numpy(self, a):
        return a.cpu().numpy()


class _CuPy:
    name = "cupy"

    def __init__(self, sample):
        import cupy

        self.cp = cupy
        self.device = sample.device

    def components(self, a, name):
        cp = self.cp
        if not isinstance(a, cp.ndarray) or a.ndim != 2 or a.shape[1] != 3:
            raise ValueError(f"{name} must be a CuPy array of shape (N, 3), got {getattr(a, 'shape', type(a))}")
        if a.dtype != cp.float32:
            if a.dtype.kind != "f":
                raise ValueError(f"{name} must be floating point, got dtype {a.dtype}")
            a = a.astype(cp.float32)
        if a.device != self.device:
            raise ValueError(f"{name} is on {a.device}, the other rays on {self.device}")
        return a[:, 0], a[:, 1], a[:, 2]

    def per_ray(self, x, name):
        cp = self.cp
        if not isinstance(x, cp.ndarray) or x.device != self.device or x.ndim != 1:
            raise ValueError(f"{name} must be a scalar or a 1-D CuPy array on {self.device}")
        return x.astype(cp.float32, copy=False)

    def empty(self, n, kind):
        cp = self.cp
        dtype = {"f32": cp.float32, "i32": cp.int32, "u32": cp.uint32, "u64": cp.uint64}[kind]
        with self.device:
            return cp.empty(n, dtype=dtype)

    def stream(self, sample):
        with self.device:
            return int(self.cp.cuda.get_current_stream().ptr)

    def to_numpy(self, a):
        return self.cp.asnumpy(a)


_ADAPTERS = {"drjit": _DrJit, "torch": _Torch, "cupy": _CuPy}


@functools.lru_cache(maxsize=1)
def _drjit_stream_function():
    """jit_cuda_stream() of Dr.Jit's core library (C++ linkage, hence the mangled name): the
    CUDA stream Dr.Jit queues the calling thread's kernels on. None if this Dr.Jit lacks it."""
    import drjit

    path = os.path.join(os.path.dirname(drjit.__file__), "libdrjit-core.so")
    try:
        lib = ctypes.CDLL(path)  # already loaded by drjit: this returns the same handle
        fn = lib["_Z15jit_cuda_streamv"]
    except (OSError, AttributeError):
        return None
    fn.restype = ctypes.c_void_p
    fn.argtypes = []
    return fn


def _drjit_cuda_stream():
    """Dr.Jit's stream, or None (then trace() synchronises around the launch instead)."""
    fn = _drjit_stream_function()
    return None if fn is None else int(fn() or 0)


class DeviceTotals(Mapping):
    """Hits.totals of a GPU trace: rays, hits, box_tests, tri_tests (the last two 0 without
    counters). The device buffer is read back, with one synchronisation, on first access."""

    def __init__(self, buffer, adapter):
        self._buffer, self._adapter, self._values = buffer, adapter, None

    def _read(self) -> dict:
        if self._values is None:
            vals = self._adapter.to_numpy(self._buffer)
            self._values = {k: int(x) for k, x in zip(_TOTAL_KEYS, vals)}
            self._buffer = None
        return self._values

    def __getitem__(self, key):
        return self._read()[key]

    def __iter__(self):
        return iter(_TOTAL_KEYS)

    def __len__(self):
        return len(_TOTAL_KEYS)

    def __repr__(self):
        return repr(self._read())


def device_tree(bvh, device: int, traversal_id: int):
    """The BBH's tree on `device`, uploaded on first use and cached on the BBH object (freed
    with it); uploaded again, with the wide layout, the first time a traversal needs it."""
    cache = bvh.__dict__.setdefault("_cuda_trees", {})
    tree = cache.get(device)
    if tree is None or not tree.complete_for(traversal_id):
        cache.pop(device, None)  # free the old copy first
        tree = cache[device] = _core.cuda_upload(bvh._tree, int(device), int(traversal_id))
    return tree


def trace(bvh, origins, directions, tmin=None, tmax=None, traversal: str = "dirheur", counters: bool = False,
          robust: bool = False, any_hit: bool = False, sync: bool = False):
    """bvh.trace for CUDA arrays (called by BBH.trace); returns Hits of device arrays.

    sync=True waits for the kernel before returning (for timing); otherwise the results are
    ordered on the rays' stream as described in the module docstring.
    """
    counters, robust = check_flag(counters, "counters"), check_flag(robust, "robust")
    any_hit, sync = check_flag(any_hit, "any_hit"), check_flag(sync, "sync")
    ok, why = available()
    if not ok:
        raise ValueError(f"the rays are CUDA arrays but the GPU path cannot run: {why}")
    tid = traversal_id(traversal)
    if not (on_cuda_device(origins) and on_cuda_device(directions)):
        raise ValueError("origins and directions must both be CUDA arrays (or both host arrays)")
    lib_o, lib_d = _library(origins), _library(directions)
    if lib_o != lib_d:
        raise ValueError(f"origins ({lib_o}) and directions ({lib_d}) come from different array libraries")
    adapter = _ADAPTERS[lib_o](origins)
    o = adapter.components(origins, "origins")
    d = adapter.components(directions, "directions")
    n = max(len(c) for c in o + d)
    for c in o + d:
        if len(c) not in (1, n):
            raise ValueError(f"ray arrays disagree in length: {len(c)} vs {n} rays")
    # Size-1 arrays stay arrays: broadcast with stride 0 on the device, no read-back.
    tmin_a, tmin_s = split_range(tmin, n, "tmin", 0.0, adapter.per_ray, keep_single=True)
    tmax_a, tmax_s = split_range(tmax, n, "tmax", float("inf"), adapter.per_ray, keep_single=True)

    device = _device_id(o[0])
    tree = device_tree(bvh, device, tid)
    t, u, v = (adapter.empty(n, "f32") for _ in range(3))
    prim = adapter.empty(n, "i32")
    box = adapter.empty(n, "u32") if counters else None
    tri = adapter.empty(n, "u32") if counters else None
    totals = adapter.empty(4, "u64")
    stream = adapter.stream(origins)
    if stream is None:  # no Dr.Jit stream handle: order by synchronising before and after
        import drjit as dr

        dr.sync_thread()
        stream, sync = 0, True
    _core.cuda_trace(tree, n, *o, *d, tmin_a, tmax_a,
                     tmin_s, tmax_s,
                     t, u, v, prim, box, tri, totals, tid, bool(any_hit), bool(robust), bool(counters), stream)
    if sync:
        _core.cuda_synchronize(device, stream)
    return Hits(t, prim, u, v, box, tri, DeviceTotals(totals, adapter))


def _device_id(a) -> int:
    return int(a.__dlpack_device__()[1])


def synchronize(hits) -> None:
    """Waits until the GPU trace that produced `hits` is done (for timing)."""
    lib = _library(hits.t)
    if lib == "drjit":
        import drjit as dr

        dr.sync_thread()
    elif lib == "torch":
        sys.modules["torch"].cuda.synchronize(hits.t.device)
    else:
        hits.t.device.synchronize()
