"""Meshes and ray aiming helpers for the stability cases (float32 in, float32 out).

Every mesh is closed (watertight, shared vertex indices) unless its name says otherwise, so
that "a ray from inside that misses" is a leak without needing any reference.
"""
from __future__ import annotations

import numpy as np

Mesh = tuple[np.ndarray, np.ndarray]  # (vertices float32 (N,3), faces int32 (M,3))


def _as_mesh(m) -> Mesh:
    return np.ascontiguousarray(m.vertices, np.float32), np.ascontiguousarray(m.faces, np.int32)


def icosphere(subdivisions: int = 3, radius: float = 1.0) -> Mesh:
    import trimesh

    return _as_mesh(trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius))


def cube(subdivisions: int = 2) -> Mesh:
    """The cube [-1, 1]^3, each face a 2^s x 2^s grid of triangle pairs; every vertex
    coordinate is a dyadic number (exact in float32), so axis-aligned rays can be aimed
    exactly at its grid edges and vertices."""
    import trimesh

    m = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    for _ in range(subdivisions):
        m = m.subdivide()
    return _as_mesh(m)


def torus(major: float = 1.0, minor: float = 0.4, major_sections: int = 32, minor_sections: int = 16) -> Mesh:
    import trimesh

    return _as_mesh(trimesh.creation.torus(major_radius=major, minor_radius=minor,
                                           major_sections=major_sections, minor_sections=minor_sections))


def unique_edges(faces: np.ndarray) -> np.ndarray:
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0)


def unit_vectors(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def in_ball(rng: np.random.Generator, n: int, radius: float) -> np.ndarray:
    """Uniform points in a ball (float64)."""
    return unit_vectors(rng, n) * (radius * rng.random(n) ** (1.0 / 3.0))[:, None]


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def edge_and_vertex_targets(rng: np.random.Generator, vertices: np.ndarray, faces: np.ndarray, n: int) -> np.ndarray:
    """n aim points: a third exactly at vertices, a third at edge midpoints and a third at
    random points of edges, the last two evaluated in float32 (as a user would compute them),
    so they lie on the edge up to float32 rounding."""
    v = vertices
    edges = unique_edges(faces)
    kind = rng.integers(0, 3, n)
    out = v[rng.integers(0, len(v), n)].copy()
    e = edges[rng.integers(0, len(edges), n)]
    s = np.where(kind == 1, np.float32(0.5), rng.random(n).astype(np.float32)).astype(np.float32)
    on_edge = (v[e[:, 0]] * (np.float32(1) - s)[:, None] + v[e[:, 1]] * s[:, None]).astype(np.float32)
    out[kind > 0] = on_edge[kind > 0]
    return out


def aim(origins: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rays from float32 origins through float32 targets with unit float32 directions (the
    convention Mitsuba's rays follow), so t is a distance. The ray passes the target up to
    the rounding of the direction, as a user's would."""
    o = np.asarray(origins, np.float32)
    d = np.asarray(targets, np.float32).astype(np.float64) - o
    return o, (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)


def concentric_disk(u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shirley-Chiu concentric square-to-disk map (the one Mitsuba's warp uses)."""
    a, b = 2.0 * u - 1.0, 2.0 * v - 1.0
    first = np.abs(a) > np.abs(b)
    safe_a = np.where(a == 0, 1.0, a)
    safe_b = np.where(b == 0, 1.0, b)
    r = np.where(first, a, b)
    phi = np.where(first, np.pi / 4 * (b / safe_a), np.pi / 2 - np.pi / 4 * (a / safe_b))
    r = np.where((a == 0) & (b == 0), 0.0, r)
    return r * np.cos(phi), r * np.sin(phi)


def rotation_about(axis, degrees: float) -> np.ndarray:
    """Rodrigues rotation matrix (float64)."""
    k = np.asarray(axis, np.float64)
    k = k / np.linalg.norm(k)
    th = np.radians(degrees)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(th) * kx + (1 - np.cos(th)) * (kx @ kx)
