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
    build_seconds: float            # ours: the binary tree plus the traversal's own layout
    memory_bytes: int | None
    triangles: int
    hit_rate: float
    agreement: float | None = None   # same prim as the reference tracer (Mitsuba when present)
    repeats: list = field(default_factory=list)
    layout_bytes: int | None = None  # ours: the layout this configuration's traversal reads

    @property
    def mrays_per_s(self) -> float:
        return self.rays / self.seconds / 1e6

    def to_dict(self) -> dict:
        d = dict(self.__dict__)
        d["mrays_per_s"] = self.mrays_per_s
        d["bytes_per_triangle"] = self.memory_bytes / self.triangles if self.memory_bytes else None
        d["layout_bytes_per_triangle"] = self.layout_bytes / self.triangles if self.layout_bytes else None
        return d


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


def drjit_rays(origins: np.ndarray, directions: np.ndarray):
    """The rays as Dr.Jit LLVM arrays (Point3f, Vector3f), evaluated, for the BBH's timed traces.

    The BBH rows trace the same arrays that Mitsuba's row traces, into Dr.Jit arrays
    (output='drjit', as the bbh_* integrators and the shape plugin do): both sides then get
    their rays ready-made and their outputs from Dr.Jit's caching allocator. With NumPy hits a
    call also pays for fresh output pages (about 7 % of a bunny trace on a 2-core VM)."""
    import drjit as dr

    from bbh.mitsuba.variants import use_variant

    mi = use_variant("llvm_ad_rgb")
    o = mi.Point3f(np.ascontiguousarray(np.asarray(origins, np.float32).T))
    d = mi.Vector3f(np.ascontiguousarray(np.asarray(directions, np.float32).T))
    dr.eval(o, d)
    dr.sync_thread()
    return o, d


def throughput(mesh: str, configs, rays: int, repeats: int = 3, threads: int | None = None,
               seed: int = DEFAULT_SEED, peers=("mitsuba-llvm", "embreex"), progress=None,
               sah_traversal_cost: float | None = None, mesh_arrays=None) -> list[ThroughputRow]:
    """configs: iterable of (builder, leaf_size or None, traversal[, robust]).
    mesh_arrays: (vertices, faces) to trace instead of the named mesh (mesh is then a label).

    Ours are timed on drjit_rays(o, d) with output='drjit', Mitsuba on a Ray3f of the same
    rays; the hits compared are NumPy hits of the same rays. The repeats are interleaved (every
    tracer once per round) so that load from other processes on a shared machine falls on all
    tracers alike; each row quotes its median."""
    v, f = mesh_arrays if mesh_arrays is not None else bbh.named_mesh(mesh)
    o, d = bbh.article_rays(v, rays, seed)
    available = peers_available(include_warp="warp-cpu" in peers)
    runners = []  # (tracer, config, build_seconds, memory, run(), hits, layout bytes)
    for name in peers:
        if name not in available:
            continue
        peer = available[name](v, f)
        if name == "mitsuba-llvm":
            ray = peer.rays(o, d)
            peer.intersect(ray)  # warm-up: kernel compilation is not tracing
            run = (lambda p, r: lambda: p.intersect(r))(peer, ray)
            hits = peer.trace(o, d)
        else:
            hits = peer.trace(o, d)
            run = (lambda p: lambda: p.trace(o, d))(peer)
        runners.append((name, "", peer.build_seconds, None, run, hits, None))
        if progress is not None:
            progress.update(1)
    trees = {}
    layout_seconds = {}
    timed_rays = None  # drjit_rays(o, d), made once for every BBH row
    for builder, leaf_size, traversal, *rest in configs:
        robust = bool(rest and rest[0])
        if (builder, leaf_size) not in trees:
            extra = {} if sah_traversal_cost is None else {"sah_traversal_cost": sah_traversal_cost}
            trees[builder, leaf_size] = bbh.BBH(v, f, builder=builder, leaf_size=leaf_size, **extra)
        bvh = trees[builder, leaf_size]
        if (builder, leaf_size, traversal) not in layout_seconds:  # the wide layouts are built on demand
            start = time.perf_counter()
            bvh._tree.prepare(bbh.core.traversal_id(traversal))
            layout_seconds[builder, leaf_size, traversal] = time.perf_counter() - start
        hits = bvh.trace(o, d, traversal=traversal, robust=robust, threads=threads)
        if timed_rays is None:
            timed_rays = drjit_rays(o, d)
        run = (lambda b, t, r: lambda: b.trace(*timed_rays, traversal=t, robust=r, threads=threads, output="drjit"))(
            bvh, traversal, robust)
        runners.append(("bbh", f"{builder}/{traversal}" + ("/robust" if robust else ""),
                        bvh.build_seconds + layout_seconds[builder, leaf_size, traversal],
                        bvh.memory_bytes, run, hits, bvh.layout_bytes(traversal)))
        if progress is not None:
            progress.update(1)
    times = [[] for _ in runners]
    for _ in range(repeats):
        for k, r in enumerate(runners):
            start = time.perf_counter()
            r[4]()
            times[k].append(time.perf_counter() - start)
    reference = runners[0][5] if runners else None
    rows = []
    for (tracer, config, build, memory, _, hits, layout), ts in zip(runners, times):
        agree = float((hits.prim == reference.prim).mean()) if reference is not None else None
        rows.append(ThroughputRow(mesh, tracer, config, rays, statistics.median(ts), build, memory, len(f),
                                  float(hits.hit.mean()), agree, ts, layout))
    return rows


def ratio_to(rows: list[ThroughputRow], peer: str = "mitsuba-llvm") -> dict:
    """Mrays/s of each of our rows divided by the peer's, per mesh."""
    ref = {r.mesh: r.mrays_per_s for r in rows if r.tracer == peer}
    return {(r.mesh, r.config): r.mrays_per_s / ref[r.mesh] for r in rows if r.tracer == "bbh" and r.mesh in ref}


def icosphere(level: int) -> tuple[np.ndarray, np.ndarray]:
    """The icosahedron subdivided `level` times (each triangle into four, new vertices pushed
    onto the unit sphere): 20 * 4**level triangles (level 3: 1,280; 9: 5,242,880)."""
    v, f = bbh.icosahedron()
    v = np.asarray(v, np.float64)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    f = np.asarray(f, np.int64)
    for _ in range(level):
        edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        edges.sort(axis=1)
        unique, inverse = np.unique(edges, axis=0, return_inverse=True)
        mid = v[unique[:, 0]] + v[unique[:, 1]]
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = len(v) + inverse.reshape(3, -1)  # midpoints of edges (0,1), (1,2), (2,0) per face
        v = np.concatenate([v, mid])
        a, b, c = f[:, 0], f[:, 1], f[:, 2]
        f = np.concatenate([np.stack([a, m[0], m[2]], 1), np.stack([m[0], b, m[1]], 1),
                            np.stack([m[2], m[1], c], 1), np.stack([m[0], m[1], m[2]], 1)])
    return v.astype(np.float32), f.astype(np.int32)


SCALING_LEVELS = (3, 4, 5, 6, 7)       # 1.3k .. 328k triangles
SCALING_LEVELS_BIG = (3, 4, 5, 6, 7, 8, 9)  # .. 1.3M, 5.2M


def scaling(levels=SCALING_LEVELS, rays: int = 1_000_000, repeats: int = 3, threads: int | None = None,
            seed: int = DEFAULT_SEED, traversal: str = bbh.core.SCENE_TRAVERSAL, progress=None) -> list[dict]:
    """Build time, memory and throughput of ours (sah) against Mitsuba llvm over icospheres."""
    rows = []
    for level in levels:
        v, f = icosphere(level)
        got = throughput(f"icosphere{level}", [("sah", None, traversal)], rays, repeats, threads, seed,
                         peers=("mitsuba-llvm",), mesh_arrays=(v, f))
        ours = next(r for r in got if r.tracer == "bbh")
        mitsuba = next((r for r in got if r.tracer == "mitsuba-llvm"), None)
        rows.append({"level": level, "triangles": len(f), "build_ms": 1e3 * ours.build_seconds,
                     "mitsuba_build_ms": 1e3 * mitsuba.build_seconds if mitsuba else None,
                     "bytes_per_triangle": ours.memory_bytes / len(f),
                     "layout_bytes_per_triangle": ours.layout_bytes / len(f) if ours.layout_bytes else None,
                     "mrays_per_s": ours.mrays_per_s,
                     "mitsuba_mrays_per_s": mitsuba.mrays_per_s if mitsuba else None,
                     "ratio_to_mitsuba": ours.mrays_per_s / mitsuba.mrays_per_s if mitsuba else None,
                     "agreement": ours.agreement, "traversal": traversal})
        if progress is not None:
            progress.update(1)
    return rows
