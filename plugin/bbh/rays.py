"""The reference article's benchmark rays (generated in C++ from a seed)."""
from __future__ import annotations

import numpy as np

from . import _core
from .meshes import bounding_sphere
from .params import check_int_range
from .resources import check_ray_count

MAX_SEED = 2**64 - 1  # the generator's seed is a uint64
MAX_RAYS = 2**40
RAY_BYTES = 24  # an origin and a direction, float32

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
    check_ray_count(n, "n (rays)", RAY_BYTES, max_rays=MAX_RAYS)  # the two arrays must fit in memory
    seed = check_int_range(seed, "seed", 0, MAX_SEED)
    center, radius = article_sphere(vertices, radius_scale)
    o = np.empty((n, 3), np.float32)
    d = np.empty((n, 3), np.float32)
    _core.article_rays(int(n), int(seed), *map(float, center), float(radius), o, d, int(threads or 0))
    return o, d


def camera_rays(vertices, width: int = 1000, height: int = 1000) -> tuple[np.ndarray, np.ndarray]:
    """A pinhole camera's primary rays, row by row, looking down -z at the mesh from twice its
    size away (the field of view spans the mesh): the coherent counterpart of article_rays."""
    width = check_int_range(width, "width", 1, 2**20)
    height = check_int_range(height, "height", 1, 2**20)
    x, y = np.meshgrid((np.arange(width) + 0.5) / width - 0.5, (np.arange(height) + 0.5) / height - 0.5)
    return _pinhole_rays(vertices, x.ravel(), y.ravel())


def _box_center_extent(vertices) -> tuple[np.ndarray, float]:
    """The mesh's bounding-box centre and its largest side, in float64."""
    v = np.asarray(vertices, np.float64)
    lo, hi = v.min(axis=0), v.max(axis=0)
    return 0.5 * (lo + hi), float((hi - lo).max())


def _pinhole_rays(vertices, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rays of camera_rays' pinhole through film points (x, y) in [-0.5, 0.5] (y down)."""
    center, extent = _box_center_extent(vertices)
    d = np.stack([x, -y, np.full(x.size, -1.5)], axis=1)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = np.broadcast_to(center + np.array([0.0, 0.0, 2.0 * extent]), d.shape)
    return np.ascontiguousarray(o, np.float32), d.astype(np.float32)


def pixel_sample_rays(vertices, width: int = 256, height: int = 256, spp: int = 8,
                      seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """The camera of camera_rays in Mitsuba's wavefront order: each pixel's spp jittered samples
    side by side (a group of eight rays is one pixel's when spp is a multiple of 8)."""
    width = check_int_range(width, "width", 1, 2**20)
    height = check_int_range(height, "height", 1, 2**20)
    spp = check_int_range(spp, "spp", 1, 2**20)
    rng = np.random.default_rng(seed)
    px = np.repeat(np.arange(width * height), spp)
    x = ((px % width) + rng.random(px.size)) / width - 0.5
    y = ((px // width) + rng.random(px.size)) / height - 0.5
    return _pinhole_rays(vertices, x, y)


def two_light_shadow_rays(vertices, points, seed: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Shadow rays from points (N,3) toward one of two point lights above the mesh, picked per
    ray as Mitsuba's `direct` picks a light per sample: (origins, unit directions, tmax just
    short of the light)."""
    c, e = _box_center_extent(vertices)
    lights = np.array([c + [e, 2 * e, e], c + [-e, 2 * e, 0.5 * e]])
    p = np.asarray(points, np.float64)
    to = lights[np.random.default_rng(seed).integers(0, 2, len(p))] - p
    dist = np.linalg.norm(to, axis=1)
    return (p.astype(np.float32), (to / dist[:, None]).astype(np.float32), (dist * 0.999).astype(np.float32))
