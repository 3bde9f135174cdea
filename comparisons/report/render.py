"""results.json -> index.html (self-contained: figures inlined as base64) and README.md (figures
beside it). Both are rendered from the same blocks with the same cell formatter, so their tables
hold exactly the numbers of results.json, formatted as each column states."""
from __future__ import annotations

import base64
import html
from pathlib import Path
from string import Template

from .model import format_cell

TEMPLATE = Path(__file__).with_name("template.html")
TITLE = "mitsuba-bbh comparison report"


def _header_items(meta: dict) -> list[tuple[str, str]]:
    mach = meta["machine"]
    pk = meta["packages"]
    git = meta.get("git") or {}
    mem = f", {mach['memory_gib']} GiB memory" if mach.get("memory_gib") else ""
    rev = git.get("commit", "unknown") + (" (with uncommitted changes)" if git.get("uncommitted_changes") else "")
    return [("Date", meta["date"]),
            ("Machine", f"{mach['cpu']}, {mach['cores']} cores ({mach['cores_usable']} usable){mem}; {mach['os']}"),
            ("Packages", ", ".join(f"{k} {v}" for k, v in pk.items() if v) + "; not installed: "
             + (", ".join(k for k, v in pk.items() if not v) or "none")),
            ("Source", f"commit {rev}"),
            ("Mode", f"{meta['mode']} (command: {meta['command']})")]


def _is_numeric(fmt: str) -> bool:
    return fmt != "s"


# ---------------------------------------------------------------- HTML

def _html_table(b: dict) -> str:
    e = html.escape
    out = [f'<table id="tbl-{e(b["id"])}" data-table="{e(b["id"])}"><caption>{e(b["title"])}</caption>',
           "<thead><tr>" + "".join(f"<th>{e(c['label'])}</th>" for c in b["columns"]) + "</tr></thead><tbody>"]
    for row in b["rows"]:
        tds = []
        for c, v in zip(b["columns"], row):
            cls = ' class="num"' if _is_numeric(c["format"]) else ""
            tds.append(f"<td{cls}>{e(format_cell(v, c['format']))}</td>")
        out.append("<tr>" + "".join(tds) + "</tr>")
    out.append("</tbody></table>")
    if b.get("note"):
        out.append(f'<p class="note">{e(b["note"])}</p>')
    return "\n".join(out)


def _html_block(b: dict, out_dir: Path) -> str:
    e = html.escape
    kind = b["type"]
    if kind == "text":
        return f"<p>{e(b['text'])}</p>"
    if kind == "command":
        return f'<pre class="command">$ {e(b["text"])}</pre>'
    if kind == "subheading":
        return f"<h3>{e(b['text'])}</h3>"
    if kind in ("unavailable", "error"):
        return f'<p class="{kind}">{e(b["text"])}</p>'
    if kind == "table":
        return _html_table(b)
    if kind == "figure":
        data = base64.b64encode((out_dir / b["file"]).read_bytes()).decode("ascii")
        return (f'<figure data-file="{e(b["file"])}"><img alt="{e(b["caption"])}" src="data:image/png;base64,{data}">'
                f'<figcaption>{e(b["caption"])} (<a href="{e(b["file"])}">{e(b["file"])}</a>)</figcaption></figure>')
    raise ValueError(f"unknown block type '{kind}'")


def render_html(results: dict, out_dir: Path) -> str:
    e = html.escape
    header = '<dl class="meta">' + "".join(f"<dt>{e(k)}</dt><dd>{e(v)}</dd>"
                                           for k, v in _header_items(results["meta"])) + "</dl>"
    toc = "<ol>" + "".join(f'<li><a href="#sec-{e(s["id"])}">{e(s["title"])}</a> '
                           f'<span class="status status-{e(s["status"])}">{e(s["status"])}</span></li>'
                           for s in results["sections"]) + "</ol>"
    body = ['<section id="sec-summary" data-section="summary"><h2>Summary</h2>',
            _html_table(results["summary"]), "</section>"]
    for s in results["sections"]:
        body.append(f'<section id="sec-{e(s["id"])}" data-section="{e(s["id"])}">')
        body.append(f'<h2>{e(s["title"])} <span class="status status-{e(s["status"])}">{e(s["status"])}</span></h2>')
        body += [_html_block(b, out_dir) for b in s["blocks"]]
        body.append("</section>")
    return Template(TEMPLATE.read_text()).substitute(title=e(TITLE), header=header, toc=toc, body="\n".join(body))


# ---------------------------------------------------------------- Markdown

def _md_cell(s: str) -> str:
    return s.replace("|", "\\|").replace("\n", " ")


def _md_table(b: dict) -> str:
    cols = b["columns"]
    out = [f"<!-- table: {b['id']} -->", f"**{b['title']}**", "",
           "| " + " | ".join(_md_cell(c["label"]) for c in cols) + " |",
           "|" + "|".join("---:" if _is_numeric(c["format"]) else ":---" for c in cols) + "|"]
    for row in b["rows"]:
        out.append("| " + " | ".join(_md_cell(format_cell(v, c["format"])) for c, v in zip(cols, row)) + " |")
    if b.get("note"):
        out += ["", f"_{b['note']}_"]
    return "\n".join(out)


def _md_block(b: dict) -> str:
    kind = b["type"]
    if kind == "text":
        return b["text"]
    if kind == "command":
        return f"```\n$ {b['text']}\n```"
    if kind == "subheading":
        return f"### {b['text']}"
    if kind in ("unavailable", "error"):
        return f"> **{b['text']}**"
    if kind == "table":
        return _md_table(b)
    if kind == "figure":
        return f"![{b['caption']}]({b['file']})\n\n_{b['caption']}_"
    raise ValueError(f"unknown block type '{kind}'")


def render_markdown(results: dict) -> str:
    out = [f"# {TITLE}", ""]
    out += [f"- **{k}**: {v}" for k, v in _header_items(results["meta"])]
    out += ["", "Sections: " + "; ".join(f"[{s['title']}](#sec-{s['id']}) ({s['status']})"
                                         for s in results["sections"]), ""]
    out += ["## Summary", "", _md_table(results["summary"]), ""]
    for s in results["sections"]:
        out += [f'<a id="sec-{s["id"]}"></a>', "", f"## {s['title']}", ""]
        for b in s["blocks"]:
            out += [_md_block(b), ""]
    return "\n".join(out)
