"""The route benchmark: where a ray's time goes between Mitsuba's mesh, the `bbh` shape and the
BBH core, on the very same rays. Per mesh and ray set (the packet benchmark's: the article's
incoherent rays, one pixel's samples side by side, shadow rays toward one of two lights), closest
and any hit, three tracers interleaved in one process:

- "mesh": `scene.ray_intersect_preliminary` / `scene.ray_test` of a scene holding the mesh
  (llvm_ad_rgb: Embree traces the triangles);
- "bbh shape": the same calls on a scene holding the mesh as a `bbh` shape (Embree calls the
  plugin back with its packets; the core answers them);
- "core": `bbh.BBH.trace` on the same rays (no Embree, no Mitsuba).

    python -m bbh.comparisons.route_benchmark [--rays 1000000] [--repeats 5] [--json]

"bbh shape" minus "core" is the plugin route's overhead (Embree's user-geometry layer, Mitsuba's
callback, the shape's marshalling); "core" over "mesh" is the traversal's own gap. Times are wall
nanoseconds per ray on all threads, medians of interleaved repeats, each timed call right after an
untimed one of the same tracer."""
from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

import bbh

from .packet_benchmark import MESHES, ray_sets

TRACERS = ("mesh", "bbh_shape", "core")


def run(rays: int = 1_000_000, repeats: int = 5, meshes=MESHES, progress=None) -> list[dict]:
    import bbh.mitsuba  # noqa: F401  (the plugin)
    import drjit as dr

    from .peers.mitsuba_native import MitsubaNativePeer, mesh_from_arrays

    rows = []
    for name in meshes:
        v, f = bbh.named_mesh(name)
        core = bbh.BBH(v, f, builder="sah")
        peer = MitsubaNativePeer(v, f)  # llvm_ad_rgb: the mesh in a scene of its own
        mi = peer.mi
        scenes = {"mesh": peer.scene,
                  "bbh_shape": mi.load_dict({"type": "scene", "m": {"type": "bbh", "mesh": mesh_from_arrays(mi, v, f)}})}
        for label, (o, d, tmax) in ray_sets(v, f, core, rays).items():
            if label == "camera":  # the pixel samples are the coherent set Mitsuba's renders trace
                continue
            ray = peer.rays(o, d)
            if tmax is not None:
                ray.maxt = mi.Float(np.asarray(tmax, np.float32))
                dr.eval(ray.maxt)
            for any_hit in (False, True):
                def scene_trace(scene):
                    if any_hit:
                        dr.eval(scene.ray_test(ray))
                    else:
                        pi = scene.ray_intersect_preliminary(ray)
                        dr.eval(pi.t, pi.prim_uv, pi.prim_index)
                    dr.sync_thread()

                calls = {"mesh": lambda: scene_trace(scenes["mesh"]),
                         "bbh_shape": lambda: scene_trace(scenes["bbh_shape"]),
                         "core": lambda: core.trace(o, d, tmax=tmax, traversal="wide8", any_hit=any_hit)}
                for call in calls.values():
                    call()  # kernels compiled, caches warm: out of the timing
                times = {k: [] for k in TRACERS}
                for _ in range(repeats):
                    for k in TRACERS:
                        # Each timed call right after an untimed one of the same tracer: the
                        # tracers' thread pools differ (Dr.Jit's for Mitsuba, the core's own), and
                        # a pool that another tracer's call left spinning, or one that went to
                        # sleep, slowed the next call by up to 2x in short sets.
                        calls[k]()
                        start = time.perf_counter()
                        calls[k]()
                        times[k].append(time.perf_counter() - start)
                ns = {k: statistics.median(t) / len(o) * 1e9 for k, t in times.items()}
                rows.append({"mesh": name, "rays": label, "query": "any hit" if any_hit else "closest",
                             "count": len(o), **{f"{k}_ns_per_ray": ns[k] for k in TRACERS},
                             "route_overhead_ns_per_ray": ns["bbh_shape"] - ns["core"],
                             "bbh_shape_over_mesh": ns["bbh_shape"] / ns["mesh"],
                             "core_over_mesh": ns["core"] / ns["mesh"]})
                if progress is not None:
                    progress.update(1)
    return rows


def markdown(rows: list[dict]) -> str:
    lines = ["| mesh | rays | query | mesh ns/ray | bbh shape ns/ray | core ns/ray | route overhead ns/ray | "
             "bbh shape / mesh | core / mesh |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['mesh']} | {r['rays']} | {r['query']} | {r['mesh_ns_per_ray']:.1f} | "
                     f"{r['bbh_shape_ns_per_ray']:.1f} | {r['core_ns_per_ray']:.1f} | "
                     f"{r['route_overhead_ns_per_ray']:.1f} | {r['bbh_shape_over_mesh']:.2f} | {r['core_over_mesh']:.2f} |")
    return "\n".join(lines)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--rays", type=int, default=1_000_000, help="rays per set (default 1000000)")
    p.add_argument("--repeats", type=int, default=5, help="interleaved repeats; medians (default 5)")
    p.add_argument("--meshes", default=",".join(MESHES), help=f"comma-separated among {', '.join(MESHES)} (default: all)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = p.parse_args(argv)
    meshes = tuple(m.strip() for m in args.meshes.split(",") if m.strip())
    if args.rays < 1 or args.repeats < 1:
        p.error("--rays and --repeats must be at least 1")
    if not meshes or any(m not in MESHES for m in meshes):
        p.error(f"--meshes takes names among {', '.join(MESHES)}; got '{args.meshes}'")
    from tqdm import tqdm

    with tqdm(total=len(meshes) * 6, desc="route benchmark", unit="row", disable=args.json) as bar:
        rows = run(args.rays, args.repeats, meshes, progress=bar)
    print(json.dumps(rows, indent=1) if args.json else
          f"wall ns per ray, all threads, median of {args.repeats} interleaved repeats\n\n" + markdown(rows))


if __name__ == "__main__":
    main()
