"""Side-by-side timing of the two ways CPU hits reach Dr.Jit (one process, runs interleaved,
medians): 'numpy' = trace into NumPy arrays, then hits_to_drjit converts each field (the route
before output='drjit'); 'drjit' = trace(output='drjit'), the core writing into Dr.Jit buffers.

    .venv/bin/python scripts/time_hit_outputs.py [--rays N] [--repeats R] [--render-res W --render-spp S]
"""
from __future__ import annotations

import argparse
import statistics
import time

import bbh
import bbh.mitsuba  # noqa: F401  (sets up Dr.Jit's libLLVM)
import drjit as dr
import mitsuba as mi
import numpy as np
from bbh.mitsuba.convert import hits_to_drjit


def _timed(fn):
    dr.sync_thread()
    start = time.perf_counter()
    out = fn()
    dr.sync_thread()
    return time.perf_counter() - start, out


def direct(n: int, repeats: int) -> dict:
    v, f = bbh.named_mesh("bunny")
    bvh = bbh.BBH(v, f, builder="sah")
    o, d = bbh.article_rays(v, n)
    ray = mi.Ray3f(mi.Point3f(np.ascontiguousarray(o.T)), mi.Vector3f(np.ascontiguousarray(d.T)))
    dr.eval(ray.o, ray.d)

    def route(output):
        """Seconds of (trace, to Dr.Jit, a Dr.Jit kernel reading every field as the glue does)."""
        t_trace, hits = _timed(lambda: bvh.trace(ray.o, ray.d, tmax=ray.maxt, traversal="wide8", output=output))
        t_conv, h = _timed(lambda: hits_to_drjit(hits, mi))
        t_read, _ = _timed(lambda: dr.eval(dr.select(h.prim >= 0, h.t, 0.0) + h.u + h.v))
        return t_trace, t_conv, t_read

    times = {"numpy": [], "drjit": []}
    route(None), route("drjit")  # warm-up: wide8 layout, kernel compilation
    for _ in range(repeats):
        for name, output in (("numpy", None), ("drjit", "drjit")):
            times[name].append(route(output))
    return {k: [statistics.median(col) for col in zip(*x)] + [statistics.median(sum(r) for r in x)]
            for k, x in times.items()}


def render(res: int, spp: int, repeats: int) -> dict:
    from bbh.data import scene_dir
    from bbh.mitsuba.render import render_file

    plain = bbh.BBH.trace

    def forced(output):
        # The plugin asks for output='drjit'; 'numpy' replays the old route (NumPy, then convert).
        return lambda self, *a, **k: plain(self, *a, **{**k, "output": output})

    out = {"numpy": [], "drjit": []}
    try:
        for i in range(repeats + 1):
            for name, output in (("numpy", None), ("drjit", "drjit")):
                bbh.BBH.trace = forced(output)
                r = render_file(scene_dir() / "cbox.xml", integrator="bbh_path", res=res, spp=spp)
                if i:  # the first round warms up
                    out[name].append([r.seconds] + [r.timings[k] for k in ("trace_seconds", "eval_seconds",
                                                                           "convert_seconds")])
    finally:
        bbh.BBH.trace = plain
    return {k: [statistics.median(col) for col in zip(*x)] for k, x in out.items()}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rays", type=int, default=1_000_000)
    p.add_argument("--repeats", type=int, default=11)
    p.add_argument("--render-res", type=int, default=64)
    p.add_argument("--render-spp", type=int, default=4)
    p.add_argument("--render-repeats", type=int, default=5)
    a = p.parse_args()
    mi.set_variant("llvm_ad_rgb")
    t = direct(a.rays, a.repeats)
    print(f"bunny, {a.rays} article rays, wide8, medians of {a.repeats} (ms):")
    print("  route    trace  to Dr.Jit  reading kernel   total")
    for k, (tr, cv, rd, tot) in t.items():
        print(f"  {k:6s} {tr * 1e3:7.2f} {cv * 1e3:10.3f} {rd * 1e3:15.2f} {tot * 1e3:7.2f}")
    if a.render_repeats:
        r = render(a.render_res, a.render_spp, a.render_repeats)
        print(f"cbox bbh_path {a.render_res}px {a.render_spp} spp, medians of {a.render_repeats} renders (ms; "
              "the accel's TraceStats):")
        print("  route   render    trace  eval (shading)  convert (glue)")
        for k, (s, tr, ev, cv) in r.items():
            print(f"  {k:6s} {s * 1e3:7.1f} {tr * 1e3:8.1f} {ev * 1e3:15.1f} {cv * 1e3:15.2f}")


if __name__ == "__main__":
    main()
