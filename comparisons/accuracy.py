"""Hit accuracy against throughput, per intersection variant.

Every variant traces the same rays; its hits are compared with the float64 brute-force
reference (`bbh.brute_force(..., precision="float64")`, a watertight test in double
precision). Two ray sets per mesh: the article's sphere rays (what a renderer mostly sees) and
rays aimed at points on shared mesh edges (where a non-watertight test lets rays through).
Throughput is timed separately on a larger set of article rays (production mode), because the
float64 reference is a brute force and far too slow for that many rays.
"""
from __future__ import annotations

import statistics
import time
from dataclasses import asdict, dataclass

import numpy as np

import bbh
from bbh.rays import DEFAULT_SEED, article_sphere

# Relative t difference above which a hit counts as a different surface, not a rounding error.
WRONG_SURFACE_REL_T = 1e-3


@dataclass
class AccuracyRow:
    mesh: str
    variant: str            # e.g. "bbh fast (float32)"
    kind: str               # "ours", "peer" or "reference"
    ray_set: str            # "article" or "edge"
    rays: int
    reference_hits: int
    false_misses: int       # the reference hits, the variant misses (a leak on closed meshes)
    false_hits: int         # the variant hits, the reference misses
    wrong_surface: int      # both hit, but t differs by more than WRONG_SURFACE_REL_T (passed through)
    t_rel_err_max: float | None     # over rays both hit; None when none did
    t_rel_err_p999: float | None
    mrays_per_s: float      # production throughput on the timing rays
    timing_rays: int

    @property
    def hit_mismatch_rate(self) -> float:
        return (self.false_misses + self.false_hits + self.wrong_surface) / max(self.rays, 1)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["hit_mismatch_rate"] = self.hit_mismatch_rate
        return d


def edge_rays(vertices, faces, n: int, seed: int = DEFAULT_SEED) -> tuple[np.ndarray, np.ndarray]:
    """n rays from the article's sphere aimed at random points on random edges shared by two faces.

    The target point is rounded to float32, so it lies on the edge only up to rounding: exactly
    the case where a test that is not watertight may report neither triangle.
    """
    f = np.asarray(faces, np.int64)
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    uniq, counts = np.unique(edges, axis=0, return_counts=True)
    shared = uniq[counts >= 2]
    if len(shared) == 0:
        raise ValueError("mesh has no edge shared by two faces")
    rng = np.random.default_rng(seed)
    pick = shared[rng.integers(0, len(shared), n)]
    v = np.asarray(vertices, np.float64)
    s = rng.uniform(0.05, 0.95, (n, 1))
    target = v[pick[:, 0]] * (1 - s) + v[pick[:, 1]] * s
    center, radius = article_sphere(vertices)
    w = rng.normal(size=(n, 3))
    origin = center + radius * w / np.linalg.norm(w, axis=1, keepdims=True)
    d = target - origin
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return origin.astype(np.float32), d.astype(np.float32)


def _compare(hits, ref) -> tuple[int, int, int, float | None, float | None]:
    """False misses, false hits, wrong-surface hits, and the relative t error (max, 99.9th
    percentile) over rays that both hit the same surface."""
    hit, ref_hit = hits.hit, ref.hit
    false_misses = int((ref_hit & ~hit).sum())
    false_hits = int((hit & ~ref_hit).sum())
    both = hit & ref_hit
    ref_t = ref.t[both].astype(np.float64)
    err = np.abs(hits.t[both].astype(np.float64) - ref_t) / np.maximum(np.abs(ref_t), 1e-30)
    wrong = err > WRONG_SURFACE_REL_T
    err = err[~wrong]
    if len(err) == 0:
        return false_misses, false_hits, int(wrong.sum()), None, None
    return false_misses, false_hits, int(wrong.sum()), float(err.max()), float(np.quantile(err, 0.999))


def _median_seconds(fn, repeats: int) -> float:
    times = []
    for _ in range(max(repeats, 1)):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _variants(v, f):
    """(name, kind, trace(o, d) -> Hits). Peers that fail to import are left out."""
    tree = bbh.BBH(v, f)
    out = [("bbh fast (float32)", "ours", lambda o, d: tree.trace(o, d, robust=False)),
           ("bbh robust (watertight)", "ours", lambda o, d: tree.trace(o, d, robust=True))]
    try:
        from .peers.mitsuba_native import MitsubaNativePeer

        fast, robust = MitsubaNativePeer(v, f), MitsubaNativePeer(v, f, robust=True)
        out += [("Mitsuba llvm (Embree fast)", "peer", fast.trace),
                ("Mitsuba llvm (Embree robust)", "peer", robust.trace)]
    except ImportError:
        pass
    try:
        from .peers.embreex_peer import EmbreexPeer

        out.append(("embreex", "peer", EmbreexPeer(v, f).trace))
    except ImportError:
        pass
    out.append(("brute force float64 (reference)", "reference",
                lambda o, d: bbh.brute_force(v, f, o, d, precision="float64")))
    return out


def accuracy(mesh: str, rays: int, timing_rays: int, repeats: int = 3, seed: int = DEFAULT_SEED,
             progress=None) -> list[AccuracyRow]:
    """Rows for every variant and both ray sets of one mesh.

    rays: per ray set, compared with the float64 reference; timing_rays: article rays timed per
    variant (the brute-force reference is timed on the `rays` article rays instead)."""
    if rays < 1 or timing_rays < 1:
        raise ValueError("rays and timing_rays must be at least 1")
    v, f = bbh.named_mesh(mesh)
    sets = {"article": bbh.article_rays(v, rays, seed), "edge": edge_rays(v, f, rays, seed)}
    refs = {name: bbh.brute_force(v, f, o, d, precision="float64") for name, (o, d) in sets.items()}
    to, td = bbh.article_rays(v, timing_rays, seed + 1)
    rows = []
    for name, kind, trace in _variants(v, f):
        if kind == "reference":
            o, d = sets["article"]
            n_timed, secs = rays, _median_seconds(lambda: trace(o, d), 1)
        else:
            trace(to[:1024], td[:1024])  # warm-up (Dr.Jit compiles its kernel on first use)
            n_timed, secs = timing_rays, _median_seconds(lambda: trace(to, td), repeats)
        for set_name, (o, d) in sets.items():
            ref = refs[set_name]
            # The reference is exact by definition: its own errors are zero, not measured.
            fm, fh, ws, emax, e999 = _compare(trace(o, d), ref) if kind != "reference" else (0, 0, 0, 0.0, 0.0)
            rows.append(AccuracyRow(mesh, name, kind, set_name, rays, int(ref.hit.sum()), fm, fh, ws, emax, e999,
                                    n_timed / secs / 1e6, n_timed))
        if progress is not None:
            progress.update(1)
    return rows


def variant_count() -> int:
    """How many variants `accuracy` runs (for progress bars), without building anything."""
    n = 3  # ours fast, ours robust, reference
    try:
        import mitsuba  # noqa: F401

        n += 2
    except ImportError:
        pass
    try:
        import embreex  # noqa: F401

        n += 1
    except ImportError:
        pass
    return n
