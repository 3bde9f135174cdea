"""The one crossing from core hit results to Dr.Jit: `hits_to_drjit`.

The plugin traces with `bvh.trace(..., output="drjit")`, whose fields are Dr.Jit arrays on both
backends (the core writes into Dr.Jit-owned buffers: LLVM arrays on the CPU, device arrays on
CUDA), so here they pass through unchanged. NumPy fields (a trace without output="drjit") are
still converted, for callers holding NumPy hits.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class DrjitHits:
    """Hit fields as Dr.Jit arrays: t (Float, inf on a miss), prim (Int32, -1 on a miss; a
    global triangle index), u, v (Float), and with counters box_tests, tri_tests (UInt32)."""
    t: object
    prim: object
    u: object
    v: object
    box_tests: object = None
    tri_tests: object = None

    @property
    def valid(self):
        return self.prim >= 0


def _field(value, dr_type, np_dtype):
    if value is None:
        return None
    import drjit as dr

    if dr.is_array_v(value):
        return value  # already on the Dr.Jit side (e.g. CUDA results): no copy, no cast
    return dr_type(np.ascontiguousarray(value, dtype=np_dtype))


def hits_to_drjit(hits, mi) -> DrjitHits:
    """Dr.Jit views of a `bbh.Hits` (fields NumPy arrays or Dr.Jit arrays) for variant module `mi`."""
    return DrjitHits(
        t=_field(hits.t, mi.Float, np.float32),
        prim=_field(hits.prim, mi.Int32, np.int32),
        u=_field(hits.u, mi.Float, np.float32),
        v=_field(hits.v, mi.Float, np.float32),
        box_tests=_field(getattr(hits, "box_tests", None), mi.UInt32, np.uint32),
        tri_tests=_field(getattr(hits, "tri_tests", None), mi.UInt32, np.uint32),
    )
