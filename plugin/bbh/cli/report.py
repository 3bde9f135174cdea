"""`bbh report`: run the comparison experiments and write the report (HTML, Markdown, JSON, PNG)."""
from __future__ import annotations

import contextlib
import os
import sys

from .output import emit_json, format_table


def section_help() -> str:
    """'article, throughput, ...': the report's sections, as the report defines them."""
    from bbh.comparisons.report.sections import SECTION_IDS

    return ", ".join(SECTION_IDS)


def register(sub) -> None:
    p = sub.add_parser(
        "report", help="the comparison report (HTML, Markdown, results.json, figures)",
        description="Runs the comparison experiments and writes DIR/index.html (self-contained, figures "
                    "inlined), DIR/README.md, DIR/results.json and DIR/figures/*.png. Sections: 1 the "
                    "article's tables, 2 throughput against Mitsuba/Embree/embreex (and Warp, GPU rows), "
                    "3 error against run time (hit accuracy, image convergence), 4 cost heatmaps, 5 hit "
                    "and image diffs of every scene, 6 stability. A section whose optional dependency is missing "
                    "says so; one that fails otherwise is marked failed and the command exits 1. The full run takes about 15-20 minutes on 2 cores; --quick a few minutes.")
    p.add_argument("--quick", action="store_true", help="small sizes (tests, CI): a few minutes on 2 cores")
    p.add_argument("--out", default="report",
                   help="output folder (default: report); must be new, empty, or written by an earlier bbh report "
                        "(it leaves a .bbh-report marker listing its files)")
    p.add_argument("--force", action="store_true",
                   help="write into --out even if it holds files bbh report did not write (they are kept, but "
                        "README.md, index.html and results.json are overwritten)")
    p.add_argument("--sections", default=None, help=f"comma-separated subset of: {section_help()} (default: all)")
    p.add_argument("--gpu-json", default=None,
                   help="GPU check JSON (scripts/gpu_check.sh --out DIR writes one) whose rows join the "
                        "throughput section, marked with their device (default: report/gpu/gpu_check.json "
                        "when it exists)")
    p.add_argument("--seed", type=int, default=0, help="offset to every experiment's seed (default: 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    from .engine_args import add_engine_args

    add_engine_args(p)
    p.add_argument("--json", action="store_true", help="print a machine-readable summary of what was written")
    p.set_defaults(func=run)


@contextlib.contextmanager
def _stdout_to_stderr(active: bool):
    """With --json, stdout carries only the JSON: Mitsuba's C++ logger and anything else that
    prints during the run go to stderr (at the file-descriptor level, which C++ writes bypass)."""
    if not active:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def run(args) -> int:
    from bbh.comparisons.report import build_report

    sections = [s.strip() for s in args.sections.split(",") if s.strip()] if args.sections is not None else None
    if sections == []:
        raise ValueError(f"--sections {args.sections!r} names no section (expected some of: {section_help()})")
    if args.seed < 0:
        raise ValueError(f"--seed must not be negative, got {args.seed}")
    from .engine_args import check_engine_args

    check_engine_args(args)
    argv = ["report"] + sys.argv[2:] if len(sys.argv) > 1 and sys.argv[1] == "report" else None
    from .interrupts import responsive

    with _stdout_to_stderr(args.json), responsive(args.scheduler is not None or args.workers is not None):
        results = build_report(args.out, quick=args.quick, sections=sections, gpu_json=args.gpu_json,
                               seed=args.seed, progress=not args.no_progress, argv=argv, force=args.force,
                               scheduler=args.scheduler, workers=args.workers, ship_data=args.ship_data,
                               fresh=args.fresh)
    summary = {"out": args.out, "files": ["index.html", "README.md", "results.json"],
               "figures": [b["file"] for s in results["sections"] for b in s["blocks"] if b["type"] == "figure"],
               "sections": [{"id": s["id"], "title": s["title"], "status": s["status"]} for s in results["sections"]],
               "unavailable": results["unavailable"], "failed": results["failed"]}
    status = 1 if results["failed"] else 0  # the report is written either way; a failed section fails the run
    if results["meta"]["engine"].get("interrupted"):
        print(f"bbh report: interrupted; the partial report is in {args.out}", file=sys.stderr)
        status = 130
    for f in results["failed"]:
        print(f"bbh report: error: [{f['section']}] {f['error']}", file=sys.stderr)
    if args.json:
        emit_json(summary)
        return status
    print(format_table(["section", "status", "tables", "figures"],
                       [[s["title"], s["status"], sum(b["type"] == "table" for b in s["blocks"]),
                         sum(b["type"] == "figure" for b in s["blocks"])] for s in results["sections"]],
                       f"report written to {args.out}/ (index.html, README.md, results.json, figures/)"))
    for u in results["unavailable"]:
        print(f"  [{u['section']}] {u['reason']}")
    eng = results["meta"]["engine"]
    print(f"{eng['executed']} piece(s) run ({eng['engine']}), {eng['cached']} from the cache in {args.out}/cache")
    return status
