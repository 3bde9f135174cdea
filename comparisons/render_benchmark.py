"""The render benchmark: the Cornell box (the project scene cbox.xml) at 256x256, 64 spp; render time
of bbh_path (accel=bbh) over Mitsuba's native C++ `path`, in one run, and where the time goes.

    python -m bbh.comparisons.render_benchmark [--res 256] [--spp 64] [--repeats 1] [--json]

Each configuration renders once at 32x32 first (kernel compilation and the BBH build's first
touch out of the timing), then `repeats` times at full size (median reported). Breakdown of a
bbh_path render: trace = inside bvh.trace (core traversal) or Mitsuba's accel, eval = waiting
for Dr.Jit's kernels (shading, sampling, the glue ops), convert = hits_to_drjit and building
PreliminaryIntersection3f; the rest (Python, film) is the remainder of the total.
"""
from __future__ import annotations

import argparse
import statistics

from bbh.data import scene_dir

SCENE = scene_dir() / "cbox.xml"
CONFIGS = [("path", "mitsuba", "sah", "wide"),          # Mitsuba native (accel unused)
           ("bbh_path", "bbh", "sah", "wide"),            # the plugin's defaults
           ("bbh_path", "bbh", "median", "dirheur"),      # the article's configuration
           ("bbh_path", "mitsuba", "sah", "wide")]        # our integrator, Mitsuba's tracer


def run(res=256, spp=64, repeats=1, scene=SCENE, progress=None):
    import bbh.mitsuba  # noqa: F401
    import mitsuba as mi

    from bbh.mitsuba.render import render_file

    mi.set_log_level(mi.LogLevel.Error)
    rows = []
    for integ, accel, builder, traversal in CONFIGS:
        kw = dict(integrator=integ, accel=accel, builder=builder, traversal=traversal)
        render_file(scene, res=32, spp=4, **kw)
        runs = [render_file(scene, res=res, spp=spp, **kw) for _ in range(repeats)]
        secs = [r.seconds for r in runs]
        mid = runs[secs.index(sorted(secs)[len(secs) // 2])]
        t = mid.timings
        rows.append({"integrator": integ, "accel": accel if integ != "path" else "mitsuba (native)",
                     "builder": builder if accel == "bbh" else None,
                     "traversal": traversal if accel == "bbh" else None,
                     "seconds": statistics.median(secs), "rays": mid.rays,
                     "trace_seconds": t.get("trace_seconds"), "eval_seconds": t.get("eval_seconds"),
                     "convert_seconds": t.get("convert_seconds")})
        if progress:
            progress.update(1)
    base = rows[0]["seconds"]
    for r in rows:
        r["ratio_to_native_path"] = r["seconds"] / base
    return {"scene": str(scene), "res": res, "spp": spp, "repeats": repeats, "rows": rows}


def main(argv=None) -> int:
    from tqdm import tqdm

    from bbh.output import emit_json, format_table

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--res", type=int, default=256)
    p.add_argument("--spp", type=int, default=64)
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    with tqdm(total=len(CONFIGS), desc="render benchmark", disable=a.json) as bar:
        out = run(a.res, a.spp, a.repeats, progress=bar)
    if a.json:
        emit_json(out)
        return 0
    f = lambda x: "-" if x is None else f"{x:.2f}"
    rows = [[r["integrator"], r["accel"], r["builder"] or "-", r["traversal"] or "-", f(r["seconds"]),
             f(r["ratio_to_native_path"]), f"{r['rays']:,}" if r["rays"] else "-", f(r["trace_seconds"]),
             f(r["eval_seconds"]), f(r["convert_seconds"])] for r in out["rows"]]
    print(format_table(["integrator", "accel", "builder", "traversal", "s", "x path", "rays", "trace s",
                        "Dr.Jit eval s", "convert s"], rows,
                       f"{out['scene']}: {a.res}x{a.res}, {a.spp} spp, median of {a.repeats}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
