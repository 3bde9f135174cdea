"""The packet benchmark: the 8-wide traversal with packets (coherent groups of eight rays, and
every group on a tree of a few nodes) against the one-ray path, on the article's incoherent
rays and on a pinhole camera's coherent ones, closest and any hit, in one run.

    python -m bbh.comparisons.packet_benchmark [--rays 1000000] [--repeats 5] [--json]

Both paths return the same hits (tests/test_core_packets.py); rows quote medians of
interleaved repeats and the one-ray path's time over the packet path's ("speed-up")."""
from __future__ import annotations

import argparse
import json
import math
import statistics
import time

import bbh
from bbh.core import packets, set_packets
from bbh.rays import camera_rays

MESHES = ("bunny", "suzanne", "ico")


def run(rays: int = 1_000_000, repeats: int = 5, meshes=MESHES, progress=None) -> list[dict]:
    side = max(1, int(math.isqrt(rays)))
    rows = []
    before = packets()
    try:
        for mesh in meshes:
            v, f = bbh.named_mesh(mesh)
            bvh = bbh.BBH(v, f, builder="sah")
            sets = {"article": bbh.article_rays(v, side * side), "camera": camera_rays(v, side, side)}
            for label, (o, d) in sets.items():
                for any_hit in (False, True):
                    bvh.trace(o, d, traversal="wide8", any_hit=any_hit)  # first touch out of the timing
                    times = {True: [], False: []}
                    for _ in range(repeats):
                        for on in (True, False):
                            set_packets(on)
                            start = time.perf_counter()
                            bvh.trace(o, d, traversal="wide8", any_hit=any_hit)
                            times[on].append(time.perf_counter() - start)
                    on, off = statistics.median(times[True]), statistics.median(times[False])
                    rows.append({"mesh": mesh, "rays": label, "query": "any hit" if any_hit else "closest",
                                 "count": len(o), "packets_mrays_per_s": len(o) / on / 1e6,
                                 "one_ray_mrays_per_s": len(o) / off / 1e6, "speedup": off / on})
                    if progress is not None:
                        progress.update(1)
    finally:
        set_packets(before)
    return rows


def markdown(rows: list[dict]) -> str:
    lines = ["| mesh | rays | query | packets Mrays/s | one-ray Mrays/s | speed-up |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['mesh']} | {r['rays']} | {r['query']} | {r['packets_mrays_per_s']:.2f} | "
                     f"{r['one_ray_mrays_per_s']:.2f} | {r['speedup']:.2f}x |")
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

    with tqdm(total=len(MESHES) * 4, desc="packet benchmark", unit="row") as bar:
        rows = run(args.rays, args.repeats, progress=bar)
    print(json.dumps(rows, indent=1) if args.json else
          f"{rows[0]['count']:,} rays per set, median of {args.repeats}, threads: all\n\n" + markdown(rows))


if __name__ == "__main__":
    main()
