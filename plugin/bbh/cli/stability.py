"""`bbh stability`: the numerical stability suite (stiff and extreme cases) against the float64 reference."""
from __future__ import annotations

import argparse
import sys

from ..resources import check_ray_count
from .output import emit_json

# The suite at --rays 20,000 and 80,000 on this project's 2-core machine (/usr/bin/time -v of
# `bbh stability --json`): 54 s and 181 s, 194 MB and 221 MB peak, so each ray per case adds
# 460 bytes and 2.1 ms (every case and tracer together); 10^6 rays per case are then about 35
# minutes, and more is refused. BYTES_PER_RAY rounds the measured slope up.
MAX_RAYS_PER_CASE = 10**6
BYTES_PER_RAY = 512


def register(sub) -> None:
    from ..comparisons.stability import ALL_TRACERS, CASES, DEFAULT_RAYS

    case_help = "; ".join(f"{name}: {c.title.split(' ', 1)[1]}" for name, c in CASES.items())
    p = sub.add_parser(
        "stability", help="numerical stability cases against the float64 reference",
        description="Runs stiff and extreme ray-tracing cases (rays at shared edges and vertices, the quad "
                    "diagonal of Mitsuba's test10, grazing rays, axis-aligned rays, far and tiny/huge meshes, "
                    "degenerate triangles, deep trees, secondary rays, NaN/inf input) through ours (fast and "
                    "robust), Mitsuba llvm (Embree fast and robust) and embreex (default flags and robust=False). "
                    "Each case counts leaks (rays that must hit but miss), false hits, relative t error against "
                    "the float64 brute-force reference, and passes or fails its stated criterion. "
                    f"Cases: {case_help}.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--rays", type=int, default=DEFAULT_RAYS, help="rays per case (split over its parts)")
    p.add_argument("--case", action="append", choices=list(CASES), default=None,
                   help="run only this case (repeatable; default: all)")
    p.add_argument("--tracers", default=None,
                   help=f"comma-separated tracers (default: all of {','.join(ALL_TRACERS)})")
    p.add_argument("--seed", type=int, default=6, help="ray generator seed")
    p.add_argument("--markdown", action="store_true", help="print the table as Markdown (for README.md)")
    p.add_argument("--json", action="store_true", help="machine-readable output (what run_suite returns)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..comparisons.stability import format_human, format_markdown, run_suite

    if args.rays < 1:
        raise ValueError(f"--rays must be at least 1, got {args.rays}")
    check_ray_count(args.rays, "--rays", BYTES_PER_RAY, MAX_RAYS_PER_CASE)
    if args.seed < 0:
        raise ValueError(f"--seed must not be negative, got {args.seed}")
    tracers = args.tracers.split(",") if args.tracers else None
    # The bar goes to stderr: with --json it shows only on a terminal, stdout stays pure JSON.
    results = run_suite(rays_per_case=args.rays, cases=args.case, progress=not args.json or sys.stderr.isatty(),
                        tracers=tracers,
                        seed=args.seed)
    if args.json:
        emit_json(results)
    elif args.markdown:
        print(format_markdown(results))
    else:
        print(format_human(results))
    return 0
