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
from .render import render_html, render_markdown
from .sections import SECTION_IDS, SECTIONS
from .settings import FULL, QUICK
from .summary import summary_table


REPORT_MARKER = ".bbh-report"


def build_report(out, quick: bool = False, sections=None, gpu_json=None, seed: int = 0, progress: bool = True,
                 argv: list[str] | None = None, force: bool = False) -> dict:
    """Runs the chosen sections (all by default) and writes the report into `out`; returns results.
    `out` must be new, empty, or a folder an earlier build_report marked as its own (the
    REPORT_MARKER file listing what it wrote); force=True writes into any folder."""
    from bbh.outdir import claim_output_dir, mark_output_dir, remove_stale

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
    from tqdm import tqdm

    done = []
    mods = [s for s in SECTIONS if s.ID in chosen]
    with tqdm(total=len(mods), desc="report", unit="section", disable=not progress) as bar:
        for mod in mods:
            bar.set_postfix_str(mod.ID)
            try:
                done.append(mod.run(ctx))
            except Exception as e:  # noqa: BLE001 - reported in the report and by the exit status
                done.append(m.section(mod.ID, mod.TITLE, [m.error(f"{type(e).__name__}: {e}")]))
            bar.update(1)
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
    mark_output_dir(out, REPORT_MARKER, "bbh report", written)
    return results
