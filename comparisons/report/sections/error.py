"""Section 3: error against run time. (a) hit accuracy against throughput per intersection
variant, measured against the float64 reference on the same rays; (b) image error against
wall-clock time over an spp sweep, for bbh_path (accel=bbh, accel=mitsuba) and Mitsuba's path."""
from __future__ import annotations

import sys

import numpy as np

from .. import model as m
from ..settings import find_scene

ID, TITLE = "error", "3. Error against run time"
ZERO_FLOOR = 0.5   # a zero error is drawn at half of one ray in the rate (log axes cannot show 0)


def pieces(ctx) -> list:
    """One piece per mesh (hit accuracy) and one per scene (image error curves)."""
    from ...accuracy import accuracy
    from ...convergence import convergence
    from ..pieces import Piece, mesh_files, scene_files

    sizes = ctx.sizes
    out = [Piece(f"accuracy:{mesh}", accuracy, {"mesh": mesh, "rays": n, "timing_rays": sizes.accuracy_timing_rays,
                                                "repeats": sizes.throughput_repeats, "seed": ctx.ray_seed},
                 files=mesh_files(mesh), uses_mesh_dir=True) for mesh, n in sizes.accuracy_rays.items()]
    for kind in ("cornell", "bunny"):
        path = find_scene(kind)
        if path is not None:
            out.append(Piece(f"convergence:{kind}", convergence,
                             {"scene_path": str(path), "spps": list(sizes.convergence_spps),
                              "res": sizes.convergence_res, "ref_spp": sizes.convergence_ref_spp, "seed": ctx.seed},
                             files=scene_files(path), path_kwargs=("scene_path",), uses_mesh_dir=True))
    return out


def run(ctx) -> dict:
    from ..pieces import run_section

    return run_section(sys.modules[__name__], ctx)


def assemble(ctx, piece_results) -> dict:
    blocks, data = [m.subheading("3a. Hit accuracy against throughput")], {}
    acc_blocks, data["accuracy"] = _accuracy(ctx, piece_results)
    blocks += acc_blocks
    blocks.append(m.subheading("3b. Image error against wall-clock time"))
    conv_blocks, data["convergence"] = _convergence(ctx, piece_results)
    blocks += conv_blocks
    from ..pieces import hosts

    data["hosts"] = hosts(piece_results)
    return m.section(ID, TITLE, blocks, data)


def _accuracy(ctx, piece_results):
    from ...accuracy import WRONG_SURFACE_REL_T
    from ..pieces import failures, ok

    sizes = ctx.sizes
    done = ok(piece_results)
    rows = [r for mesh in sizes.accuracy_rays if f"accuracy:{mesh}" in done for r in done[f"accuracy:{mesh}"]]
    errors = [m.error(f"hit accuracy on {k.split(':', 1)[1]}: {v}") for k, v in failures(piece_results).items()
              if k.startswith("accuracy:")]
    if not rows:
        return errors, []
    blocks = [
        m.text("Each variant traces the same rays; its hits are compared with the float64 brute-force reference "
               "(watertight, double precision). Ray sets: 'article' = the article's sphere rays, 'edge' = rays "
               "from the same sphere aimed at random points (rounded to float32) on edges shared by two faces. "
               "false miss: the reference hits, the variant misses; false hit: the reverse; wrong surface: both "
               f"hit but t differs by more than {WRONG_SURFACE_REL_T:g} relative (the ray passed through an "
               "edge to a surface behind it, or stopped short); t error: relative, over the other rays both hit. "
               f"Mrays/s: production mode on {sizes.accuracy_timing_rays:,} article rays (median of "
               f"{sizes.throughput_repeats}); the brute-force reference is timed on the compared article rays. "
               "The reference's own errors are zero by definition."),
        m.command("bbh report --sections error" + (" --quick" if ctx.mode == "quick" else "")),
        m.table("accuracy", "Hit accuracy against the float64 reference",
                [m.column("mesh"), m.column("variant"), m.column("ray set"), m.column("rays", ",d"),
                 m.column("ref. hits", ",d"), m.column("false misses", ",d"), m.column("false hits", ",d"),
                 m.column("wrong surface", ",d"), m.column("mismatch %", ".3f"), m.column("t err max", ".2e"),
                 m.column("t err p99.9", ".2e"), m.column("Mrays/s", ".3g")],
                [[r.mesh, r.variant, r.ray_set, r.rays, r.reference_hits, r.false_misses, r.false_hits,
                  r.wrong_surface, 100 * r.hit_mismatch_rate, r.t_rel_err_max, r.t_rel_err_p999, r.mrays_per_s]
                 for r in rows]),
        m.figure(_plot_accuracy(ctx, rows),
                 "Hit mismatch rate against the float64 reference (false misses + false hits + wrong surface, "
                 "per ray) against throughput; hollow markers at the bottom edge are zero."),
    ]
    return errors + blocks, [r.to_dict() for r in rows]


def _plot_accuracy(ctx, rows) -> str:
    meshes = list(dict.fromkeys(r.mesh for r in rows))
    variants = list(dict.fromkeys(r.variant for r in rows))
    fig = ctx.new_figure(5.0 * len(meshes), 4.2)
    axes = fig.subplots(1, len(meshes), squeeze=False)[0]
    cmap = {v: f"C{k}" for k, v in enumerate(variants)}
    markers = {"article": "o", "edge": "^"}
    for ax, mesh in zip(axes, meshes):
        mine = [r for r in rows if r.mesh == mesh]
        floor = ZERO_FLOOR / max(r.rays for r in mine)
        for r in mine:
            rate = r.hit_mismatch_rate
            zero = rate == 0
            ax.scatter(r.mrays_per_s, floor if zero else rate, marker=markers[r.ray_set], s=55,
                       facecolors="none" if zero else cmap[r.variant], edgecolors=cmap[r.variant])
        ax.axhline(floor, color="gray", lw=0.6, ls=":")
        ax.set_xscale("log")
        ax.set_yscale("log")
        top = max([r.hit_mismatch_rate for r in mine] + [floor * 10])
        ax.set_ylim(floor / 2, top * 2)
        _major_labels_only(ax)
        ax.set_xlabel("Mrays/s (production, article rays)")
        ax.set_ylabel("hit mismatch rate vs float64")
        ax.set_title(f"{mesh}  (circle: article rays, triangle: edge rays)", fontsize=9)
        ax.grid(alpha=0.3, which="both")
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], ls="", marker="s", color=cmap[v], label=v) for v in variants]
    handles += [Line2D([], [], ls="", marker=mk, color="black", label=f"{name} rays") for name, mk in markers.items()]
    axes[0].legend(handles=handles, fontsize=7, loc="upper left")
    return ctx.save_figure(fig, "accuracy_vs_throughput")


def _convergence(ctx, piece_results):
    from ...convergence import RENDERERS, REL_MSE_EPS
    from ..pieces import Failed

    sizes = ctx.sizes
    scenes = {kind: find_scene(kind) for kind in ("cornell", "bunny")}
    blocks, results = [], []
    missing = [k for k, p in scenes.items() if p is None]
    for k in missing:
        blocks.append(m.unavailable(f"image error curves: no {'Cornell box' if k == 'cornell' else 'bunny'} "
                                    "scene in scenes/"))
    present = {k: p for k, p in scenes.items() if p is not None}
    if not present:
        return blocks, None
    spps = sizes.convergence_spps
    blocks.insert(0, m.text(
        f"{sizes.convergence_res}x{sizes.convergence_res} px, spp sweep {', '.join(map(str, spps))}; reference: "
        f"Mitsuba's native path at {sizes.convergence_ref_spp} spp with another seed. RMSE = sqrt(mean((x-r)^2)), "
        f"relMSE = mean((x-r)^2 / (r^2 + {REL_MSE_EPS:g})) over pixels and RGB; time = the render's wall clock "
        "(RenderResult.seconds; for accel=bbh it includes building the BBH, shown apart) after a discarded "
        "warm-up render per renderer (kernel compilation not counted). "
        "Curves flatten at the reference's own noise."))
    blocks.insert(1, m.command("bbh report --sections error" + (" --quick" if ctx.mode == "quick" else "")))
    for kind, path in present.items():
        got = piece_results.get(f"convergence:{kind}")
        if got is None or isinstance(got, Failed):
            # a failure: shown, the rest of the report kept, exit non-zero
            blocks.append(m.error(f"image error curves on {path.name}: rendering failed "
                                  f"({got.reason if got is not None else 'not run'})"))
            continue
        res = got["result"]
        results.append(res)
        blocks.append(m.table(
            f"convergence-{res['scene']}", f"Image error against time: {path.name}",
            [m.column("renderer"), m.column("spp", "d"), m.column("seconds", ".3f"),
             m.column("of which BBH build", ".3f"), m.column("RMSE", ".4e"), m.column("relMSE", ".4e")],
            [[p["renderer"], p["spp"], p["seconds"], p["build_seconds"], p["rmse"], p["rel_mse"]]
             for p in res["points"]]))
        blocks.append(m.figure(_plot_convergence(ctx, res, list(RENDERERS)),
                               f"RMSE and relMSE against wall-clock seconds, log-log: {path.name}."))
    return blocks, results


def _plot_convergence(ctx, res, renderers) -> str:
    fig = ctx.new_figure(9.0, 3.8)
    axes = fig.subplots(1, 2)
    for ax, key, label in ((axes[0], "rmse", "RMSE"), (axes[1], "rel_mse", "relMSE")):
        for k, name in enumerate(renderers):
            pts = [p for p in res["points"] if p["renderer"] == name]
            ax.plot([p["seconds"] for p in pts], [p[key] for p in pts], "o-", color=f"C{k}", label=name)
            for p in pts:
                ax.annotate(str(p["spp"]), (p["seconds"], p[key]), fontsize=6, xytext=(3, 3),
                            textcoords="offset points")
        ax.set_xscale("log")
        ax.set_yscale("log")
        _major_labels_only(ax)
        ax.set_xlabel("wall-clock seconds")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{res['scene']}: error against time (labels: spp)", fontsize=10)
    return ctx.save_figure(fig, f"convergence_{res['scene']}")


def _major_labels_only(ax):
    """Labels at 1, 2, 5 x 10^k only: matplotlib labels every minor tick of a log axis that spans
    less than a decade, and those labels overlap."""
    from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter

    for axis, (lo, hi) in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
        decades = np.log10(hi / lo) if lo > 0 and hi > lo else 0.0
        axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0) if decades < 1.5 else (1.0,)))
        axis.set_major_formatter(FormatStrFormatter("%.3g"))
        axis.set_minor_formatter(NullFormatter())
