"""The report's data model: sections made of blocks (text, command, table, figure, unavailable, error),
all plain JSON. Tables keep raw values plus a format spec per column, and the HTML and Markdown
are rendered from exactly these, so a table can be parsed back and checked against results.json.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

MISSING_CELL = "-"   # how a None cell is written


def format_cell(value, fmt: str) -> str:
    """One table cell: None -> '-', bools -> yes/no, strings as they are, numbers with
    Python's format spec `fmt` (e.g. '.2f', '.3g', ',d')."""
    if value is None:
        return MISSING_CELL
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, str) or fmt == "s":
        return str(value)
    return format(value, fmt)


def column(label: str, fmt: str = "s") -> dict:
    return {"label": label, "format": fmt}


def table(table_id: str, title: str, columns: list[dict], rows: list[list], note: str | None = None) -> dict:
    for r in rows:
        if len(r) != len(columns):
            raise ValueError(f"table {table_id}: a row has {len(r)} cells for {len(columns)} columns")
    return {"type": "table", "id": table_id, "title": title, "columns": columns,
            "rows": [[jsonable(c) for c in r] for r in rows], "note": note}


def text(s: str) -> dict:
    return {"type": "text", "text": s}


def command(s: str) -> dict:
    return {"type": "command", "text": s}


def subheading(s: str) -> dict:
    return {"type": "subheading", "text": s}


def figure(file: str, caption: str) -> dict:
    """file: path relative to the report folder (figures/...)."""
    return {"type": "figure", "file": file, "caption": caption}


def unavailable(reason: str) -> dict:
    return {"type": "unavailable", "text": f"not available: {reason}"}


def error(reason: str) -> dict:
    """A part of a section that failed (not an optional dependency missing): `bbh report` then
    writes the rest of the report and exits non-zero."""
    return {"type": "error", "text": f"failed: {reason}"}


def section(section_id: str, title: str, blocks: list[dict], data=None) -> dict:
    kinds = {b["type"] for b in blocks}
    content = kinds & {"table", "figure"}
    status = ("failed" if "error" in kinds else "unavailable" if not content
              else "partial" if "unavailable" in kinds else "ok")
    return {"id": section_id, "title": title, "status": status, "blocks": blocks, "data": jsonable(data)}


def jsonable(obj):
    """Plain JSON: NumPy scalars and arrays to Python, paths to strings, NaN/inf to None
    (browsers and strict parsers reject them)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, Path):
        return str(obj)
    if obj is None or isinstance(obj, str):
        return obj
    if hasattr(obj, "to_dict"):
        return jsonable(obj.to_dict())
    return str(obj)
