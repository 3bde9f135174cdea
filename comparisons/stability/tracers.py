"""The tracers the suite compares, behind one interface: make_tracer(name, ...).trace(origins,
directions, tmin, tmax) -> Hits.

ours fast / robust (bbh.BBH), and the peers of bbh.comparisons.peers: Mitsuba llvm in Embree's
fast and robust mode, Embree through embreex with its default scene flags and with robust=False
(the peers apply a tmin the way their users do: see peers.ray_range).
"""
from __future__ import annotations

import numpy as np

from bbh.core import BBH, TRAVERSALS, Hits, brute_force

from ..peers.embreex_peer import EmbreexPeer
from ..peers.mitsuba_native import MitsubaNativePeer

OURS = ("bbh-fast", "bbh-robust")
PEERS = ("mitsuba-llvm", "mitsuba-llvm-robust", "embreex", "embreex-fast")
ALL_TRACERS = OURS + PEERS


def make_tracer(name: str, vertices, faces, builder=("median", {})):
    """An object with .trace(origins, directions, tmin, tmax) -> Hits for the tracer `name`."""
    if name in OURS:
        return OursTracer(vertices, faces, robust=name == "bbh-robust", builder=builder)
    if name.startswith("mitsuba"):
        return MitsubaNativePeer(vertices, faces, robust=name.endswith("robust"))
    if name == "embreex":
        return EmbreexPeer(vertices, faces)
    if name == "embreex-fast":
        return EmbreexPeer(vertices, faces, robust=False)
    raise ValueError(f"unknown tracer '{name}' (expected one of {', '.join(ALL_TRACERS)})")


class OursTracer:
    def __init__(self, vertices, faces, robust: bool, builder=("median", {})):
        self.robust = robust
        self.bvh = BBH(vertices, faces, builder=builder[0], **builder[1])

    def trace(self, origins, directions, tmin=None, tmax=None, traversal: str = "dirheur") -> Hits:
        return self.bvh.trace(origins, directions, tmin=tmin, tmax=tmax, traversal=traversal, robust=self.robust)


def _at(x, mask):
    """A scalar tmin/tmax as it is, a per-ray one at the masked rays."""
    return x[mask] if isinstance(x, np.ndarray) else x


def brute_force_mismatches(part, robust: bool) -> dict:
    """Ours on every builder of the part and (if asked) every traversal against the float32
    brute force with the same intersector: the traversal must find exactly the same t, and the
    same primitive unless another one is hit at that very t (a tie: the brute force and the
    8-wide traversals take the lower index, the binary ones the first they reach). Returns the
    mismatch count and each build's depth."""
    ref = brute_force(part.vertices, part.faces, part.origins, part.directions, part.tmin, part.tmax, robust=robust)
    traversals = list(TRAVERSALS) if part.all_traversals else ["dirheur"]
    mismatches, depths = 0, {}
    for builder in part.builders:
        ours = OursTracer(part.vertices, part.faces, robust, builder)
        label = builder[0] + "".join(f",{k}={v}" for k, v in builder[1].items())
        depths[label] = ours.bvh.depth
        for trav in traversals:
            h = ours.trace(part.origins, part.directions, part.tmin, part.tmax, traversal=trav)
            same = (h.hit == ref.hit) & ((h.t == ref.t) | ~ref.hit)
            tie = same & ref.hit & (h.prim != ref.prim)
            if tie.any():  # the other triangle must really be hit at the same t
                alone = brute_force(part.vertices, part.faces[h.prim[tie]], part.origins[tie], part.directions[tie],
                                    _at(part.tmin, tie), _at(part.tmax, tie), robust=robust)
                same[np.flatnonzero(tie)[alone.t != ref.t[tie]]] = False
            mismatches += int((~same).sum())
    return {"bf_mismatch": mismatches, "depths": depths, "configs": len(part.builders) * len(traversals)}
