"""The reference article's benchmark rays (generated in C++ from a seed)."""
from __future__ import annotations

import numpy as np

from . import _core
from .meshes import bounding_sphere
from .params import check_int_range

MAX_SEED = 2**64 - 1  # the generator's seed is a uint64
MAX_RAYS = 2**40

# The article scales its hand-tuned sphere by 1.1; ours is the bounding sphere about the
# bounding-box centre, which the article's scheme then multiplies by this factor.
DEFAULT_RADIUS_SCALE = 1.1
DEFAULT_SEED = 1


def article_sphere(vertices, radius_scale: float = DEFAULT_RADIUS_SCALE) -> tuple[np.ndarray, float]:
    center, radius = bounding_sphere(vertices)
    return center, radius * radius_scale


def article_rays(vertices, n: int, seed: int = DEFAULT_SEED, radius_scale: float = DEFAULT_RADIUS_SCALE,
                 threads: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """n rays of the article's scheme around the mesh: (origins (n,3), unit directions (n,3))."""
    n = check_int_range(n, "n (rays)", 0, MAX_RAYS)
    seed = check_int_range(seed, "seed", 0, MAX_SEED)
    center, radius = article_sphere(vertices, radius_scale)
    o = np.empty((n, 3), np.float32)
    d = np.empty((n, 3), np.float32)
    _core.article_rays(int(n), int(seed), *map(float, center), float(radius), o, d, int(threads or 0))
    return o, d
