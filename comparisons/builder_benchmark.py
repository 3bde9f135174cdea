"""The builders side by side: binned SAH (`sah`, the scenes' default) against SAH with spatial
splits (`sbvh`), on the same meshes and rays, with Mitsuba's own build (Embree, at the build
quality Mitsuba asks for) beside them.

| mesh | what |
|---|---|
| bunny, suzanne, ico | the article's meshes |
| bunny_slivers | the bunny crossed by 40 long thin triangles (generated, seed 3): their boxes overlap most of the bunny's nodes, the case spatial splits are for |
| icospheres | 439 level-4 icospheres at the plugin benchmark's random places and sizes (2.2M triangles, the size of its `many_meshes` scene), with --big |

Per mesh and builder: build milliseconds (median of the repeats), triangle references in the
leaves (per triangle), box and triangle tests per ray (counting mode), the wide8 traversal's
Mrays/s on the article's rays (median, builders interleaved), and what a refit in place (the same
positions) does to the tree's SAH cost (a refitted sbvh leaf bounds the part of each cut triangle
inside the region its splits cut it to, so the splits' gain survives a refit). Every tree's hits
are compared with the first builder's: spatial splits change the tree, never a hit.
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import bbh

BUILDERS = ("sah", "sbvh")
MESHES = ("bunny", "suzanne", "ico", "bunny_slivers")
BIG_MESHES = ("icospheres",)
SLIVERS = 40
ICOSPHERES, ICOSPHERE_LEVEL = 439, 4


def bunny_with_slivers(seed: int = 3, slivers: int = SLIVERS):
    """The bunny with `slivers` long thin triangles across it: each joins two random points of
    the bunny's box, its third corner near their midpoint."""
    rng = np.random.default_rng(seed)
    vb, fb = bbh.named_mesh("bunny")
    lo, hi = vb.min(0), vb.max(0)
    a, b = rng.uniform(lo, hi, (slivers, 3)), rng.uniform(lo, hi, (slivers, 3))
    c = (a + b) / 2 + rng.normal(size=(slivers, 3)) * 0.02 * float((hi - lo).max())
    v = np.concatenate([vb, a, b, c]).astype(np.float32)
    k = len(vb) + np.arange(slivers)
    f = np.concatenate([fb, np.stack([k, k + slivers, k + 2 * slivers], 1)]).astype(np.int32)
    return v, f


def icospheres(count: int = ICOSPHERES, level: int = ICOSPHERE_LEVEL, seed: int = 7):
    """The plugin benchmark's many_meshes geometry as one mesh: its random translations and
    scales, drawn in its order (ten colours first)."""
    from .throughput import icosphere

    v0, f0 = icosphere(level)
    rng = np.random.default_rng(seed)
    for _ in range(10):
        rng.uniform(0.1, 0.9, 3)
    vs, fs = [], []
    for i in range(count):
        t = rng.uniform([-6, -3, -6], [6, 3, 6])
        s = float(rng.uniform(0.2, 0.6))
        vs.append((v0 * s + t).astype(np.float32))
        fs.append(f0 + i * len(v0))
    return np.concatenate(vs), np.concatenate(fs).astype(np.int32)


def mesh_arrays(name: str):
    if name == "bunny_slivers":
        return bunny_with_slivers()
    if name == "icospheres":
        return icospheres()
    return bbh.named_mesh(name)


def mitsuba_build_seconds(vertices, faces, repeats: int) -> float:
    from .peers.mitsuba_native import MitsubaNativePeer

    return statistics.median(MitsubaNativePeer(vertices, faces).build_seconds for _ in range(repeats))


def refit_cost_growth(tree: bbh.BBH) -> float:
    """The tree's wide8 SAH cost after a refit to its own positions, over its cost before (the
    tree is refitted in place: its hits stay those of the same positions)."""
    o, d = bbh.article_rays(tree.vertices, 1)
    tree.trace(o, d, traversal="wide8")  # builds the wide8 layout, which sah_cost reads
    built = tree.sah_cost("wide8")
    tree.refit(tree.vertices)
    return tree.sah_cost("wide8") / built


def run(meshes=MESHES, builders=BUILDERS, rays: int = 1_000_000, repeats: int = 5, mitsuba: bool = True,
        progress=None) -> dict:
    rows = []
    for name in meshes:
        v, f = mesh_arrays(name)
        o, d = bbh.article_rays(v, rays)
        trees, build = {}, {b: [] for b in builders}
        for _ in range(repeats):
            for b in builders:
                trees[b] = bbh.BBH(v, f, builder=b)
                build[b].append(trees[b].build_seconds)
        first = None
        counts = {}
        for b in builders:
            h = trees[b].trace(o, d, traversal="wide8", counters=True)
            counts[b] = h
            if first is None:
                first = h
            elif not (np.array_equal(h.hit, first.hit) and np.array_equal(h.t[h.hit], first.t[first.hit])
                      and np.array_equal(h.prim[h.hit], first.prim[first.hit])):
                raise AssertionError(f"{name}: the {b} tree's hits differ from the {builders[0]} tree's")
        seconds = {b: [] for b in builders}
        for _ in range(repeats):
            for b in builders:
                start = time.perf_counter()
                trees[b].trace(o, d, traversal="wide8")
                seconds[b].append(time.perf_counter() - start)
            if progress:
                progress.update(1)
        embree_ms = mitsuba_build_seconds(v, f, repeats) * 1e3 if mitsuba else None
        refit_growth = {b: refit_cost_growth(trees[b]) for b in builders}
        base = statistics.median(seconds[builders[0]])
        for b in builders:
            t = statistics.median(seconds[b])
            rows.append({"mesh": name, "triangles": len(f), "builder": b,
                         "build_ms": statistics.median(build[b]) * 1e3, "mitsuba_build_ms": embree_ms,
                         "refs_per_tri": trees[b]._tree.ref_count / len(f),
                         "box_tests": float(counts[b].box_tests.mean()), "tri_tests": float(counts[b].tri_tests.mean()),
                         "mrays_s": rays / t / 1e6, "time_ratio": t / base, "refit_cost_ratio": refit_growth[b]})
        del trees
    return {"rays": rays, "repeats": repeats, "traversal": "wide8", "rows": rows}


def main(argv=None) -> int:
    from tqdm import tqdm

    from bbh.output import emit_json, format_table

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--meshes", default=",".join(MESHES),
                   help=f"comma-separated, among {', '.join(MESHES + BIG_MESHES)} (default: {','.join(MESHES)})")
    p.add_argument("--big", action="store_true", help="add the 2.2M-triangle icospheres")
    p.add_argument("--rays", type=int, default=1_000_000, help="article rays per mesh (default 1,000,000)")
    p.add_argument("--repeats", type=int, default=5, help="builds and timed traces per builder (default 5)")
    p.add_argument("--no-mitsuba", action="store_true", help="leave out Mitsuba's build time")
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    meshes = tuple(m.strip() for m in a.meshes.split(",") if m.strip()) + (BIG_MESHES if a.big else ())
    bad = [m for m in meshes if m not in MESHES + BIG_MESHES]
    if bad or not meshes:
        p.error(f"--meshes takes names among {', '.join(MESHES + BIG_MESHES)}; got '{a.meshes}'")
    if a.repeats < 1 or a.rays < 1:
        p.error("--repeats and --rays must be at least 1")
    with tqdm(total=len(meshes) * a.repeats, desc="builder benchmark", disable=a.json) as bar:
        out = run(meshes, rays=a.rays, repeats=a.repeats, mitsuba=not a.no_mitsuba, progress=bar)
    if a.json:
        emit_json(out)
        return 0
    rows = [[r["mesh"], r["triangles"], r["builder"], f"{r['build_ms']:.1f}",
             "-" if r["mitsuba_build_ms"] is None else f"{r['mitsuba_build_ms']:.1f}", f"{r['refs_per_tri']:.3f}",
             f"{r['box_tests']:.2f}", f"{r['tri_tests']:.2f}", f"{r['mrays_s']:.2f}", f"{r['time_ratio']:.3f}",
             f"{r['refit_cost_ratio']:.2f}"]
            for r in out["rows"]]
    print(format_table(["mesh", "triangles", "builder", "build ms", "Mitsuba build ms", "refs/tri", "box tests/ray",
                        "tri tests/ray", "Mrays/s", "time / sah", "SAH cost refitted / built"], rows,
                       f"{a.rays:,} article rays, wide8, medians of {a.repeats}, builders interleaved; same hits"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
