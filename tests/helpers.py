"""Shared test helpers: meshes, ray sets and the float32 brute-force reference (cached per
session). Imported as `from helpers import ...` (pytest puts tests/ on sys.path)."""
from __future__ import annotations

import functools

import numpy as np

import bbh

MESHES = ("bunny", "suzanne", "ico")
# The agreement check's rays, the same on every mesh: 100k article rays plus 10k random rays
# (the bunny's brute-force reference takes about 40 s of the suite on 2 cores; computed once).
ARTICLE_RAYS, RANDOM_RAYS = 100_000, 10_000


def random_rays(vertices: np.ndarray, n: int, seed: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """Origins uniform in the mesh's box grown by half its size, directions uniform on the sphere."""
    rng = np.random.default_rng(seed)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    pad = 0.5 * (hi - lo)
    o = rng.uniform(lo - pad, hi + pad, size=(n, 3)).astype(np.float32)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return o, d.astype(np.float32)


def plane_t(v: np.ndarray, f: np.ndarray, prim: np.ndarray, o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """float64 distance along each ray to the plane of its triangle prim (the t that fast mode
    reports for a hit, rounded once to float32)."""
    p = v.astype(np.float64)[f[prim]]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    return ((p[:, 0] - o.astype(np.float64)) * n).sum(axis=1) / (d.astype(np.float64) * n).sum(axis=1)


@functools.lru_cache(maxsize=None)
def mesh_arrays(name: str):
    return bbh.named_mesh(name)


@functools.lru_cache(maxsize=None)
def mesh_rays(name: str):
    v, _ = mesh_arrays(name)
    oa, da = bbh.article_rays(v, ARTICLE_RAYS, seed=3)
    orand, drand = random_rays(v, RANDOM_RAYS)
    return np.concatenate([oa, orand]), np.concatenate([da, drand])


@functools.lru_cache(maxsize=None)
def reference_hits(name: str, robust: bool = False):
    v, f = mesh_arrays(name)
    o, d = mesh_rays(name)
    return bbh.brute_force(v, f, o, d, robust=robust)
