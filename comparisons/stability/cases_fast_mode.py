"""Stability cases 10-13: where fast mode's own machinery (the 2^k frame, the 8-ray packets, far
origins, Moller-Trumbore's t) once gave silently wrong answers (issue 24). Each is scored against
the float64 reference like the others (cases.py), so that the report shows fast mode beside
Embree on them.
"""
from __future__ import annotations

import numpy as np

from . import geometry as g
from .part import Part, split

F32 = np.float32


# -- 10 -----------------------------------------------------------------------------------
# (count, shrink factor): sizes 1 down to ~1e-40 (0.97: the 3000 triangles), and down
# to ~1e-27 (2000 x 0.97, which worked with the frame sized to the typical triangle).
STACKS = ((3000, 0.97), (2000, 0.97), (1800, 0.95), (900, 0.9))


def shrinking_stack(count: int, shrink: float) -> g.Mesh:
    """count copies of one triangle, each shrink times the size of the one below it, stacked
    along z (the smallest on top), all centred on the z axis."""
    s = shrink ** np.arange(count, dtype=np.float64)
    tri = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]])
    v = tri[None] * s[:, None, None]
    v[:, :, 2] = np.cumsum(s)[:, None]
    return v.reshape(-1, 3).astype(F32), np.arange(3 * count, dtype=np.int32).reshape(-1, 3)


def shrinking_stacks(n, rng):
    """Rays straight down (and, for a third, tilted by up to 0.1 rad) from just above stacks of
    shrinking triangles: each ray hits the topmost triangle that covers it. The frame that was
    sized to the typical triangle overflowed in Moller-Trumbore's products on the large ones."""
    parts = []
    for (count, shrink), k in zip(STACKS, split(n, len(STACKS))):
        v, f = shrinking_stack(count, shrink)
        top = float(v[:, 2].max())
        r = 0.4 * np.sqrt(rng.random(k))  # inside the largest triangle (its inscribed disc: 1/sqrt(5))
        a = rng.uniform(0, 2 * np.pi, k)
        target = np.stack([r * np.cos(a), r * np.sin(a), np.zeros(k)], 1)
        d = np.tile([0.0, 0.0, -1.0], (k, 1))
        tilt = rng.random(k) < 1 / 3
        d[tilt, :2] = rng.uniform(-0.1, 0.1, (int(tilt.sum()), 2))
        o = target - d * ((top + 2.0) / -d[:, 2])[:, None]  # 2 units above the top, over the target
        parts.append(Part(f"{count}x{shrink:g}", v, f, *g.aim(o, target), expect="reference",
                          info={"sizes": [float(shrink ** (count - 1)), 1.0]}))
    return parts


# -- 11 -----------------------------------------------------------------------------------
# (offset along (1, 1, 1), radius): at 1e7 float32 spaces vertices 1 apart, hence radius 100.
OFFSETS = ((0.0, 1.0), (1e3, 1.0), (1e5, 1.0), (1e6, 10.0), (1e7, 100.0))


def _centroid_targets(rng, v, f, k):
    """k points well inside random triangles (barycentrics >= 0.1), where float32 and float64
    tests agree unless a triangle in front decides otherwise."""
    tri = v.astype(np.float64)[f[rng.integers(0, len(f), k)]]
    b = 0.1 + 0.7 * rng.dirichlet(np.ones(3), k)
    return (tri * b[:, :, None]).sum(axis=1)


def offset_packets(n, rng):
    """A closed icosphere (5,120 triangles) and a torus translated to 1e3..1e7, rays in groups of
    eight from one shared origin near the mesh, aimed at triangle interiors in one direction
    octant: the 8-wide traversal traces each group as a packet. The fused slab planes far from
    the world's origin once culled boxes that the rays enter (lost hits, farther hits), and
    packets, visiting in another order than one-ray walks, disagreed with them."""
    meshes = (("icosphere", g.icosphere(4)), ("torus", g.torus(major_sections=64, minor_sections=32)))
    parts = []
    jobs = [(name, mesh, off, r) for name, mesh in meshes for off, r in OFFSETS]
    for (name, (v0, f), off, radius), k in zip(jobs, split(n, len(jobs))):
        centre = np.full(3, off / np.sqrt(3.0))
        v = (v0.astype(np.float64) * radius + centre).astype(F32)
        groups = max(1, k // 8)
        o = np.repeat(centre + g.unit_vectors(rng, groups) * radius * rng.uniform(1.5, 3.0, groups)[:, None], 8, axis=0)
        target = _centroid_targets(rng, v, f, len(o))
        d = target - o
        # one octant per group: each ray's direction signs are those of the group's first ray
        d = np.abs(d) * np.sign(d[::8]).repeat(8, axis=0)
        o32, d32 = g.aim(o, o + d)
        # every traversal against its float32 brute force, bitwise: wide8's packets included
        parts.append(Part(f"{name}_T{off:g}", v, f, o32, d32, expect="reference", all_traversals=True))
    return parts


# -- 12 -----------------------------------------------------------------------------------
# (mesh, scale, origin distance in extents)
FAR = (("ico", 1.0, 1e9), ("ico", 1.0, 1e6), ("icosphere", 1.0, 1e5), ("icosphere", 1.0, 1e3),
       ("icosphere", 1.0, 32.0), ("icosphere", 1e-20, 1e14), ("icosphere", 1e20, 1e7))


def far_origins(n, rng):
    """Rays from origins 32..1e14 extents away aimed at random points of the mesh's box: a unit
    icosahedron (the issue: 2,000 rays from 1e9, of which fast mode reported 515 false hits
    passing up to 100 units from it), an icosphere from 1e5, and icospheres scaled by 1e-20 and
    1e20; and from 32 extents, which fast mode still serves. Beyond 2^6 extents it traces rays
    robustly (bbh/frame.h: kFarOriginBits)."""
    parts = []
    for (name, scale, dist), k in zip(FAR, split(n, len(FAR))):
        v0, f = (_icosahedron() if name == "ico" else g.icosphere(3))
        v = (v0.astype(np.float64) * scale).astype(F32)
        lo, hi = v.min(axis=0).astype(np.float64), v.max(axis=0).astype(np.float64)
        extent = float((hi - lo).max())
        target = lo + rng.random((k, 3)) * (hi - lo)
        o = 0.5 * (lo + hi) + g.unit_vectors(rng, k) * extent * dist
        parts.append(Part(f"{name}_x{scale:g}_from_{dist:g}", v, f, *g.aim(o, target), expect="reference"))
    return parts


def _icosahedron() -> g.Mesh:
    from bbh.meshes import icosahedron

    return icosahedron()


# -- 13 -----------------------------------------------------------------------------------
def bricks(count: int, rng, spread: float = 6.0, size=(0.2, 0.1, 0.06)) -> g.Mesh:
    """count boxes of about size, rotated about z at random, scattered over a square of side
    2 spread (12 triangles each)."""
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], np.float64) - 0.5
    faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],
                      [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], np.int32)
    c = rng.uniform([-spread, -spread, 0.0], [spread, spread, 0.5], (count, 3))
    s = np.asarray(size) * rng.uniform(0.7, 1.3, (count, 1))
    a = rng.uniform(0, 2 * np.pi, count)
    rot = np.zeros((count, 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = np.cos(a), -np.sin(a), np.sin(a), np.cos(a), 1
    v = np.einsum("nij,nkj->nki", rot, corners[None] * s[:, None, :]) + c[:, None, :]
    f = (faces[None] + 8 * np.arange(count)[:, None, None]).reshape(-1, 3)
    return v.reshape(-1, 3).astype(F32), f.astype(np.int32)


def camera_rays(n: int, eye, target, fov_deg: float = 40.0):
    """About n pinhole-camera rays (a square image, row by row) from eye towards target."""
    res = max(1, int(np.sqrt(n)))
    eye, target = np.asarray(eye, np.float64), np.asarray(target, np.float64)
    fwd = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    h = np.tan(np.radians(fov_deg) / 2)
    x, y = np.meshgrid((np.arange(res) + 0.5) / res * 2 - 1, (np.arange(res) + 0.5) / res * 2 - 1)
    d = fwd + h * x.reshape(-1, 1) * right + h * y.reshape(-1, 1) * up
    return g.aim(np.broadcast_to(eye, d.shape), eye + d)


def hit_distance(n, rng):
    """Camera rays into 2,000 small bricks (24,000 triangles), from a low and from a high camera,
    and the same scene moved to 1e3: the bricks' side faces are seen at grazing angles, where
    Moller-Trumbore's t (a quotient of two dot products that both cancel) lost up to 1e-5
    of its relative precision. Fast mode recomputes the hit's t from its triangle (triangle.h:
    refined_t)."""
    v, f = bricks(2000, rng)
    parts = []
    views = (("low", 0.0, (0.0, -9.0, 1.5)), ("high", 0.0, (0.0, -7.0, 6.0)), ("low_at_1e3", 1e3, (0.0, -9.0, 1.5)))
    for (name, off, eye), k in zip(views, split(n, len(views))):
        vv = (v.astype(np.float64) + off).astype(F32)
        o, d = camera_rays(k, np.asarray(eye) + off, np.array([0.0, 0.0, 0.2]) + off)
        parts.append(Part(name, vv, f, o, d, expect="reference"))
    return parts
