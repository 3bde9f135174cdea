"""Section 1: the reference article's two tables (triangle and box tests per ray), reproduced
for every builder and traversal of the project, with the article's figures and the ratio."""
from __future__ import annotations

import sys

import numpy as np

from .. import model as m

ID, TITLE = "article", "1. The article's tables, reproduced"


def _traversals():
    import bbh
    from bbh.bench import ARTICLE_TRAVERSALS

    return list(ARTICLE_TRAVERSALS) + [t for t in bbh.TRAVERSALS if t not in ARTICLE_TRAVERSALS]


def _label(t: str) -> str:
    from bbh.bench import TRAVERSAL_LABELS

    return TRAVERSAL_LABELS.get(t, t)


def pieces(ctx) -> list:
    """One piece per mesh: every builder and traversal on it."""
    import bbh
    from bbh.bench import article_table
    from bbh.meshes import ARTICLE_MESHES

    from ..pieces import Piece, mesh_files

    return [Piece(mesh, article_table, {"rays": ctx.sizes.article_rays, "builders": list(bbh.BUILDERS),
                                        "traversals": _traversals(), "meshes": [mesh], "seed": ctx.ray_seed},
                  files=mesh_files(mesh), uses_mesh_dir=True) for mesh in ARTICLE_MESHES]


def run(ctx) -> dict:
    from ..pieces import run_section

    return run_section(sys.modules[__name__], ctx)


def assemble(ctx, piece_results) -> dict:
    import bbh
    from bbh.bench import ARTICLE_BOX_TESTS, ARTICLE_TRIANGLE_TESTS, ARTICLE_TRAVERSALS
    from bbh.meshes import ARTICLE_MESHES

    from ..pieces import failures, hosts, ok

    failed = failures(piece_results)
    if failed:  # the tables need every mesh
        return m.section(ID, TITLE, [m.error(f"article tables on {k}: {v}") for k, v in failed.items()])
    done = ok(piece_results)
    builders, traversals = list(bbh.BUILDERS), _traversals()
    rays = ctx.sizes.article_rays
    results = [r for mesh in ARTICLE_MESHES for r in done[mesh]]
    cells = {(r.mesh, r.builder, r.traversal): r for r in results}

    blocks = [m.text(f"{rays:,} rays of the article's scheme per cell (two uniform sphere samples per ray, "
                     "sphere of 1.1 x the bounding radius about the bounding-box centre; the article used 10M). "
                     "Columns 'article' hold the article's figures, 'ratio' = ours / article. Builders: "
                     + ", ".join(builders) + "; the article's own tree is the median builder with one "
                     "triangle per leaf."),
              m.command(f"bbh bench --table --rays {rays} --seed {ctx.ray_seed} --builders {','.join(builders)}")]
    for table_id, title, attr, article in (
            ("article-triangle-tests", "Triangle tests per ray", "tri_per_ray", ARTICLE_TRIANGLE_TESTS),
            ("article-box-tests", "BBox tests per ray", "box_per_ray", ARTICLE_BOX_TESTS)):
        cols = [m.column("Model"), m.column("builder")]
        for t in traversals:
            cols.append(m.column(_label(t), ".2f"))
            if t in ARTICLE_TRAVERSALS:
                cols += [m.column("article", ".2f"), m.column("ratio", ".3f")]
        rows = []
        for mesh, (_, label) in ARTICLE_MESHES.items():
            for b in builders:
                row = [label, b]
                for t in traversals:
                    ours = getattr(cells[(mesh, b, t)], attr)
                    row.append(ours)
                    if t in ARTICLE_TRAVERSALS:
                        row += [article[mesh][t], ours / article[mesh][t]]
                rows.append(row)
        blocks.append(m.table(table_id, title, cols, rows))
    blocks.append(m.table(
        "article-trees", "Trees and hit rates (the article: 73.14 % hits on the bunny)",
        [m.column("Model"), m.column("builder"), m.column("nodes", ",d"), m.column("depth", "d"),
         m.column("hit %", ".2f")],
        [[label, b, cells[(mesh, b, traversals[0])].node_count, cells[(mesh, b, traversals[0])].depth,
          100 * cells[(mesh, b, traversals[0])].hit_rate]
         for mesh, (_, label) in ARTICLE_MESHES.items() for b in builders]))
    blocks.append(m.figure(_plot(ctx, cells, builders, traversals, ARTICLE_MESHES, ARTICLE_TRIANGLE_TESTS,
                                 ARTICLE_BOX_TESTS),
                           "Tests per ray, ours (bars) against the article (black marks), per builder."))
    data = {"rays_per_cell": rays, "builders": builders, "traversals": traversals,
            "article": {"triangle_tests": ARTICLE_TRIANGLE_TESTS, "box_tests": ARTICLE_BOX_TESTS},
            "results": [r.to_dict() for r in results], "hosts": hosts(piece_results)}
    return m.section(ID, TITLE, blocks, data)


def _plot(ctx, cells, builders, traversals, meshes, article_tri, article_box) -> str:
    fig = ctx.new_figure(4.2 * len(builders), 6.0)
    axes = fig.subplots(2, len(builders), squeeze=False)
    width = 0.8 / len(traversals)
    x = np.arange(len(meshes))
    for col, b in enumerate(builders):
        for row, (attr, article, ylabel) in enumerate((("tri_per_ray", article_tri, "triangle tests / ray"),
                                                        ("box_per_ray", article_box, "box tests / ray"))):
            ax = axes[row][col]
            for k, t in enumerate(traversals):
                pos = x + (k - (len(traversals) - 1) / 2) * width
                ax.bar(pos, [getattr(cells[(mesh, b, t)], attr) for mesh in meshes], width, label=_label(t))
                if t in next(iter(article.values())):
                    ax.scatter(pos, [article[mesh][t] for mesh in meshes], marker="_", s=200, color="black",
                               zorder=3, label="article" if k == 0 else None)
            ax.set_xticks(x, [label for _, label in meshes.values()])
            ax.set_ylabel(ylabel)
            ax.set_title(f"builder: {b}")
            ax.grid(axis="y", alpha=0.3)
    axes[0][0].legend(fontsize=7)
    return ctx.save_figure(fig, "article_tests")
