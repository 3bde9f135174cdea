"""Agreement of two tracers' hit results on the same rays, with every disagreement classified.

A disagreement is a ray where one tracer hits and the other misses, or both hit different
(shape, primitive) pairs. Each is put in the first class that explains it:

- `edge`: a hit lies within EDGE_EPS (barycentric) of a triangle edge or vertex, where the two
  tracers' different triangle tests may legitimately decide differently (Embree's fast mode lets
  rays through shared edges: 178 of the 1,024 rays of Mitsuba's test10_embree_robust_flag,
  the stability suite's quad_diagonal case);
- `grazing`: the ray meets the surface at |cos| < GRAZE_EPS, where t and the hit/miss decision are
  ill-conditioned; with `graze_cos` given, the angle is the float64 reference's (the surface the
  exact ray hits), not what either tracer reports: a tracer that misses because of overflow, or
  reports a broken normal, does not make a ray grazing;
- `coincident`: both hit, different surfaces, at the same distance (|dt| <= COINCIDENT_REL_T * t):
  touching or interpenetrating geometry, where either answer is a closest hit;
- `neither`: none of the above. Expected to be empty: a non-zero count is a bug in one of them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EDGE_EPS = 1e-4
GRAZE_EPS = 1e-3
COINCIDENT_REL_T = 1e-6


@dataclass
class HitArrays:
    """One tracer's results: shape (-1 on a miss), prim (-1 on a miss), t, u, v, and |cos| of the
    angle between the ray and the geometric normal at the hit (nan on a miss); `is_triangle`
    marks hits on mesh triangles (barycentrics meaningful)."""
    shape: np.ndarray
    prim: np.ndarray
    t: np.ndarray
    u: np.ndarray
    v: np.ndarray
    cos: np.ndarray
    is_triangle: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        return self.prim >= 0


def edge_distance(u, v) -> np.ndarray:
    return np.minimum(np.minimum(u, v), 1.0 - u - v)


def disagreements(a: HitArrays, b: HitArrays) -> np.ndarray:
    """Per ray: one hits and the other misses, or both hit different (shape, prim) pairs."""
    same = a.hit & b.hit & (a.shape == b.shape) & (a.prim == b.prim)
    return ~(same | (~a.hit & ~b.hit))


def classify(a: HitArrays, b: HitArrays, graze_cos: np.ndarray | None = None) -> dict:
    """Statistics of b against reference a; `classes` holds per-ray labels of the disagreements
    (0 agree, 1 edge, 2 grazing, 3 coincident, 4 neither). graze_cos: per-ray |cos| of the
    angle between the ray and the surface the float64 reference hits (nan: it hits nothing),
    which then alone decides what is grazing."""
    n = len(a.t)
    both = a.hit & b.hit
    same = both & (a.shape == b.shape) & (a.prim == b.prim)
    agree = same | (~a.hit & ~b.hit)
    near_edge = np.zeros(n, bool)
    grazing = np.zeros(n, bool)
    for h in (a, b):
        near_edge |= h.hit & h.is_triangle & (edge_distance(h.u, h.v) < EDGE_EPS)
        if graze_cos is None:
            grazing |= h.hit & (np.nan_to_num(h.cos, nan=1.0) < GRAZE_EPS)
    if graze_cos is not None:
        grazing = np.nan_to_num(np.asarray(graze_cos, np.float64), nan=1.0) < GRAZE_EPS
    with np.errstate(invalid="ignore"):
        coincident = both & (np.abs(a.t - b.t) <= COINCIDENT_REL_T * np.abs(a.t))
    classes = np.zeros(n, np.int8)
    dis = ~agree
    classes[dis & near_edge] = 1
    classes[dis & ~near_edge & grazing] = 2
    classes[dis & ~near_edge & ~grazing & coincident] = 3
    classes[dis & ~near_edge & ~grazing & ~coincident] = 4
    rel_t = np.abs(b.t[same] - a.t[same]) / np.maximum(np.abs(a.t[same]), 1e-30)
    tri_same = same & a.is_triangle
    bary = np.maximum(np.abs(b.u[tri_same] - a.u[tri_same]), np.abs(b.v[tri_same] - a.v[tri_same]))
    counts = {"edge": int((classes == 1).sum()), "grazing": int((classes == 2).sum()),
              "coincident": int((classes == 3).sum()), "neither": int((classes == 4).sum())}
    return {
        "rays": int(n),
        "hits_reference": int(a.hit.sum()),
        "hits_peer": int(b.hit.sum()),
        "hit_miss_agreement": float(np.mean(a.hit == b.hit)) if n else 1.0,
        "same_shape_prim_rate": float(same.sum() / max(both.sum(), 1)),
        "agreement": float(agree.mean()) if n else 1.0,
        "agreement_outside_edge_grazing": float(1.0 - counts["neither"] / n) if n else 1.0,
        "rel_t_error_max": float(rel_t.max()) if rel_t.size else 0.0,
        "rel_t_error_p999": float(np.percentile(rel_t, 99.9)) if rel_t.size else 0.0,
        "bary_error_max": float(bary.max()) if bary.size else 0.0,
        "bary_error_p999": float(np.percentile(bary, 99.9)) if bary.size else 0.0,
        "disagreements": counts,
        "classes": classes,
    }


def triangle_cos(vertices, faces, prim, directions) -> np.ndarray:
    """|cos| between each ray and the geometric normal of the triangle it hit (nan on a miss)."""
    out = np.full(len(prim), np.nan)
    hit = prim >= 0
    f = faces[prim[hit]]
    p0, p1, p2 = (vertices[f[:, k]].astype(np.float64) for k in range(3))
    n = np.cross(p1 - p0, p2 - p0)
    d = directions[hit].astype(np.float64)
    denom = np.linalg.norm(n, axis=1) * np.linalg.norm(d, axis=1)
    out[hit] = np.abs((n * d).sum(axis=1)) / np.maximum(denom, 1e-300)
    return out
