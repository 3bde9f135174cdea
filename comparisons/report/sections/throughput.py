"""Section 2: throughput against the peers, on the same rays in the same run, per mesh; GPU rows
from the GPU check's JSON when one is given or found."""
from __future__ import annotations

import importlib.util
import sys

import numpy as np

from .. import model as m
from ..gpu import load_gpu_rows
from ..settings import default_gpu_json

ID, TITLE = "throughput", "2. Throughput against the peers"
PEER_LABELS = {"mitsuba-llvm": "Mitsuba llvm ray_intersect_preliminary (Embree)", "embreex": "embreex (Embree, 1 thread)",
               "warp-cpu": "NVIDIA Warp mesh_query_ray (CPU)"}


def _warp_status() -> str | None:
    """None when the Warp peer can run, else why not."""
    if importlib.util.find_spec("warp") is None:
        return "NVIDIA Warp CPU row: warp-lang is not installed (optional extra: pip install -e '.[warp]')"
    if importlib.util.find_spec("bbh.comparisons.peers.warp_peer") is None:
        return "NVIDIA Warp CPU row: the adapter comparisons/peers/warp_peer.py does not exist yet"
    return None


def _peers() -> tuple:
    return ("mitsuba-llvm", "embreex") + (() if _warp_status() else ("warp-cpu",))


def pieces(ctx) -> list:
    """One piece per mesh: every tracer on its rays, timed in one task (so each ratio to Mitsuba
    pairs two timings from the same host)."""
    import bbh
    from bbh.meshes import ARTICLE_MESHES

    from ...throughput import throughput
    from ..pieces import Piece, mesh_files

    configs = [(b, None, t) for b in bbh.BUILDERS for t in bbh.TRAVERSALS]
    return [Piece(mesh, throughput, {"mesh": mesh, "configs": configs, "rays": ctx.sizes.throughput_rays,
                                     "repeats": ctx.sizes.throughput_repeats, "threads": None, "seed": ctx.ray_seed,
                                     "peers": _peers()}, files=mesh_files(mesh), uses_mesh_dir=True)
            for mesh in ARTICLE_MESHES]


def run(ctx) -> dict:
    from ..pieces import run_section

    return run_section(sys.modules[__name__], ctx)


def assemble(ctx, piece_results) -> dict:
    import bbh
    from bbh.meshes import ARTICLE_MESHES

    from ...throughput import ratio_to
    from ..pieces import failures, hosts, ok

    rays, repeats = ctx.sizes.throughput_rays, ctx.sizes.throughput_repeats
    warp_missing = _warp_status()
    done, where = ok(piece_results), hosts(piece_results)
    rows = [r for mesh in ARTICLE_MESHES if mesh in done for r in done[mesh]]
    ratios = ratio_to(rows)
    blocks = [m.text(f"{rays:,} article rays per mesh, traced by every tracer in this run; time = median of "
                     f"{repeats} repeat(s) after a warm-up. Ours: production mode (counters compiled out), all "
                     "CPU threads, tracing the rays' Dr.Jit arrays into Dr.Jit arrays (output='drjit'), as "
                     "Mitsuba traces its Ray3f; Mitsuba: Dr.Jit's thread pool; embreex: one thread, NumPy "
                     "arrays. 'x Mitsuba' = our "
                     "Mrays/s over Mitsuba's on the same mesh; 'same prim %' = rays whose primitive (or miss) "
                     "equals Mitsuba's."),
              m.command(f"bbh bench --throughput --rays {rays} --repeats {repeats} --seed {ctx.ray_seed} "
                        f"--builders {','.join(bbh.BUILDERS)}")]
    if warp_missing:
        blocks.append(m.unavailable(warp_missing))
    blocks += [m.error(f"throughput on {k}: {v}") for k, v in failures(piece_results).items()]
    if len(set(where.values())) > 1:
        blocks.append(m.text("Meshes ran on several hosts (" + ", ".join(f"{k}: {v}" for k, v in where.items())
                             + "); each ratio pairs timings from one host, Mrays/s across meshes do not compare."))
    table_rows = []
    for r in rows:
        ratio = ratios.get((r.mesh, r.config), 1.0 if r.tracer == "mitsuba-llvm" else None)
        table_rows.append([r.mesh, "bbh" if r.tracer == "bbh" else PEER_LABELS.get(r.tracer, r.tracer),
                           r.config or None, r.mrays_per_s, ratio, 1e3 * r.build_seconds,
                           r.memory_bytes / r.triangles if r.memory_bytes else None, 100 * r.hit_rate,
                           100 * r.agreement if r.agreement is not None else None])
    if table_rows:
        blocks.append(m.table(
            "throughput-cpu", "CPU throughput",
            [m.column("mesh"), m.column("tracer"), m.column("builder/traversal"), m.column("Mrays/s", ".2f"),
             m.column("x Mitsuba", ".2f"), m.column("build ms", ".1f"), m.column("bytes/tri", ".1f"),
             m.column("hit %", ".2f"), m.column("same prim %", ".3f")], table_rows,
            note="bytes/tri: our node and index arrays per triangle; '-' where a peer does not report it."))
    if rows:
        blocks.append(m.figure(_plot(ctx, rows), "Mrays/s per tracer and configuration, per mesh (same rays)."))
    gpu_blocks, gpu_data = _gpu_section(ctx)
    blocks += gpu_blocks
    return m.section(ID, TITLE, blocks, {"rays": rays, "repeats": repeats,
                                         "rows": [dict(r.to_dict(), ratio_to_mitsuba=ratios.get((r.mesh, r.config)),
                                                       host=where.get(r.mesh)) for r in rows], "gpu": gpu_data})


def _gpu_section(ctx):
    blocks = [m.subheading("GPU")]
    default = default_gpu_json()
    path = ctx.gpu_json or (default if default is not None and default.is_file() else None)
    if path is None:
        blocks.append(m.unavailable("GPU rows: no GPU check JSON (pass --gpu-json PATH, or, in a source checkout, "
                                    "put the file `scripts/gpu_check.sh --out DIR` writes at report/gpu/gpu_check.json)"))
        return blocks, None
    try:
        rows = load_gpu_rows(path)
    except ValueError as e:  # a malformed file found by default; an explicit --gpu-json is checked up front
        blocks.append(m.unavailable(f"GPU rows: {e}"))
        return blocks, {"path": str(path), "error": str(e)}
    ratio_keys = sorted({k for r in rows for k in r["ratios"]})
    blocks.append(m.text(f"From {path} (measured on the named device by the GPU check, not in this run)."))
    blocks.append(m.table(
        "throughput-gpu", "GPU throughput (from the GPU check)",
        [m.column("device"), m.column("mesh"), m.column("tracer"), m.column("config"), m.column("rays", ",d"),
         m.column("Mrays/s", ".2f")] + [m.column(k.replace("_", " "), ".2f") for k in ratio_keys],
        [[r["device"], r["mesh"], r["tracer"], r["config"], r["rays"], r["mrays_per_s"]]
         + [r["ratios"].get(k) for k in ratio_keys] for r in rows]))
    return blocks, {"path": str(path), "rows": rows}


def _plot(ctx, rows) -> str:
    meshes = list(dict.fromkeys(r.mesh for r in rows))
    per_mesh = max(sum(1 for r in rows if r.mesh == mesh) for mesh in meshes)
    fig = ctx.new_figure(4.0 * len(meshes), 0.28 * per_mesh + 1.2)
    axes = fig.subplots(1, len(meshes), squeeze=False)[0]
    for ax, mesh in zip(axes, meshes):
        mine = [r for r in rows if r.mesh == mesh]
        labels = [r.config if r.tracer == "bbh" else r.tracer for r in mine]
        colors = ["tab:blue" if r.tracer == "bbh" else "tab:gray" for r in mine]
        y = np.arange(len(mine))
        ax.barh(y, [r.mrays_per_s for r in mine], color=colors)
        ax.set_yticks(y, labels, fontsize=7)
        ax.invert_yaxis()
        ax.set_xlabel("Mrays/s")
        ax.set_title(mesh)
        ax.grid(axis="x", alpha=0.3)
    return ctx.save_figure(fig, "throughput")
