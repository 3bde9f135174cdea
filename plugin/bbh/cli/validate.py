"""`bbh validate`: a corpus of Mitsuba scenes through both tracers, judged by Mitsuba's own
render-test statistic (or, without a reference, the two renders against each other)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..names import BUILDERS, TRAVERSALS
from .engine_args import add_engine_args, check_engine_args
from .output import emit_json

DEFAULT_OUT = Path("out") / "validate"


def register(sub) -> None:
    p = sub.add_parser(
        "validate", help="check a corpus of Mitsuba scenes through both tracers (Mitsuba's render tests)",
        description="Renders every scene of PATH... (scene files, or folders searched for *.xml; fragments that "
                    "other scenes include, or whose root is not <scene>, are skipped) with its own integrator twice "
                    "at the same seed: over Mitsuba's own meshes (native) and with every mesh swapped for a bbh "
                    "shape (bbh). A scene in Mitsuba's render-test layout (<group>/<name>_<integrator>.xml with "
                    "refs/<name>_ref_rgb.exr and refs/<name>_ref_rgb_var.exr) is tested against its reference as "
                    "mitsuba3's src/render/tests/test_renders.py does: 2e6 samples per image, seed 0, "
                    "integrator=<integrator> as a scene parameter, the data's common/ folder on the file "
                    "resolver, a Z-test per pixel and channel in XYZ against the reference's variance (clamped "
                    "at 1e-4), Sidak-corrected alpha 0.01 over the pixels, pass when 99.75 % of the pixels pass. "
                    "Any other scene has its bbh render tested against the native one, as `bbh diff` does "
                    "(same-seed agreement, else a Welch test in expectation). Writes summary.json, table.md, "
                    "index.html (thumbnails, error images of failures) and images/ into --out. Exit status: 1 "
                    "when a bbh verdict is worse than the native one, 2 for usage errors.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("paths", nargs="+", type=Path, metavar="PATH", help="scene files or folders of scenes")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT,
                   help="output folder; must be new, empty, or written by an earlier bbh validate (it leaves a "
                        ".bbh-validate marker listing its files)")
    p.add_argument("--force", action="store_true", help="write into --out even if bbh validate did not write it")
    p.add_argument("--variant", default="llvm_ad_rgb", help="Mitsuba variant (scalar_* or llvm_*)")
    p.add_argument("--spp", type=int, default=None,
                   help="samples per pixel for every scene, instead of --spp-budget over the scene's pixels")
    p.add_argument("--spp-budget", type=int, default=2_000_000,
                   help="samples per image, spread over its pixels (Mitsuba's test: 2e6); lower it for quick runs "
                        "(the Z-test then has less power, and estimates far from normal at a few samples, such as "
                        "media, can fail for Mitsuba's own render too)")
    p.add_argument("--seed", type=int, default=0, help="sampler seed of both renders")
    p.add_argument("--replicates", type=int, default=4,
                   help="renders per side for the test in expectation of scenes without a reference")
    p.add_argument("--integrators", choices=("own", "mitsuba"), default="own",
                   help="own: each scene with its own integrator; mitsuba: also the integrators Mitsuba's JIT test "
                        "adds (path scenes with prb and prb_projective, direct with direct_projective, volpath "
                        "with volpathmis and prbvolpath)")
    p.add_argument("--no-warmup", action="store_true",
                   help="time each render without a 1-spp warm-up render first (the times then include compiling "
                        "Dr.Jit's kernels wherever its kernel cache is cold)")
    p.add_argument("--traversal", default=None, choices=list(TRAVERSALS), help="the bbh shapes' traversal (None: the scenes' default)")
    p.add_argument("--builder", default=None, choices=list(BUILDERS), help="the bbh shapes' builder (None: the scenes' default)")
    add_engine_args(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print summary.json's content instead of the table")
    p.set_defaults(func=run)


def run(args) -> int:
    from bbh.comparisons.report.machine import header
    from bbh.comparisons.validate.outputs import text_table
    from bbh.comparisons.validate.run import validate
    from bbh.comparisons.validate.scene_check import Settings

    from ..mitsuba.preflight import check_seed, check_spp
    from ..mitsuba.shape_plugin import supports_variant

    check_spp(args.spp, "--spp")
    check_spp(args.spp_budget, "--spp-budget")
    check_seed(args.seed)
    check_engine_args(args)
    if args.replicates < 2:
        raise ValueError(f"--replicates must be at least 2, got {args.replicates}")
    if not supports_variant(args.variant):
        raise ValueError(f"--variant {args.variant}: the bbh shape plugin runs in scalar_* and llvm_* variants only")
    settings = Settings(variant=args.variant, spp=args.spp, spp_budget=args.spp_budget, seed=args.seed,
                        replicates=args.replicates, traversal=args.traversal, builder=args.builder,
                        warmup=not args.no_warmup)
    argv = ["validate"] + sys.argv[2:] if len(sys.argv) > 1 and sys.argv[1] == "validate" else None
    meta = header(argv)
    from .interrupts import responsive

    with responsive(args.scheduler is not None or args.workers is not None):  # waits on Dask, not inside a render
        data = validate(args.paths, args.out, settings, integrators=args.integrators, meta=meta,
                        scheduler=args.scheduler, workers=args.workers, ship_data=args.ship_data, fresh=args.fresh,
                        force=args.force, progress=not args.no_progress and not args.json)
    status = 1 if data["counts"]["worse"] else 0
    if data["engine"].get("interrupted"):
        print(f"bbh validate: interrupted; {data['done']} of {data['planned']} rows in {args.out / 'summary.json'}",
              file=sys.stderr)
        status = 130
    if args.json:
        emit_json(data)
        return status
    print(text_table(data["rows"], f"bbh validate ({args.variant}): {data['done']} of {data['planned']} rows"))
    for host, t in data["totals"].items():
        print(f"\n{host}: {t['scenes']} scenes, native {t['native_seconds']:.1f} s, bbh {t['bbh_seconds']:.1f} s, "
              f"bbh/native {t['ratio']:.2f}" if t["ratio"] is not None else f"\n{host}: no timings")
    for r in data["rows"]:
        for side in ("native", "bbh"):
            if r[side].get("error"):
                print(f"  {r['scene']} ({r['integrator'] or 'own'}) {side}: {r[side]['error']}")
    c = data["counts"]
    eng = data["engine"]
    print(f"\nbbh: {c['bbh']['pass']} pass, {c['bbh']['fail']} fail, {c['bbh']['error']} error; native: "
          f"{c['native']['pass']} pass, {c['native']['fail']} fail, {c['native']['error']} error; "
          f"{c['worse']} worse than native; {len(data['skipped'])} fragment(s) skipped; "
          f"{eng.get('executed', 0)} task(s) run, {eng.get('cached', 0)} from the cache")
    print(f"{'FAILED' if status == 1 else 'PASSED' if status == 0 else 'INTERRUPTED'}; summary.json, table.md and "
          f"index.html in {args.out}")
    return status
