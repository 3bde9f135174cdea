"""What `bbh validate` writes into its output folder: summary.json (settings, every row, the
skipped fragments, totals per host), table.md, index.html (the table, thumbnails of every
render and the reference, error images of failures) and images/*.png.

Rows arrive in the corpus's fixed order, whatever order the tasks finished in, so two runs over
the same corpus have the same tables (timings and hosts aside).
"""
from __future__ import annotations

import html
import json
import re
from pathlib import Path

from bbh.output import format_table

from .scene_check import ERROR, FAIL, PASS, REFERENCE, SKIPPED, UNTESTED

MARKER = ".bbh-validate"
IMAGE_DIR = "images"
SUMMARY = "summary.json"
TABLE_HEADERS = ["scene", "integrator", "meshes wrapped", "native", "bbh", "native s", "bbh s", "bbh/native"]
IMAGE_ORDER = ("reference", "native", "bbh", "native_error", "bbh_error")
IMAGE_LABELS = {"reference": "reference", "native": "Mitsuba's meshes", "bbh": "bbh shapes",
                "native_error": "native: failing pixels", "bbh_error": "bbh: failing pixels"}


def slug(row: dict) -> str:
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", row["scene"].rsplit(".xml", 1)[0])
    return f"{name}__{row['integrator'] or 'own'}"


def _fmt(x, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def table_rows(rows: list[dict]) -> list[list]:
    return [[r["scene"], r["integrator"] or "-", _fmt(r["meshes_wrapped"], "d"), r["native"]["verdict"],
             r["bbh"]["verdict"], _fmt(r["native"].get("seconds"), ".2f"), _fmt(r["bbh"].get("seconds"), ".2f"),
             _fmt(r["ratio"], ".2f")] for r in rows]


def totals(rows: list[dict]) -> dict:
    """Per host: seconds of the rows where both renders ran there, and their ratio (a ratio
    never pairs timings from two hosts)."""
    out: dict = {}
    for r in rows:
        n, b = r["native"].get("seconds"), r["bbh"].get("seconds")
        if n is None or b is None:
            continue
        t = out.setdefault(r["host"], {"scenes": 0, "native_seconds": 0.0, "bbh_seconds": 0.0})
        t["scenes"] += 1
        t["native_seconds"] += n
        t["bbh_seconds"] += b
    for t in out.values():
        t["ratio"] = t["bbh_seconds"] / t["native_seconds"] if t["native_seconds"] > 0 else None
    return out


def counts(rows: list[dict]) -> dict:
    out = {}
    for side in ("native", "bbh"):
        out[side] = {v: sum(r[side]["verdict"] == v for r in rows)
                     for v in (PASS, FAIL, ERROR, REFERENCE, UNTESTED, SKIPPED)}
    out["worse"] = sum(bool(r["worse"]) for r in rows)
    return out


def write_images(out: Path, row: dict) -> dict:
    """Writes the row's PNGs; returns {kind: relative path}."""
    folder = out / IMAGE_DIR
    folder.mkdir(parents=True, exist_ok=True)
    files = {}
    for kind, data in row.get("images", {}).items():
        rel = f"{IMAGE_DIR}/{slug(row)}_{kind}.png"
        (out / rel).write_bytes(data)
        files[kind] = rel
    return files


def public_row(row: dict, files: dict) -> dict:
    """The row as summary.json keeps it: pictures as file names, not bytes."""
    return {**{k: v for k, v in row.items() if k != "images"}, "images": files}


def summary(rows: list[dict], skipped: list, settings: dict, meta: dict, complete: bool, engine: dict,
            planned: int) -> dict:
    return {"meta": meta, "settings": settings, "engine": engine, "complete": complete,
            "planned": planned, "done": len(rows), "counts": counts(rows), "totals": totals(rows),
            "rows": rows, "skipped": skipped}


def _jsonable(obj):
    import math

    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if hasattr(obj, "item"):  # NumPy scalars
        return _jsonable(obj.item())
    return obj


def write_summary(out: Path, data: dict) -> None:
    """summary.json, replaced atomically (an interrupted run leaves the previous valid file)."""
    tmp = out / (SUMMARY + ".tmp")
    tmp.write_text(json.dumps(_jsonable(data), indent=1, allow_nan=False))
    tmp.replace(out / SUMMARY)


def text_table(rows: list[dict], title: str | None = None) -> str:
    return format_table(TABLE_HEADERS, table_rows(rows), title)


def write_page(out: Path, data: dict) -> None:
    e = html.escape
    rows = data["rows"]
    head = "".join(f"<th>{e(h)}</th>" for h in TABLE_HEADERS)
    body = []
    for r, cells in zip(rows, table_rows(rows)):
        cls = ' class="worse"' if r["worse"] else ""
        body.append(f"<tr{cls}>" + "".join(f'<td><a href="#{e(slug(r))}">{e(c)}</a></td>' if k == 0
                                           else f'<td class="v-{e(str(c))}">{e(str(c))}</td>'
                                           for k, c in enumerate(cells)) + "</tr>")
    details = []
    for r in rows:
        pics = "".join(f'<figure><a href="{e(r["images"][k])}"><img src="{e(r["images"][k])}" '
                       f'alt="{e(IMAGE_LABELS[k])}"></a><figcaption>{e(IMAGE_LABELS[k])}</figcaption></figure>'
                       for k in IMAGE_ORDER if k in r["images"])
        notes = []
        for side in ("native", "bbh"):
            s = r[side]
            why = s.get("error") or s.get("reason")
            if why:
                notes.append(f"<p class=\"why\">{side}: {e(why)}</p>")
            st = s.get("stats")
            if st and "passing_fraction" in st:
                notes.append(f"<p>{side}: {100 * st['passing_fraction']:.3f} % of pixels pass (need "
                             f"{100 * st['required_pixels'] / st['pixels']:.2f} %), min p {st['p_min']:.3g}, "
                             f"alpha {st['alpha']:.3g}</p>")
            elif st:
                for k, v in st.items():
                    notes.append(f"<p>{side} vs native ({e(k)}): {'pass' if v['passed'] else 'FAIL'}</p>")
        details.append(f'<section id="{e(slug(r))}"><h3>{e(r["scene"])} ({e(r["integrator"] or "own")}): '
                       f'native {e(r["native"]["verdict"])}, bbh {e(r["bbh"]["verdict"])}</h3>'
                       f'<p>{e(r["layout"] or "-")}, {r["spp"] or "-"} spp, host {e(r["host"])}</p>'
                       + "".join(notes) + f'<div class="pics">{pics}</div></section>')
    skipped = "".join(f"<li>{e(s['file'])}: {e(s['reason'])}</li>" for s in data["skipped"])
    tot = "".join(f"<li>{e(h)}: {t['scenes']} scenes, native {t['native_seconds']:.1f} s, bbh "
                  f"{t['bbh_seconds']:.1f} s, bbh/native {_fmt(t['ratio'], '.2f')}</li>"
                  for h, t in data["totals"].items())
    state = "complete" if data["complete"] else f"partial: {data['done']} of {data['planned']} rows"
    page = f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>bbh validate</title><style>
body{{font-family:sans-serif;margin:1.5em}} table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:2px 6px;font-size:13px}} tr.worse{{background:#fdd}}
.v-fail,.v-error{{color:#b00;font-weight:bold}} .v-pass{{color:#070}}
.pics{{display:flex;gap:8px;flex-wrap:wrap}} figure{{margin:0}} img{{width:160px;image-rendering:pixelated}}
figcaption{{font-size:12px}} .why{{color:#b00;font-family:monospace;font-size:12px}}
</style></head><body>
<h1>bbh validate</h1>
<p>{e(state)}; variant {e(str(data['settings'].get('variant')))}; command: <code>{e(str(data['meta'].get('command', '')))}</code></p>
<ul>{tot}</ul>
<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>
<h2>Scenes</h2>{''.join(details)}
<h2>Skipped files</h2><ul>{skipped or '<li>none</li>'}</ul>
</body></html>
"""
    (out / "index.html").write_text(page)


def write_all(out: Path, data: dict) -> list[str]:
    """summary.json, table.md and index.html; returns the files written (relative)."""
    write_summary(out, data)
    (out / "table.md").write_text(text_table(data["rows"]) + "\n")
    write_page(out, data)
    return [SUMMARY, "table.md", "index.html"] + [f for r in data["rows"] for f in r["images"].values()]
