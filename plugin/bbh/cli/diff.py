"""`bbh diff`: a scene through the BBH against Mitsuba (llvm, Embree) and embreex: hits and images."""
from __future__ import annotations

import argparse
import os
from pathlib import Path

from ..names import BUILDERS, SCENE_BUILDER, SCENE_TRAVERSAL, TRAVERSALS
from .output import emit_json, format_table
from .render import check_scene_path, parse_defines

DIFF_MARKER = ".bbh-diff"  # lists the files a diff wrote into --out (bbh.outdir)
# Peak memory per random ray of a diff (bytes): the Dr.Jit ray, three tracers' hits and their
# classification. /usr/bin/time -v (maximum resident set size) of `bbh diff` on an icosahedron
# scene (--res 8 --spp 2 --replicates 2) with 16,384 and 1,048,576 random rays: 275 bytes per
# ray between the two, rounded up.
BYTES_PER_RANDOM_RAY = 300


def register(sub) -> None:
    p = sub.add_parser(
        "diff", help="diff hits and images of a scene against Mitsuba (Embree) and embreex",
        description="(1) Hit results of primary rays (pixel centres) and random rays through the scene's bounding "
                    "sphere: ours against Mitsuba's native accel (llvm variant, Embree inside) on the whole scene, "
                    "and our mesh BBH against embreex on the same triangles: hit/miss agreement, same (shape, prim) "
                    "rate, relative t error, barycentric error; every disagreement classified as near an edge/vertex, "
                    "grazing, coincident surfaces, or neither (a bug). (2) Images: bbh_path and bbh_direct with "
                    "accel=bbh vs accel=mitsuba (same random numbers), and bbh_path vs Mitsuba's path in "
                    "expectation (Welch t-test per tile over independent replicates, Bonferroni). Writes heatmap "
                    "PNGs and summary.json into --out; exits 1 when a threshold fails.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("scene", type=Path, help="Mitsuba XML scene file")
    p.add_argument("--res", type=int, default=64, help="image width and height (the scene's $res)")
    p.add_argument("--spp", type=int, default=16, help="samples per pixel of each image")
    p.add_argument("--replicates", type=int, default=4, help="independent renders per side for the Welch test")
    p.add_argument("--random-rays", type=int, default=16384, help="random rays through the bounding sphere")
    p.add_argument("--seed", type=int, default=0, help="seed of rays and samplers")
    p.add_argument("--variant", default="llvm_ad_rgb", help="Mitsuba variant")
    p.add_argument("--traversal", default=SCENE_TRAVERSAL, choices=list(TRAVERSALS), help="BBH traversal")
    p.add_argument("--builder", default=SCENE_BUILDER, choices=list(BUILDERS), help="BBH builder")
    p.add_argument("--robust", action="store_true", help="watertight triangle test, conservative boxes")
    p.add_argument("-D", dest="defines", action="append", metavar="NAME=VALUE", help="scene parameter; repeatable")
    p.add_argument("--out", type=Path, default=None,
                   help=f"folder for figures and summary.json (default: out/diff/<scene>); must be new, empty, or "
                        f"written by an earlier bbh diff (it leaves a {DIFF_MARKER} marker listing its files)")
    p.add_argument("--force", action="store_true",
                   help="write into --out even if it holds files bbh diff did not write (they are kept, but "
                        "summary.json and the figures are overwritten)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run)


def run(args) -> int:
    from tqdm import tqdm

    from bbh.comparisons.scene_diff import diff_scene
    from .output import emit_json as _emit

    from ..mitsuba.preflight import check_seed
    from ..outdir import check_output_dir, mark_output_dir, remove_stale
    from ..paths import check_utf8_path
    from ..resources import check_ray_count

    for name, value, lo in (("--res", args.res, 8), ("--spp", args.spp, 1), ("--replicates", args.replicates, 2),
                            ("--random-rays", args.random_rays, 1)):
        if value < lo:
            raise ValueError(f"{name} must be at least {lo}, got {value}")
    check_seed(args.seed)
    check_ray_count(args.random_rays, "--random-rays", BYTES_PER_RANDOM_RAY)
    check_scene_path(args.scene)
    out = args.out or Path("out") / "diff" / args.scene.stem
    check_utf8_path(out, "--out")
    check_output_dir(out, DIFF_MARKER, "bbh diff", force=args.force)
    with tqdm(total=3, desc=f"diff {args.scene.name}", unit="stage", disable=args.json) as bar:
        summary = diff_scene(args.scene, out, res=args.res, spp=args.spp, seed=args.seed,
                             replicates=args.replicates, random_rays=args.random_rays, variant=args.variant,
                             traversal=args.traversal, builder=args.builder, robust=args.robust,
                             defines=parse_defines(args.defines), progress=bar)
    with open(out / "summary.json", "w") as f:
        _emit(summary, f)
    written = ["summary.json"] + [os.path.relpath(f, out) for f in summary["figures"]]
    remove_stale(out, DIFF_MARKER, keep=set(written), pattern="*.png")
    mark_output_dir(out, DIFF_MARKER, "bbh diff", written)
    if args.json:
        emit_json(summary)
        return 0 if summary["passed"] else 1
    rows = []
    for name, s in summary["hits"].items():
        d = s["disagreements"]
        rows.append([name, s["rays"], f"{100 * s['hit_miss_agreement']:.3f}", f"{100 * s['same_shape_prim_rate']:.3f}",
                     f"{s['rel_t_error_max']:.2e}", f"{s['rel_t_error_p999']:.2e}", f"{s['bary_error_max']:.2e}",
                     d["edge"], d["grazing"], d["coincident"], d["neither"],
                     f"{100 * s['agreement_outside_edge_grazing']:.3f}", "pass" if s["passed"] else "FAIL"])
    print(format_table(["rays/peer", "rays", "hit/miss %", "same prim %", "rel t max", "rel t p99.9", "bary max",
                        "edge", "grazing", "coincident", "neither", "agree* %", ""], rows,
                       f"{args.scene}: hits (ours vs peer; agree*: outside edge/grazing/coincident cases)"))
    print()
    rows = []
    for name, s in summary["images"].items():
        if "p_min" in s:
            detail = (f"p_min {s['p_min']:.3g} (>= {s['p_min_threshold']:.2g}), global p {s['p_global_mean']:.3g}, "
                      f"means {s['mean_a']:.4g} / {s['mean_b']:.4g}")
        else:
            detail = (f"mean rel diff {s['mean_relative_difference']:.2e}, differing pixels "
                      f"{s['differing_pixels']} ({100 * s['differing_pixel_fraction']:.3f} %)")
        rows.append([name, detail, "pass" if s["passed"] else "FAIL"])
    print(format_table(["images", "statistics", ""], rows, f"images at {args.res}x{args.res}, {args.spp} spp"))
    print(f"\ncompared: {summary['compared']}")
    print(f"{'PASSED' if summary['passed'] else 'FAILED'}; figures and summary.json in {out}")
    return 0 if summary["passed"] else 1
