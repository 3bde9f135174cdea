"""The arrays a CPU trace writes its hits into: NumPy arrays, or Dr.Jit LLVM arrays whose own
buffers the core fills in place (nanobind reads their pointers through DLPack), so a Dr.Jit
caller gets its hits as Dr.Jit arrays without a NumPy step, as the CUDA path already does."""
from __future__ import annotations

import numpy as np

from .arrays import is_drjit, is_drjit_vector

# bvh.trace(output=...): None is the backend's default (NumPy on the host, the rays' own library
# on CUDA).
OUTPUTS = (None, "numpy", "drjit")


def check_output(output):
    if output not in OUTPUTS:
        raise ValueError(f"output must be 'numpy' or 'drjit' (or None for the default), got {output!r}")
    return output


def drjit_float_type(origins, directions):
    """The Dr.Jit LLVM float32 array type of the rays (a 3-vector's component type): the
    variant whose Float/Int32/UInt32 the hits get. ValueError when neither is a Dr.Jit LLVM array."""
    for a in (origins, directions):
        if not is_drjit(a):
            continue
        import drjit as dr

        t = type(a.x) if is_drjit_vector(a) else type(a)
        if (dr.is_jit_v(t) and dr.backend_v(t) == dr.JitBackend.LLVM and dr.depth_v(t) == 1
                and dr.type_v(t) == dr.VarType.Float32):
            return t
        raise ValueError(f"output='drjit' on the CPU needs Dr.Jit LLVM float32 rays, got {type(a).__name__}")
    raise ValueError("output='drjit' needs Dr.Jit rays (e.g. mi.Point3f, ray.o); NumPy rays give NumPy hits")


def drjit_empty(array_type, n: int):
    """n uninitialised entries of `array_type` in a buffer of their own. dr.empty alone is an
    undefined literal that every such array shares until something evaluates it; make_opaque
    gives this one its memory now, so the pointer the core writes through is the one the
    returned array reads (Dr.Jit keeps no other copy of a memory-backed variable)."""
    import drjit as dr

    a = dr.empty(array_type, n)
    dr.make_opaque(a)
    return a


def host_hit_arrays(n: int, counters: bool, drjit_float=None) -> dict:
    """The core's output arguments t, u, v, prim, box_tests, tri_tests for n rays: NumPy
    arrays, or with drjit_float (a Dr.Jit LLVM Float type) arrays of that variant."""
    if drjit_float is None:
        f32 = lambda: np.empty(n, np.float32)
        i32, u32 = (lambda: np.empty(n, np.int32)), (lambda: np.zeros(n, np.uint32))
    else:
        import drjit as dr

        f32 = lambda: drjit_empty(drjit_float, n)
        i32 = lambda: drjit_empty(dr.int32_array_t(drjit_float), n)
        u32 = lambda: drjit_empty(dr.uint32_array_t(drjit_float), n)  # the core writes every entry
    return {"t": f32(), "u": f32(), "v": f32(), "prim": i32(),
            "box_tests": u32() if counters else None, "tri_tests": u32() if counters else None}
