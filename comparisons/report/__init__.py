"""The comparison report: runs the experiments of `comparisons/` and writes DIR/results.json,
DIR/index.html (self-contained), DIR/README.md and DIR/figures/*.png.

results.json = {"meta": header, "sizes": ..., "summary": table, "sections": [section, ...],
"unavailable": [...], "failed": [...]}
where each section is {"id", "title", "status" (ok | partial | unavailable | failed), "blocks",
"data"} (see model.py). A section that cannot run because an optional dependency or input is
missing says so ("not available: <reason>") and never shows made-up figures; a section (or one
of its renders) that fails for any other reason is reported as "failed: <error>" and listed in
"failed", and `bbh report` exits non-zero.
"""
from __future__ import annotations

import json
from pathlib import Path

import bbh  # noqa: F401  (first: it points Dr.Jit at a working libLLVM before anything imports drjit)

from . import machine
from . import model as m
from .context import FIGURE_DIR, Context
from .model import jsonable
from .pieces import Failed
from .render import render_html, render_markdown
from .sections import SECTION_IDS, SECTIONS
from .settings import FULL, QUICK
from .summary import summary_table


REPORT_MARKER = ".bbh-report"


def build_report(out, quick: bool = False, sections=None, gpu_json=None, seed: int = 0, progress: bool = True,
                 argv: list[str] | None = None, force: bool = False, scheduler: str | None = None,
                 workers: int | None = None, ship_data: bool = False, fresh: bool = False) -> dict:
    """Runs the chosen sections (all by default) and writes the report into `out`; returns results.
    `out` must be new, empty, or a folder an earlier build_report marked as its own (the
    REPORT_MARKER file listing what it wrote); force=True writes into any folder.

    Each section's independent pieces (pieces.py) are tasks of bbh.comparisons.engine: in this
    process by default, on a LocalCluster of `workers` processes, or on the Dask cluster at
    `scheduler`; finished pieces are cached in out/cache by their inputs (`fresh` ignores it)."""
    from bbh.outdir import claim_output_dir, mark_output_dir, remove_stale

    from ..engine.cache import TaskCache
    from ..engine.runner import run_tasks

    chosen = list(sections) if sections is not None else list(SECTION_IDS)
    if not chosen:
        raise ValueError(f"no section chosen (expected some of {', '.join(SECTION_IDS)})")
    unknown = [s for s in chosen if s not in SECTION_IDS]
    if unknown:
        raise ValueError(f"unknown section(s) {', '.join(unknown)} (expected some of {', '.join(SECTION_IDS)})")
    if gpu_json is not None:
        from .gpu import load_gpu_rows

        gpu_json = Path(gpu_json)
        if not gpu_json.is_file():
            raise FileNotFoundError(f"GPU check JSON not found: {gpu_json}")
        load_gpu_rows(gpu_json)  # a malformed file is an error now, not after the long runs
    out = claim_output_dir(out, REPORT_MARKER, "bbh report", force=force)
    # Figures an earlier run wrote (and recorded in the marker) go; nothing else is deleted.
    remove_stale(out, REPORT_MARKER, keep=set(), pattern=f"{FIGURE_DIR}/*.png")
    mode = "quick" if quick else "full"
    ctx = Context(out=out, sizes=QUICK if quick else FULL, mode=mode, seed=int(seed), progress=progress,
                  gpu_json=gpu_json)
    meta = machine.header(argv)
    meta["mode"] = mode
    mods = [s for s in SECTIONS if s.ID in chosen]
    planned, broken = {}, {}
    for mod in mods:
        try:
            planned[mod.ID] = mod.pieces(ctx)
        except Exception as e:  # noqa: BLE001 - reported in the report and by the exit status
            broken[mod.ID] = f"{type(e).__name__}: {e}"
    tasks, owners = piece_tasks(mods, planned, mode, ship_data)
    results: dict = {mid: {} for mid in planned}
    cache = TaskCache(out)
    stats = run_tasks(tasks, lambda i, r, cached: results[owners[i][0]].__setitem__(owners[i][1], r),
                      lambda t, why: Failed(why), scheduler=scheduler, workers=workers, cache=cache, fresh=fresh,
                      progress=progress, desc="report")
    for mid, name in owners:  # Ctrl-C: what did not finish is written as failed (a valid partial report)
        results[mid].setdefault(name, Failed("not run: the report was interrupted"))
    done = []
    for mod in mods:
        if mod.ID in broken:
            done.append(m.section(mod.ID, mod.TITLE, [m.error(broken[mod.ID])]))
            continue
        try:
            done.append(mod.assemble(ctx, results[mod.ID]))
        except Exception as e:  # noqa: BLE001 - reported in the report and by the exit status
            done.append(m.section(mod.ID, mod.TITLE, [m.error(f"{type(e).__name__}: {e}")]))
    meta["engine"] = dict(stats.to_dict(), ship_data=ship_data)
    results = jsonable({
        "meta": meta, "sizes": ctx.sizes.to_dict(), "seed": ctx.seed,
        "summary": summary_table(done), "sections": done,
        "unavailable": [{"section": s["id"], "reason": b["text"]} for s in done for b in s["blocks"]
                        if b["type"] == "unavailable"],
        "failed": [{"section": s["id"], "error": b["text"]} for s in done for b in s["blocks"]
                   if b["type"] == "error"]})
    (out / "results.json").write_text(json.dumps(results, indent=1, allow_nan=False))
    (out / "index.html").write_text(render_html(results, out))
    (out / "README.md").write_text(render_markdown(results))
    written = ["results.json", "index.html", "README.md"] + [
        f"{FIGURE_DIR}/{p.name}" for p in (out / FIGURE_DIR).glob("*.png")
        if any(b.get("file", "").endswith(p.name) for sec in done for b in sec["blocks"] if b["type"] == "figure")]
    mark_output_dir(out, REPORT_MARKER, "bbh report", written + cache.files())
    return results


def piece_tasks(mods, planned: dict, mode: str, ship_data: bool):
    """The engine's tasks for the sections' pieces, and (section id, piece name) of each. A piece's
    cache key: its section, name and arguments, its input files' content, the mode and the code."""
    from ..engine.cache import task_key
    from ..engine.files import code_fingerprint, content_hash
    from ..engine.runner import Task
    from .pieces import call_piece, piece_bundle

    tasks, owners = [], []
    for mod in mods:
        for p in planned.get(mod.ID, []):
            key = task_key({"section": mod.ID, "piece": p.name, "kwargs": p.kwargs, "mode": mode,
                            "files": content_hash(p.files) if p.files else None, "code": code_fingerprint()})
            tasks.append(Task(key, f"{mod.ID}:{p.name}", call_piece,
                              (p.fn, p.kwargs, piece_bundle(p) if ship_data else None)))
            owners.append((mod.ID, p.name))
    return tasks, owners
