"""Section 6: stability. The `bbh stability` suite (stiff and extreme cases against the float64
reference), shown as the suite formats it (`bbh.comparisons.stability.format_markdown`), its tables parsed
into the report's table blocks so HTML, Markdown and results.json hold the same cells."""
from __future__ import annotations

import sys

from .. import model as m

ID, TITLE = "stability", "6. Stability"


def split_markdown(md: str) -> list[tuple[str, object]]:
    """('text', paragraph) and ('table', (headers, rows)) parts of a Markdown string with pipe tables."""
    parts, para, lines = [], [], md.splitlines()
    i = 0

    def cells(line):
        return [c.strip() for c in line.strip().strip("|").split("|")]

    def flush():
        if para:
            parts.append(("text", " ".join(para).strip()))
            para.clear()

    while i < len(lines):
        line = lines[i]
        is_sep = lambda s: set(s.replace("|", "").replace(":", "").strip()) <= {"-"} and "-" in s
        if line.strip().startswith("|") and i + 1 < len(lines) and is_sep(lines[i + 1]):
            flush()
            headers, rows = cells(line), []
            i += 2
            while i < len(lines) and lines[i].strip().startswith("|"):
                rows.append(cells(lines[i]))
                i += 1
            parts.append(("table", (headers, rows)))
            continue
        if line.strip().startswith(("- ", "* ")):  # a list item: a paragraph of its own
            flush()
            parts.append(("text", line.strip()[2:].strip()))
        elif line.strip():
            para.append(line.strip().lstrip("#").strip())
        else:
            flush()
        i += 1
    flush()
    return parts


def pieces(ctx) -> list:
    """One piece per case of the suite."""
    from ...stability.cases import CASES
    from ...stability.runner import run_suite

    from ..pieces import Piece

    return [Piece(name, run_suite, {"rays_per_case": ctx.sizes.stability_rays, "cases": [name], "progress": False})
            for name in CASES]


def run(ctx) -> dict:
    from ..pieces import run_section

    return run_section(sys.modules[__name__], ctx)


def assemble(ctx, piece_results) -> dict:
    from ...stability import format_markdown
    from ...stability.runner import merge_results

    from ..pieces import failures, hosts, ok

    rays = ctx.sizes.stability_rays
    blocks = [m.command(f"bbh stability --json  (here with {rays:,} rays per case)")]
    blocks += [m.error(f"stability case {k}: {v}") for k, v in failures(piece_results).items()]
    done = ok(piece_results)
    if not done:
        return m.section(ID, TITLE, blocks)
    results = merge_results(list(done.values()))
    parts = split_markdown(format_markdown(results))
    n_tables = sum(kind == "table" for kind, _ in parts)
    k = 0
    for kind, part in parts:
        if kind == "text":
            blocks.append(m.text(part))
            continue
        headers, rows = part
        rows = [r + [None] * (len(headers) - len(r)) if len(r) < len(headers) else r[:len(headers)] for r in rows]
        k += 1
        title = "Stability suite: one row per case and tracer" + (f" ({k} of {n_tables})" if n_tables > 1 else "")
        blocks.append(m.table(f"stability-{k}", title, [m.column(h) for h in headers], rows))
    return m.section(ID, TITLE, blocks, {"rays_per_case": rays, "results": results, "hosts": hosts(piece_results)})
