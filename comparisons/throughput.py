"""Throughput experiment: ours (each configuration, production mode) against the peers on
the very same article rays, in one run, timed as the median of repeats."""
from __future__ import annotations

import statistics
import time
from dataclasses import dataclass, field

import numpy as np

import bbh
from bbh.rays import DEFAULT_SEED


@dataclass
class ThroughputRow:
    mesh: str
    tracer: str                 # "bbh" or a peer's name
    config: str                 # builder/traversal for ours, "" for peers
    rays: int
    seconds: float              # median over repeats
    build_seconds: float
    memory_bytes: int | None
    triangles: int
    hit_rate: float
    agreement: float | None = None   # same prim as the reference tracer (Mitsuba when present)
    repeats: list = field(default_factory=list)

    @property
    def mrays_per_s(self) -> float:
        return self.rays / self.seconds / 1e6

    def to_dict(self) -> dict:
        d = dict(self.__dict__)
        d["mrays_per_s"] = self.mrays_per_s
        d["bytes_per_triangle"] = self.memory_bytes / self.triangles if self.memory_bytes else None
        return d


def _median_time(fn, repeats: int):
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), times, result


def peers_available(include_warp: bool = False) -> dict:
    """Peer classes that import here, by name."""
    peers = {}
    from .peers.mitsuba_native import MitsubaNativePeer

    peers["mitsuba-llvm"] = MitsubaNativePeer
    from .peers.embreex_peer import EmbreexPeer

    peers["embreex"] = EmbreexPeer
    if include_warp:
        try:
            from .peers.warp_peer import WarpPeer

            peers["warp-cpu"] = WarpPeer
        except ImportError:
            pass
    return peers


def throughput(mesh: str, configs, rays: int, repeats: int = 3, threads: int | None = None,
               seed: int = DEFAULT_SEED, peers=("mitsuba-llvm", "embreex"), progress=None) -> list[ThroughputRow]:
    """configs: iterable of (builder, leaf_size or None, traversal)."""
    v, f = bbh.named_mesh(mesh)
    o, d = bbh.article_rays(v, rays, seed)
    rows: list[ThroughputRow] = []
    reference = None
    available = peers_available(include_warp="warp-cpu" in peers)
    for name in peers:
        if name not in available:
            continue
        peer = available[name](v, f)
        if name == "mitsuba-llvm":
            ray = peer.rays(o, d)
            peer.intersect(ray)  # warm-up: kernel compilation is not tracing
            secs, times, _ = _median_time(lambda: peer.intersect(ray), repeats)
            hits = peer.trace(o, d)
        else:
            peer.trace(o[:1024], d[:1024])
            secs, times, hits = _median_time(lambda: peer.trace(o, d), repeats)
        if reference is None:
            reference = hits
        rows.append(ThroughputRow(mesh, name, "", rays, secs, peer.build_seconds, None, len(f),
                                  float(hits.hit.mean()), float((hits.prim == reference.prim).mean()), times))
        if progress is not None:
            progress.update(1)
    for builder, leaf_size, traversal in configs:
        bvh = bbh.BBH(v, f, builder=builder, leaf_size=leaf_size)
        secs, times, hits = _median_time(lambda: bvh.trace(o, d, traversal=traversal, threads=threads), repeats)
        agree = float((hits.prim == reference.prim).mean()) if reference is not None else None
        rows.append(ThroughputRow(mesh, "bbh", f"{builder}/{traversal}", rays, secs, bvh.build_seconds,
                                  bvh.memory_bytes, len(f), float(hits.hit.mean()), agree, times))
        if progress is not None:
            progress.update(1)
    return rows


def ratio_to(rows: list[ThroughputRow], peer: str = "mitsuba-llvm") -> dict:
    """Mrays/s of each of our rows divided by the peer's, per mesh."""
    ref = {r.mesh: r.mrays_per_s for r in rows if r.tracer == peer}
    return {(r.mesh, r.config): r.mrays_per_s / ref[r.mesh] for r in rows if r.tracer == "bbh" and r.mesh in ref}
