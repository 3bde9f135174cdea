"""Output helpers shared by the CLI and the experiments: JSON emission and plain-text tables."""
from __future__ import annotations

import json
import sys


def emit_json(obj, stream=None) -> None:
    stream = stream or sys.stdout  # looked up per call: tests swap sys.stdout
    json.dump(obj, stream, indent=2, default=float)
    stream.write("\n")


def format_table(headers: list[str], rows: list[list], title: str | None = None) -> str:
    cells = [[str(h) for h in headers]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    line = lambda r: "| " + " | ".join(c.rjust(w) if k else c.ljust(w) for k, (c, w) in enumerate(zip(r, widths))) + " |"
    out = [title, ""] if title else []
    out.append(line(cells[0]))
    out.append("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    out += [line(r) for r in cells[1:]]
    return "\n".join(out)
