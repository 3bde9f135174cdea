"""The tracers the suite compares, behind one interface: build(part) -> traced Hits.

ours fast / robust (bbh.BBH), Mitsuba llvm in Embree's fast and robust mode
(comparisons.peers.mitsuba_native), and Embree through embreex with its default scene flags
and with robust=False. Peers without a ray tmin get it the way their users do it: the origin
moves to o + tmin d and t is reported from the original origin.
"""
from __future__ import annotations

import numpy as np

from bbh.core import BBH, TRAVERSALS, Hits, brute_force

OURS = ("bbh-fast", "bbh-robust")
PEERS = ("mitsuba-llvm", "mitsuba-llvm-robust", "embreex", "embreex-fast")
ALL_TRACERS = OURS + PEERS


def _per_ray(x, n):
    return np.broadcast_to(np.asarray(x, np.float32), (n,))


class EmbreexTracer:
    """embreex with tmin/tmax. robust=None keeps EmbreeScene's default flags (measured here to
    behave like Embree's robust mode: 0 of Mitsuba's 1,024 quad-diagonal rays leak, 178 with
    robust=False)."""

    def __init__(self, vertices, faces, robust: bool | None = None):
        from embreex import mesh_construction, rtcore_scene

        self._scene = rtcore_scene.EmbreeScene() if robust is None else rtcore_scene.EmbreeScene(robust=robust)
        tris = np.ascontiguousarray(np.asarray(vertices, np.float32)[np.asarray(faces)], dtype=np.float32)
        self._mesh = mesh_construction.TriangleMesh(self._scene, tris)

    def trace(self, origins, directions, tmin=None, tmax=None) -> Hits:
        o = np.ascontiguousarray(origins, dtype=np.float32)
        d = np.ascontiguousarray(directions, dtype=np.float32)
        n = len(o)
        t0 = None if tmin is None else _per_ray(tmin, n)
        if t0 is not None:
            with np.errstate(invalid="ignore"):  # NaN/inf rays stay NaN: Embree misses them
                o = np.ascontiguousarray(o + t0[:, None] * d, dtype=np.float32)
        dists = None
        if tmax is not None:
            t1 = _per_ray(tmax, n)
            dists = np.ascontiguousarray(t1 - t0 if t0 is not None else t1, dtype=np.float32)
        r = self._scene.run(o, d, dists=dists, output=1)
        prim = np.asarray(r["primID"], np.int32)
        hit = prim >= 0
        t = np.asarray(r["tfar"], np.float32)
        if t0 is not None:
            t = t + t0
        return Hits(np.where(hit, t, np.inf).astype(np.float32), np.where(hit, prim, -1).astype(np.int32),
                    np.asarray(r["u"], np.float32), np.asarray(r["v"], np.float32))


def make_tracer(name: str, vertices, faces, builder=("median", {})):
    """An object with .trace(origins, directions, tmin, tmax) -> Hits for the tracer `name`."""
    if name in OURS:
        return OursTracer(vertices, faces, robust=name == "bbh-robust", builder=builder)
    if name.startswith("mitsuba"):
        from bbh.comparisons.peers.mitsuba_native import MitsubaNativePeer

        return MitsubaNativePeer(vertices, faces, robust=name.endswith("robust"))
    if name == "embreex":
        return EmbreexTracer(vertices, faces)
    if name == "embreex-fast":
        return EmbreexTracer(vertices, faces, robust=False)
    raise ValueError(f"unknown tracer '{name}' (expected one of {', '.join(ALL_TRACERS)})")


class OursTracer:
    def __init__(self, vertices, faces, robust: bool, builder=("median", {})):
        self.robust = robust
        self.bvh = BBH(vertices, faces, builder=builder[0], **builder[1])

    def trace(self, origins, directions, tmin=None, tmax=None, traversal: str = "dirheur") -> Hits:
        return self.bvh.trace(origins, directions, tmin=tmin, tmax=tmax, traversal=traversal, robust=self.robust)


def brute_force_mismatches(part, robust: bool) -> dict:
    """Ours on every builder of the part and (if asked) every traversal against the float32
    brute force with the same intersector: the traversal must find exactly the same t and
    primitive. Returns the mismatch count and each build's depth."""
    ref = brute_force(part.vertices, part.faces, part.origins, part.directions, part.tmin, part.tmax, robust=robust)
    traversals = list(TRAVERSALS) if part.all_traversals else ["dirheur"]
    mismatches, depths = 0, {}
    for builder in part.builders:
        ours = OursTracer(part.vertices, part.faces, robust, builder)
        label = builder[0] + "".join(f",{k}={v}" for k, v in builder[1].items())
        depths[label] = ours.bvh.depth
        for trav in traversals:
            h = ours.trace(part.origins, part.directions, part.tmin, part.tmax, traversal=trav)
            same = (h.prim == ref.prim) & ((h.t == ref.t) | (~h.hit & ~ref.hit))
            mismatches += int((~same).sum())
    return {"bf_mismatch": mismatches, "depths": depths, "configs": len(part.builders) * len(traversals)}
