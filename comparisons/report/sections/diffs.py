"""Section 5: hit and image diffs. `diff_scene` (what `bbh diff` runs) on every project scene:
a pass/fail summary, every figure it measured, and its diff heatmaps."""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from .. import model as m
from ..settings import project_scenes

ID, TITLE = "diffs", "5. Hit and image diffs"


def flatten(obj, prefix: str = "") -> list[tuple[str, object]]:
    """(dotted key, value) for every number and bool leaf of a nested summary, in order."""
    out = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            out += flatten(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(obj, (list, tuple)):
        if len(obj) <= 8:  # short lists (e.g. per-channel values) are figures; long ones are raw data
            for i, v in enumerate(obj):
                out += flatten(v, f"{prefix}[{i}]")
    elif isinstance(obj, (bool, int, float)) and not isinstance(obj, str):
        out.append((prefix, obj))
    return out


def diff_piece(scene: str, res: int, spp: int, seed: int) -> dict:
    """`diff_scene` on one scene (one piece): its summary and its heatmaps as PNG bytes (the
    figures travel back to the machine that writes the report)."""
    from ...scene_diff import diff_scene

    with tempfile.TemporaryDirectory(prefix="bbh-report-diff-") as tmp:
        r = diff_scene(scene, Path(tmp) / Path(scene).stem, res=res, spp=spp, seed=seed)
        figures = {Path(f).stem: Path(f).read_bytes() for f in r.get("figures", [])}
    return {"result": r, "figures": figures}


def pieces(ctx) -> list:
    from ..pieces import Piece, scene_files

    return [Piece(path.name, diff_piece, {"scene": str(path), "res": ctx.sizes.diff_res, "spp": ctx.sizes.diff_spp,
                                          "seed": ctx.seed},
                  files=scene_files(path), path_kwargs=("scene",), uses_mesh_dir=True) for path in project_scenes()]


def run(ctx) -> dict:
    from ..pieces import run_section

    return run_section(sys.modules[__name__], ctx)


def assemble(ctx, piece_results) -> dict:
    from ..pieces import Failed

    scenes = project_scenes()
    if not scenes:
        return m.section(ID, TITLE, [m.unavailable("no scenes in scenes/*.xml")])
    res, spp = ctx.sizes.diff_res, ctx.sizes.diff_spp
    blocks = [m.text(f"`diff_scene` on every project scene at {res}x{res} px, {spp} spp: hit results of our "
                     "BBH against Mitsuba's native accel and embreex, and images accel=bbh against accel=mitsuba "
                     "and bbh_path against Mitsuba's path. All figures it reports are listed below."),
              m.command(f"bbh diff scenes/SCENE.xml --json  (here at --res {res} --spp {spp})")]
    summary, entries, figures, data = [], [], [], []
    for path in scenes:
        got = piece_results.get(path.name)
        if got is None or isinstance(got, Failed):  # one scene failing must not hide the others (exit non-zero)
            blocks.append(m.error(f"diff of {path.name}: {got.reason if got is not None else 'not run'}"))
            continue
        r, pngs = got["result"]["result"], got["result"]["figures"]
        summary.append([path.name, bool(r.get("passed"))])
        for group in ("hits", "images"):
            for name, entry in (r.get(group) or {}).items():
                entries.append((group, path.name, name, flatten(entry)))
        copied = []
        for name, png in pngs.items():
            unique = name if name.startswith(path.stem) else f"{path.stem}_{name}"
            copied.append(ctx.write_figure(png, f"diff_{unique}"))
            figures.append(m.figure(copied[-1], f"{path.name}: {name.replace('_', ' ')}"))
        data.append({"scene": path.name, "result": dict(r, figures=copied), "host": got["host"]})
    if summary:
        blocks.append(m.table("diffs-summary", "Diff verdicts", [m.column("scene"), m.column("passed")], summary))
    blocks += _entry_tables(entries)
    blocks += figures
    return m.section(ID, TITLE, blocks, data)


def _entry_tables(entries) -> list[dict]:
    """One wide table per group ('hits', 'images') and kind of comparison (entries measuring the
    same quantities), a row per scene and comparison, every quantity diff_scene reported."""
    kinds: dict = {}
    for group, scene, name, leaves in entries:
        keys = tuple(k for k, _ in leaves)
        kinds.setdefault((group, keys), []).append((scene, name, dict(leaves)))
    tables = []
    for k, ((group, keys), rows) in enumerate(kinds.items()):
        title = ("Hit results" if group == "hits" else "Image comparisons") + ": " + \
            ", ".join(sorted({n.split("/")[0].split(":")[0] for _, n, _ in rows}))
        cols = [m.column("scene"), m.column("comparison")] + [m.column(key, ".6g") for key in keys]
        tables.append(m.table(f"diffs-{group}-{k + 1}", title, cols,
                              [[scene, name] + [leaves[key] for key in keys] for scene, name, leaves in rows]))
    return tables
