"""The render benchmark: the Cornell box (scenes/cbox.xml), render time of each route against
Mitsuba's native `path` over Mitsuba's own meshes, in one run, at 256x256 / 64 spp and at
32x32 / 16 spp (where fixed per-bounce costs dominate).

    python -m bbh.comparisons.render_benchmark [--sizes 256x64,32x16] [--repeats 5] [--json]

Routes: Mitsuba's `path` over bbh shapes (the shape plugin: Embree calls the BBH back for every
mesh; and again with the scene's rectangles and cubes left to Embree, --native-builtins), bbh_path with accel=bbh (the project's integrator and tracer, the cuda route) and with
accel=mitsuba (our integrator, Mitsuba's tracer). Each configuration renders once at 32x32 first
(kernel compilation and the BBH build's first touch out of the timing), then `repeats` times per
size (median reported); repeats are interleaved across configurations. Breakdown of a bbh_path
render: trace = inside bvh.trace or Mitsuba's accel, eval = Dr.Jit's kernels (shading, sampling,
glue), convert = hits_to_drjit.
"""
from __future__ import annotations

import argparse
import statistics

from bbh.data import scene_dir
from bbh.names import SCENE_TRAVERSAL

SCENE = scene_dir() / "cbox.xml"
# (integrator, accel, builder, traversal, native_builtins)
CONFIGS = [("path", "mitsuba", "sah", SCENE_TRAVERSAL, False),  # Mitsuba native, Mitsuba's meshes
           ("path", "bbh", "sah", SCENE_TRAVERSAL, False),      # Mitsuba native over bbh shapes (the plugin)
           ("path", "bbh", "sah", SCENE_TRAVERSAL, True),       # the same, rectangles and cubes left to Embree
           ("bbh_path", "bbh", "sah", SCENE_TRAVERSAL, False),  # our integrator and tracer (the cuda route)
           ("bbh_path", "mitsuba", "sah", SCENE_TRAVERSAL, False)]  # our integrator, Mitsuba's tracer
SIZES = ((256, 64), (32, 16))


def run(sizes=SIZES, repeats=1, scene=SCENE, progress=None):
    import bbh.mitsuba  # noqa: F401
    import mitsuba as mi

    from bbh.mitsuba.render import render_file

    mi.set_log_level(mi.LogLevel.Error)
    rows = []
    for integ, accel, builder, traversal, builtins in CONFIGS:
        render_file(scene, res=32, spp=4, integrator=integ, accel=accel, builder=builder, traversal=traversal,
                    native_builtins=builtins)
    for res, spp in sizes:
        runs = {c: [] for c in CONFIGS}
        for _ in range(repeats):  # interleaved: machine noise hits every configuration alike
            for c in CONFIGS:
                integ, accel, builder, traversal, builtins = c
                runs[c].append(render_file(scene, res=res, spp=spp, integrator=integ, accel=accel, builder=builder,
                                           traversal=traversal, native_builtins=builtins))
                if progress:
                    progress.update(1)
        base = statistics.median(r.seconds for r in runs[CONFIGS[0]])
        for (integ, accel, builder, traversal, builtins), rs in runs.items():
            secs = [r.seconds for r in rs]
            mid = rs[secs.index(sorted(secs)[len(secs) // 2])]
            t = mid.timings
            route = "plugin" if t.get("route") == "plugin" else "integrators"
            rows.append({"res": res, "spp": spp, "integrator": integ, "route": route,
                         "tracer": ("bbh, built-ins native" if builtins else "bbh") if accel == "bbh" else "mitsuba",
                         "builder": builder if accel == "bbh" else None,
                         "traversal": traversal if accel == "bbh" else None,
                         "seconds": statistics.median(secs), "ratio_to_native_path": statistics.median(secs) / base,
                         "rays": mid.rays, "trace_seconds": t.get("trace_seconds"),
                         "eval_seconds": t.get("eval_seconds"), "convert_seconds": t.get("convert_seconds")})
    return {"scene": str(scene), "sizes": [list(s) for s in sizes], "repeats": repeats, "rows": rows}


def parse_sizes(text: str) -> tuple:
    """'256x64,32x16' -> ((256, 64), (32, 16)): resolution x samples per pixel."""
    try:
        sizes = tuple(tuple(int(x) for x in item.split("x")) for item in text.split(","))
    except ValueError:
        sizes = ()
    if not sizes or any(len(s) != 2 or min(s) < 1 for s in sizes):
        raise argparse.ArgumentTypeError(f"--sizes expects RESxSPP[,RESxSPP...], e.g. 256x64,32x16; got '{text}'")
    return sizes


def main(argv=None) -> int:
    from tqdm import tqdm

    from bbh.output import emit_json, format_table

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", type=parse_sizes, default=SIZES, help="RESxSPP list (default 256x64,32x16)")
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    if a.repeats < 1:
        p.error("--repeats must be at least 1")
    with tqdm(total=len(CONFIGS) * len(a.sizes) * a.repeats, desc="render benchmark", disable=a.json) as bar:
        out = run(a.sizes, a.repeats, progress=bar)
    if a.json:
        emit_json(out)
        return 0
    f = lambda x: "-" if x is None else f"{x:.3f}"
    rows = [[f"{r['res']}x{r['res']}/{r['spp']}", r["integrator"], r["route"], r["tracer"],
             f"{r['builder']}/{r['traversal']}" if r["builder"] else "-", f(r["seconds"]),
             f"{r['ratio_to_native_path']:.2f}", f"{r['rays']:,}" if r["rays"] else "-", f(r["trace_seconds"]),
             f(r["eval_seconds"])] for r in out["rows"]]
    print(format_table(["size/spp", "integrator", "route", "tracer", "config", "s", "x path", "rays", "trace s",
                        "Dr.Jit eval s"], rows, f"{out['scene']}: median of {a.repeats}, repeats interleaved"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
