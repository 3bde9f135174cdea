"""tmin/tmax for peers whose rays have only a maximum distance (Embree, Mitsuba 3)."""
from __future__ import annotations

import numpy as np

from bbh.arrays import split_range


def _per_ray(lo, lo_s, n):
    """A per-ray float32 array, or None where the value is the scalar default."""
    return lo if lo is not None else np.full(n, lo_s, np.float32)


def offset_rays(origins, directions, tmin=None, tmax=None):
    """(origins, directions, t0, maxt) with the origins moved to o + t0 d (float32) where a tmin
    other than 0 is given, maxt = tmax - t0 where a tmax other than inf is given (t0, maxt: (N,)
    arrays or None). tmin/tmax: None, scalars or (N,) arrays, as for bbh's trace."""
    o = np.ascontiguousarray(origins, dtype=np.float32)
    d = np.ascontiguousarray(directions, dtype=np.float32)
    n = len(o)
    lo, lo_s = split_range(tmin, n, "tmin", 0.0)
    hi, hi_s = split_range(tmax, n, "tmax", float("inf"))
    t0 = None if lo is None and lo_s == 0.0 else _per_ray(lo, lo_s, n).astype(np.float32)
    if t0 is not None:
        with np.errstate(invalid="ignore"):  # NaN/inf rays stay NaN: the peers miss them
            o = np.ascontiguousarray(o + t0[:, None] * d, dtype=np.float32)
    maxt = None
    if hi is not None or hi_s != float("inf"):
        t1 = _per_ray(hi, hi_s, n).astype(np.float32)
        maxt = np.ascontiguousarray(t1 - t0 if t0 is not None else t1, dtype=np.float32)
    return o, d, t0, maxt


def from_origin(t, hit, t0):
    """Hit distances measured from the original origins again (inf on a miss)."""
    t = np.asarray(t, np.float32)
    if t0 is not None:
        t = t + t0
    return np.where(hit, t, np.inf).astype(np.float32)
