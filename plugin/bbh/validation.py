"""Input checks for meshes and rays: a ValueError that names the problem and the first offender."""
from __future__ import annotations

import numpy as np


def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def as_mesh_arrays(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    """Validated C-contiguous (float32 (N,3), int32 (M,3)) copies-if-needed of a mesh."""
    v = np.asarray(vertices)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices must have shape (N, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"faces must have shape (M, 3), got {f.shape}")
    if not np.issubdtype(v.dtype, np.floating):
        raise ValueError(f"vertices must be floating point, got dtype {v.dtype}")
    if f.size and not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"faces must be integers, got dtype {f.dtype}")
    with np.errstate(over="ignore", invalid="ignore"):  # overflow to inf is reported below
        v32 = np.ascontiguousarray(v, dtype=np.float32)
    bad = ~np.isfinite(v32).all(axis=1)
    if bad.any():
        i = _first(bad)
        raise ValueError(f"vertex {i} is not finite (NaN or inf after conversion to float32): {v[i].tolist()}")
    if f.size:
        out = (f < 0) | (f >= len(v32))
        if out.any():
            i = _first(out.any(axis=1))
            raise ValueError(f"face {i} has a vertex index out of range [0, {len(v32)}): {f[i].tolist()}")
        if len(v32) > np.iinfo(np.int32).max or len(f) > np.iinfo(np.int32).max:
            raise ValueError("meshes above 2^31 vertices or faces are not supported")
    return v32, np.ascontiguousarray(f, dtype=np.int32).reshape(-1, 3)
