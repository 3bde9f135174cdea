"""The packet benchmark: the 8-wide traversal with packets against the one-ray path, and fast
mode's coherent groups by the interval test (wide8_frustum.h) against the packet traversal
(wide8_packet.h), on the article's incoherent rays, a pinhole camera's rows, one pixel's
samples side by side (Mitsuba's wavefront order) and shadow rays from those samples' hits
toward one of two lights per ray, closest and any hit, in one run.

    python -m bbh.comparisons.packet_benchmark [--rays 1000000] [--repeats 5] [--json]

Every path returns the same hits (tests/test_core_packets.py); rows quote medians of
interleaved repeats: "packets" is the default (coherent groups by the interval test), "packet
traversal" the same groups by wide8_packet.h, "speed-up" the one-ray path's time over the
default's."""
from __future__ import annotations

import argparse
import json
import math
import statistics
import time

import bbh
from bbh.core import interval_packets, packets, set_interval_packets, set_packets
from bbh.rays import camera_rays, pixel_sample_rays, two_light_shadow_rays

MESHES = ("bunny", "suzanne", "ico")


# The three ways a trace may take: (packets on, interval test on), packets without the
# interval test, and the one-ray path.
MODES = {"packets": (True, True), "packet_traversal": (True, False), "one_ray": (False, True)}


def ray_sets(v, f, bvh, rays: int) -> dict:
    """(origins, directions, tmax or None) of each set, about `rays` rays each."""
    side = max(1, int(math.isqrt(rays)))
    pixels = max(1, int(math.isqrt(max(1, rays // 8))))
    po, pd = pixel_sample_rays(v, pixels, pixels, 8)
    first = bvh.trace(po, pd, traversal="wide8")
    hit = first.prim >= 0
    so, sd, smax = two_light_shadow_rays(v, po[hit] + pd[hit] * (first.t[hit, None] * 0.9999))
    return {"article": (*bbh.article_rays(v, side * side), None), "camera": (*camera_rays(v, side, side), None),
            "pixel samples": (po, pd, None), "shadows": (so, sd, smax)}


def run(rays: int = 1_000_000, repeats: int = 5, meshes=MESHES, progress=None) -> list[dict]:
    rows = []
    before = packets(), interval_packets()
    try:
        for mesh in meshes:
            v, f = bbh.named_mesh(mesh)
            bvh = bbh.BBH(v, f, builder="sah")
            for label, (o, d, tmax) in ray_sets(v, f, bvh, rays).items():
                for any_hit in (False, True):
                    bvh.trace(o, d, tmax=tmax, traversal="wide8", any_hit=any_hit)  # first touch out of the timing
                    times = {mode: [] for mode in MODES}
                    for _ in range(repeats):
                        for mode, (on, interval) in MODES.items():
                            set_packets(on)
                            set_interval_packets(interval)
                            start = time.perf_counter()
                            bvh.trace(o, d, tmax=tmax, traversal="wide8", any_hit=any_hit)
                            times[mode].append(time.perf_counter() - start)
                    med = {mode: statistics.median(t) for mode, t in times.items()}
                    rows.append({"mesh": mesh, "rays": label, "query": "any hit" if any_hit else "closest",
                                 "count": len(o), "packets_mrays_per_s": len(o) / med["packets"] / 1e6,
                                 "packet_traversal_mrays_per_s": len(o) / med["packet_traversal"] / 1e6,
                                 "one_ray_mrays_per_s": len(o) / med["one_ray"] / 1e6,
                                 "speedup": med["one_ray"] / med["packets"]})
                    if progress is not None:
                        progress.update(1)
    finally:
        set_packets(before[0])
        set_interval_packets(before[1])
    return rows


def markdown(rows: list[dict]) -> str:
    lines = ["| mesh | rays | rays per set | query | packets Mrays/s | packet traversal Mrays/s | one-ray Mrays/s | speed-up |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['mesh']} | {r['rays']} | {r['count']:,} | {r['query']} | {r['packets_mrays_per_s']:.2f} | "
                     f"{r['packet_traversal_mrays_per_s']:.2f} | {r['one_ray_mrays_per_s']:.2f} | {r['speedup']:.2f}x |")
    return "\n".join(lines)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rays", type=int, default=1_000_000, help="rays per set (default 1000000)")
    p.add_argument("--repeats", type=int, default=5, help="interleaved repeats; medians (default 5)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = p.parse_args(argv)
    if args.rays < 1 or args.repeats < 1:
        p.error("--rays and --repeats must be at least 1")
    from tqdm import tqdm

    with tqdm(total=len(MESHES) * 8, desc="packet benchmark", unit="row") as bar:
        rows = run(args.rays, args.repeats, progress=bar)
    print(json.dumps(rows, indent=1) if args.json else
          f"median of {args.repeats} interleaved repeats, threads: all\n\n" + markdown(rows))


if __name__ == "__main__":
    main()
