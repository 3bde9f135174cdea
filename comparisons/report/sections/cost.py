"""Section 4: cost heatmaps. `bbh_cost` renders per-pixel box tests and triangle tests (mean over
the pixel's camera rays) for each traversal, on the bunny and on the Cornell box, drawn with one
colour scale per scene and quantity so the traversals compare at a glance."""
from __future__ import annotations

import sys

import numpy as np

from bbh.names import SCENE_BUILDER

from .. import model as m
from ..settings import find_scene

ID, TITLE = "cost", "4. Cost heatmaps"
CHANNELS = ("box_tests", "tri_tests")
CHANNEL_LABELS = {"box_tests": "box tests / camera ray", "tri_tests": "triangle tests / camera ray"}


def channel(result, name: str) -> np.ndarray:
    """One named channel of a RenderResult as a (H, W) float array.

    `channels` may be a dict of arrays or the list of channel names of `image`'s last axis."""
    ch = result.channels
    if isinstance(ch, dict):
        if name not in ch:
            raise ValueError(f"bbh_cost result has no channel '{name}' (has {', '.join(ch)})")
        a = np.asarray(ch[name], dtype=np.float64)
        return a[..., 0] if a.ndim == 3 else a
    names = list(ch)
    if name not in names:
        raise ValueError(f"bbh_cost result has no channel '{name}' (has {', '.join(map(str, names))})")
    return np.asarray(result.image, dtype=np.float64)[..., names.index(name)]


def cost_images(scene: str, traversals: list, spp: int, res: int, seed: int) -> dict:
    """traversal -> channel -> (H, W) per-pixel tests of one scene (one piece)."""
    from bbh.mitsuba.render import render_file

    images = {}
    for t in traversals:
        r = render_file(scene, integrator="bbh_cost", spp=spp, res=res, traversal=t, seed=seed)
        images[t] = {c: channel(r, c) for c in CHANNELS}
    return images


def pieces(ctx) -> list:
    import bbh

    from ..pieces import Piece, scene_files

    out = []
    for kind in ("bunny", "cornell"):
        path = find_scene(kind)
        if path is not None:
            out.append(Piece(kind, cost_images, {"scene": str(path), "traversals": list(bbh.TRAVERSALS),
                                                 "spp": ctx.sizes.cost_spp, "res": ctx.sizes.cost_res,
                                                 "seed": ctx.seed},
                             files=scene_files(path), path_kwargs=("scene",), uses_mesh_dir=True))
    return out


def run(ctx) -> dict:
    from ..pieces import run_section

    return run_section(sys.modules[__name__], ctx)


def assemble(ctx, piece_results) -> dict:
    import bbh

    from ..pieces import Failed

    scenes = {"bunny": find_scene("bunny"), "cornell": find_scene("cornell")}
    blocks = [m.text(f"`bbh_cost` at {ctx.sizes.cost_res}x{ctx.sizes.cost_res} px, {ctx.sizes.cost_spp} spp, "
                     f"builder {SCENE_BUILDER} (the scenes' default): the per-pixel mean, over the pixel's camera rays, of box "
                     "tests and triangle tests. One colour scale per scene and quantity, shared by all "
                     "traversals."),
              m.command("bbh report --sections cost" + (" --quick" if ctx.mode == "quick" else ""))]
    for kind, path in scenes.items():
        if path is None:
            blocks.append(m.unavailable(f"no {'Cornell box' if kind == 'cornell' else 'bunny'} scene in scenes/"))
    traversals = list(bbh.TRAVERSALS)
    rows, data = [], []
    for kind, path in scenes.items():
        if path is None:
            continue
        got = piece_results.get(kind)
        if got is None or isinstance(got, Failed):
            # a failure: shown, the rest of the report kept, exit non-zero
            blocks.append(m.error(f"cost heatmaps of {path.name}: rendering failed "
                                  f"({got.reason if got is not None else 'not run'})"))
            continue
        images = got["result"]
        for t in traversals:
            stats = [path.stem, t] + [f(images[t][c]) for c in CHANNELS for f in (np.mean, np.max)]
            rows.append(stats)
            data.append(dict(zip(["scene", "traversal", "box_mean", "box_max", "tri_mean", "tri_max"], stats),
                             host=got["host"]))
        blocks.append(m.figure(_plot(ctx, path.stem, images, traversals),
                               f"Cost heatmaps of {path.name}: rows box tests and triangle tests, one column "
                               "per traversal, shared colour scale per row."))
    if rows:
        blocks.append(m.table("cost", "Tests per camera ray over the image",
                              [m.column("scene"), m.column("traversal"), m.column("box mean", ".2f"),
                               m.column("box max", ".1f"), m.column("tri mean", ".2f"), m.column("tri max", ".1f")],
                              rows))
    return m.section(ID, TITLE, blocks, data)


def _plot(ctx, scene, images, traversals) -> str:
    from matplotlib.colors import Normalize

    fig = ctx.new_figure(2.6 * len(traversals) + 1.0, 5.0)
    axes = fig.subplots(len(CHANNELS), len(traversals), squeeze=False)
    for row, c in enumerate(CHANNELS):
        norm = Normalize(0.0, max(float(images[t][c].max()) for t in traversals) or 1.0)
        for col, t in enumerate(traversals):
            ax = axes[row][col]
            im = ax.imshow(images[t][c], cmap="inferno", norm=norm, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                ax.set_title(t, fontsize=9)
        fig.colorbar(im, ax=list(axes[row]), label=CHANNEL_LABELS[c], shrink=0.9)
    fig.suptitle(f"{scene}: BBH cost per pixel", fontsize=10)
    return ctx.save_figure(fig, f"cost_{scene}")
