"""The array protocol shared by the CPU path (bbh.core) and the GPU path (bbh.cuda): how NumPy,
Dr.Jit and DLPack arrays are recognised and read without copies, and how a trace's tmin/tmax
(scalar or per-ray) are normalised."""
from __future__ import annotations

import numbers
import sys

import numpy as np


def is_drjit(a) -> bool:
    """Dr.Jit arrays, including Mitsuba's aliases (mitsuba.Point3f is a Dr.Jit type)."""
    dr = sys.modules.get("drjit")
    return dr is not None and dr.is_array_v(a)


def is_drjit_vector(a) -> bool:
    """A Dr.Jit 3-vector (Array3f / Point3f / Vector3f: x, y, z are separate buffers)."""
    if not is_drjit(a):
        return False
    import drjit as dr

    return dr.size_v(a) == 3 and dr.depth_v(a) == 2


def on_cuda_device(a) -> bool:
    """True for arrays that live on a CUDA device (DLPack device type 2 = kDLCUDA, 13 = managed)."""
    if is_drjit_vector(a):
        a = a.x
    dev = getattr(a, "__dlpack_device__", None)
    if dev is None or isinstance(a, np.ndarray):
        return False
    try:
        return dev()[0] in (2, 13)
    except Exception:
        return False


def drjit_component(c):
    """An evaluated 1-D Dr.Jit float32 array as a NumPy view of its buffer (DLPack, no copy)."""
    import drjit as dr

    dr.eval(c)
    if dr.type_v(c) != dr.VarType.Float32 or dr.depth_v(c) != 1:
        raise ValueError(f"Dr.Jit ray components must be float32, got {type(c).__name__}")
    return np.from_dlpack(c)


def components(a, name: str):
    """Three 1-D float32 views (x, y, z) of a ray array without copying where possible.

    Accepts NumPy-like (N, 3) arrays and Dr.Jit 3-vectors (Array3f / Point3f / Vector3f,
    whose x, y, z are separate buffers exported through DLPack).
    """
    if is_drjit_vector(a):
        return tuple(drjit_component(c) for c in (a.x, a.y, a.z))
    arr = np.asarray(a)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {arr.shape}")
    if arr.dtype != np.float32:
        if not np.issubdtype(arr.dtype, np.floating):
            raise ValueError(f"{name} must be floating point, got dtype {arr.dtype}")
        arr = arr.astype(np.float32)
    return arr[:, 0], arr[:, 1], arr[:, 2]


def ray_components(origins, directions):
    """Origin and direction components with a common length; Dr.Jit literals (size 1, e.g. a
    pinhole camera's origin) are broadcast with stride 0, not copied."""
    o = components(origins, "origins")
    d = components(directions, "directions")
    n = max(len(c) for c in o + d)
    comps = []
    for name, group in (("origins", o), ("directions", d)):
        for c in group:
            if len(c) == 1 and n != 1:
                c = np.broadcast_to(c, (n,))
            elif len(c) != n:
                raise ValueError(f"{name} has {len(c)} rays but the other ray array has {n}")
            comps.append(c)
    return tuple(comps[:3]), tuple(comps[3:]), n


def host_per_ray(x, name: str):
    """A per-ray tmin/tmax on the host: a float32 NumPy array (Dr.Jit arrays read in place)."""
    return drjit_component(x) if is_drjit(x) else np.asarray(x, dtype=np.float32)


def split_range(x, n: int, name: str, default: float, per_ray=host_per_ray, keep_single: bool = False):
    """One of a trace's tmin/tmax as (per-ray array or None, scalar).

    None -> (None, default); a real number -> (None, float(x)); otherwise per_ray(x, name) must
    give n entries -> (array, default). A single entry broadcast over n rays (a Dr.Jit literal)
    becomes the scalar, or with keep_single stays an array (the GPU broadcasts it with stride 0).
    """
    if x is None:
        return None, default
    if isinstance(x, numbers.Real) or np.isscalar(x) or (not is_drjit(x) and np.ndim(x) == 0):
        # a 0-d array (np.array(1.0)) is a scalar too
        try:
            return None, float(x)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a number or a per-ray array, got {x!r}") from None
    arr = per_ray(x, name)
    shape = arr.shape if hasattr(arr, "shape") else (len(arr),)
    if tuple(shape) == (1,) and n != 1:
        return (arr, default) if keep_single else (None, float(arr[0]))
    if tuple(shape) != (n,):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got {tuple(shape)}")
    return arr, default


def range_args(tmin, tmax, n: int) -> tuple:
    """The core's (tmin array | None, tmax array | None, tmin scalar, tmax scalar) arguments."""
    lo, lo_s = split_range(tmin, n, "tmin", 0.0)
    hi, hi_s = split_range(tmax, n, "tmax", float("inf"))
    return lo, hi, lo_s, hi_s
