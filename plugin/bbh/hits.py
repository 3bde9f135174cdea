"""Hits: per-ray results of a trace (NumPy arrays, Dr.Jit arrays with output='drjit', or device
arrays from bbh.cuda)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Hits:
    """Per-ray results: t (inf on a miss), prim (-1 on a miss), barycentrics u, v
    (p = (1-u-v) p0 + u p1 + v p2), and with counters the per-ray box and triangle tests."""
    t: np.ndarray
    prim: np.ndarray
    u: np.ndarray
    v: np.ndarray
    box_tests: np.ndarray | None = None
    tri_tests: np.ndarray | None = None
    totals: dict = field(default_factory=dict)

    @property
    def hit(self) -> np.ndarray:
        return self.prim >= 0

    def __len__(self) -> int:
        return len(self.t)
