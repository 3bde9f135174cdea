"""`bbh bench`: the reference article's benchmark, its tables, and throughput against peers."""
from __future__ import annotations

import argparse

from ..bench import (ARTICLE_BOX_TESTS, ARTICLE_TRAVERSALS, ARTICLE_TRIANGLE_TESTS, TRAVERSAL_LABELS,
                     article_table, run_article_bench)
from ..core import BUILDERS, TRAVERSALS, BBH, isa, isa_compiler
from ..meshes import ARTICLE_MESHES, named_mesh
from ..rays import DEFAULT_SEED
from .output import emit_json, format_table

DEFAULT_RAYS = 10_000_000
# Peak memory of --throughput per ray (bytes): the rays (NumPy and Dr.Jit), Mitsuba's and
# embreex's hits, plus the NumPy hits kept for each BBH row. Measured with /usr/bin/time -v
# (maximum resident set size) of `bbh bench --throughput --meshes ico --traversals wide8 --robust
# --repeats 1` at 1M and 3M rays (2 BBH rows): 212 bytes per ray between the two; the estimate
# below gives 232 for those two rows.
THROUGHPUT_BYTES_PER_RAY = 200
THROUGHPUT_BYTES_PER_ROW = 16


def register(sub) -> None:
    p = sub.add_parser(
        "bench", help="the article's benchmark (rays from a sphere around the mesh)",
        description="Traces the reference article's benchmark rays (two uniform sphere samples per ray, "
                    "radius 1.1 x the bounding sphere about the bounding-box centre) and reports box and "
                    "triangle tests per ray, hits, and production-mode throughput. --table prints the "
                    "article's two tables with its figures beside ours; --throughput times every "
                    "configuration against Mitsuba (llvm, Embree) and embreex on the same rays.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--mesh", default="bunny", choices=list(ARTICLE_MESHES), help="mesh of a single run")
    p.add_argument("--traversal", default="dirheur", choices=list(TRAVERSALS), help="traversal of a single run")
    p.add_argument("--builder", default="median", choices=list(BUILDERS), help="BBH builder")
    p.add_argument("--builders", default=None,
                   help="comma-separated builders for --table/--throughput (default: --builder)")
    p.add_argument("--leaf-size", type=int, default=None, help="leaf size (default: the builder's)")
    p.add_argument("--sah-cost", type=float, default=None,
                   help="SAH cost of a node visit in triangle tests (default: the builder's, 4)")
    p.add_argument("--rays", type=int, default=DEFAULT_RAYS, help="rays per cell")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help="ray generator seed")
    p.add_argument("--threads", type=int, default=0, help="CPU threads (0: all)")
    p.add_argument("--robust", action="store_true",
                   help="watertight triangle test, conservative boxes (with --throughput: robust rows "
                        "beside the fast ones)")
    p.add_argument("--table", action="store_true", help="print the article's two tables (all meshes)")
    p.add_argument("--throughput", action="store_true", help="Mrays/s against Mitsuba llvm and embreex")
    p.add_argument("--meshes", default=None, help="comma-separated meshes for --throughput (default: all three)")
    p.add_argument("--repeats", type=int, default=3, help="timing repeats for --throughput (median)")
    p.add_argument("--warp", action="store_true",
                   help="with --throughput: add NVIDIA Warp's CPU mesh_query_ray as a peer (needs warp-lang)")
    p.add_argument("--traversals", default=None,
                   help="comma-separated traversals for --throughput (default: all)")
    p.add_argument("--scaling", action="store_true",
                   help="build ms, bytes/tri and Mrays/s of ours (sah, the scene traversal) against Mitsuba llvm "
                        "over generated icospheres of 1.3k to 328k triangles")
    p.add_argument("--big", action="store_true", help="with --scaling: up to 5.2M triangles")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run)


def _builders(args) -> list[str]:
    names = args.builders.split(",") if args.builders else [args.builder]
    for b in names:
        if b not in BUILDERS:
            raise ValueError(f"unknown builder '{b}' (expected one of {', '.join(BUILDERS)})")
    return names


def check_bench_args(args) -> None:
    """Every numeric option, checked before anything runs (names the option)."""
    from ..core import MAX_LEAF_SIZE, MAX_THREADS
    from ..params import check_int_range
    from ..rays import MAX_RAYS, MAX_SEED
    from ..resources import check_ray_count

    if args.rays < 1:
        raise ValueError("--rays must be at least 1")
    check_int_range(args.rays, "--rays", 1, MAX_RAYS)
    # The article's runs make their rays on the fly (no memory per ray); --throughput and
    # --scaling hold them, every tracer's hits and Dr.Jit's copies.
    holds_rays = args.throughput or args.scaling
    configs = 1 if not args.throughput else len(_builders(args)) * (2 if args.robust else 1) * \
        (len(args.traversals.split(",")) if args.traversals else len(TRAVERSALS))
    check_ray_count(args.rays, "--rays", THROUGHPUT_BYTES_PER_RAY + THROUGHPUT_BYTES_PER_ROW * configs
                    if holds_rays else 0.0)
    check_int_range(args.seed, "--seed", 0, MAX_SEED)
    check_int_range(args.threads, "--threads (0: all)", 0, MAX_THREADS)
    check_int_range(args.repeats, "--repeats", 1, 10**6)
    if args.leaf_size is not None:
        check_int_range(args.leaf_size, "--leaf-size", 1, MAX_LEAF_SIZE)
    if args.sah_cost is not None and not (args.sah_cost >= 0 and args.sah_cost < float("inf")):
        raise ValueError(f"--sah-cost must be a finite number >= 0, got {args.sah_cost}")


def run(args) -> int:
    check_bench_args(args)
    if args.table:
        return run_table(args)
    if args.throughput:
        return run_throughput(args)
    if args.scaling:
        return run_scaling(args)
    from tqdm import tqdm

    v, f = named_mesh(args.mesh)
    bvh = BBH(v, f, builder=args.builder, leaf_size=args.leaf_size)
    # Counting run, then production run: the bar counts the rays of both (Ctrl-C stops either).
    with tqdm(total=2 * args.rays, desc=f"bench {args.mesh}/{args.traversal}", unit="ray", unit_scale=True,
              disable=args.json, leave=False) as bar:
        r = run_article_bench(bvh, args.mesh, args.traversal, args.rays, args.seed, threads=args.threads,
                              robust=args.robust, progress=lambda done, _total: bar.update(done - bar.n))
    if args.json:
        emit_json(r.to_dict())
        return 0
    print(f"mesh {args.mesh} ({bvh.tri_count} triangles), builder {bvh.builder}, leaf size {bvh.leaf_size}, "
          f"{bvh.node_count} nodes, depth {bvh.depth}, traversal {args.traversal}")
    print("== Benchmark Finished ==")
    print(f"Number of rays: {r.rays:,}".replace(",", "'"))
    print(f"Triangle hits: {r.hits} ({100 * r.hit_rate:.4f}%)")
    print(f"Triangle tests: {r.triangle_tests} ({r.tri_per_ray:.5f}/ray)")
    print(f"BBox tests: {r.box_tests} ({r.box_per_ray:.3f}/ray)")
    print("== Benchmark Reported ==")
    print(f"Production mode: {r.mrays_per_s:.2f} Mrays/s on {r.threads} threads; "
          f"counting/production time ratio {r.counting_seconds / r.production_seconds:.3f}")
    return 0


def run_table(args) -> int:
    from tqdm import tqdm

    builders = _builders(args)
    traversals = list(ARTICLE_TRAVERSALS) + [t for t in TRAVERSALS if t not in ARTICLE_TRAVERSALS]
    total = len(ARTICLE_MESHES) * len(builders) * len(traversals)
    with tqdm(total=total, desc="article table", unit="cell", disable=args.json) as bar:
        results = article_table(args.rays, builders, traversals, leaf_size=args.leaf_size, seed=args.seed,
                                threads=args.threads, progress=bar)
    if args.json:
        emit_json({"rays_per_cell": args.rays, "seed": args.seed,
                   "article": {"triangle_tests": ARTICLE_TRIANGLE_TESTS, "box_tests": ARTICLE_BOX_TESTS},
                   "results": [r.to_dict() for r in results]})
        return 0
    print(f"{args.rays:,} article rays per cell, seed {args.seed}; 'article' columns: the reference article's "
          "figures; ratio = ours / article")
    for title, attr, article in (("Triangle tests per ray", "tri_per_ray", ARTICLE_TRIANGLE_TESTS),
                                 ("BBox tests per ray", "box_per_ray", ARTICLE_BOX_TESTS)):
        headers = ["Model", "builder"]
        for t in traversals:
            headers += [TRAVERSAL_LABELS[t]] + (["article", "ratio"] if t in ARTICLE_TRAVERSALS else [])
        rows = []
        for mesh, (_, label) in ARTICLE_MESHES.items():
            for b in builders:
                row = [label, b]
                for t in traversals:
                    r = next(x for x in results if x.mesh == mesh and x.builder == b and x.traversal == t)
                    ours = getattr(r, attr)
                    row.append(f"{ours:.2f}")
                    if t in ARTICLE_TRAVERSALS:
                        ref = article[mesh][t]
                        row += [f"{ref:.2f}", f"{ours / ref:.3f}"]
                rows.append(row)
        print()
        print(format_table(headers, rows, title))
    print()
    print("hit rates: " + ", ".join(f"{r.mesh} {100 * r.hit_rate:.2f}%" for r in results
                                    if r.traversal == "baseline" and r.builder == builders[0]))
    return 0


def run_throughput(args) -> int:
    from tqdm import tqdm

    from bbh.comparisons.throughput import ratio_to, throughput

    builders = _builders(args)
    # --robust adds a watertight row beside every fast one (its cost, measured side by side)
    traversals = args.traversals.split(",") if args.traversals else list(TRAVERSALS)
    for t in traversals:
        if t not in TRAVERSALS:
            raise ValueError(f"unknown traversal '{t}' (expected one of {', '.join(TRAVERSALS)})")
    configs = [(b, args.leaf_size, t, r) for b in builders for t in traversals
               for r in ((False, True) if args.robust else (False,))]
    meshes = args.meshes.split(",") if args.meshes else list(ARTICLE_MESHES)
    for m in meshes:
        if m not in ARTICLE_MESHES:
            raise ValueError(f"unknown mesh '{m}' (expected one of {', '.join(ARTICLE_MESHES)})")
    rows = []
    with tqdm(total=len(meshes) * (len(configs) + 2 + bool(args.warp)), desc="throughput", unit="run",
              disable=args.json) as bar:
        for mesh in meshes:
            rows += throughput(mesh, configs, args.rays, args.repeats, args.threads or None, args.seed,
                               peers=("mitsuba-llvm", "embreex") + (("warp-cpu",) if args.warp else ()),
                               progress=bar, sah_traversal_cost=args.sah_cost)
    ratios = ratio_to(rows)
    if args.json:
        emit_json({"rays": args.rays, "repeats": args.repeats, "isa": isa(), "isa_compiler": isa_compiler(),
                   "rows": [dict(r.to_dict(), ratio_to_mitsuba=ratios.get((r.mesh, r.config))) for r in rows]})
        return 0
    table = []
    for r in rows:
        ratio = ratios.get((r.mesh, r.config))
        table.append([r.mesh, r.tracer, r.config or "-", f"{r.mrays_per_s:.2f}",
                      f"{ratio:.2f}" if ratio is not None else "1.00" if r.tracer == "mitsuba-llvm" else "-",
                      f"{1e3 * r.build_seconds:.1f}",
                      f"{r.memory_bytes / r.triangles:.1f}" if r.memory_bytes else "-",
                      f"{r.layout_bytes / r.triangles:.1f}" if r.layout_bytes else "-",
                      f"{100 * r.hit_rate:.2f}", f"{100 * r.agreement:.4f}" if r.agreement is not None else "-"])
    print(format_table(["mesh", "tracer", "config", "Mrays/s", "x Mitsuba", "build ms", "bytes/tri",
                        "layout B/tri", "hit %", "same prim %"], table,
                       f"{args.rays:,} article rays, median of {args.repeats}, threads: "
                       f"{args.threads or 'all'} (ours), Dr.Jit's pool (Mitsuba), 1 (embreex); ours: the "
                       f"{isa()} traversals built by {isa_compiler()}, tracing "
                       f"Mitsuba's Dr.Jit rays into Dr.Jit arrays (output='drjit'); bytes/tri: "
                       f"every layout the tree holds at that row, layout B/tri: what its traversal reads"))
    return 0


def run_scaling(args) -> int:
    from tqdm import tqdm

    from bbh.comparisons.throughput import SCALING_LEVELS, SCALING_LEVELS_BIG, scaling

    levels = SCALING_LEVELS_BIG if args.big else SCALING_LEVELS
    with tqdm(total=len(levels), desc="scaling", unit="mesh", disable=args.json) as bar:
        rows = scaling(levels, args.rays, args.repeats, args.threads or None, args.seed, progress=bar)
    if args.json:
        emit_json({"rays": args.rays, "repeats": args.repeats, "rows": rows})
        return 0
    fmt = lambda x, spec: "-" if x is None else format(x, spec)  # noqa: E731
    table = [[f"{r['triangles']:,}", fmt(r["build_ms"], ".1f"), fmt(r["mitsuba_build_ms"], ".1f"),
              fmt(r["bytes_per_triangle"], ".1f"), fmt(r["layout_bytes_per_triangle"], ".1f"),
              fmt(r["mrays_per_s"], ".2f"), fmt(r["mitsuba_mrays_per_s"], ".2f"), fmt(r["ratio_to_mitsuba"], ".2f")]
             for r in rows]
    print(format_table(["triangles", "build ms", "Mitsuba build ms", "bytes/tri", "layout B/tri", "Mrays/s",
                        "Mitsuba Mrays/s", "x Mitsuba"], table,
                       f"icospheres, {args.rays:,} article rays, median of {args.repeats}; ours: sah/"
                       f"{rows[0]['traversal'] if rows else '-'} (build: binary SAH tree on all threads, "
                       f"plus the collapse to the wide layout), bytes/tri: every layout held"))
    return 0
