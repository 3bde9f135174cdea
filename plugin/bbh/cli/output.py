"""Output helpers for subcommands (JSON emission, plain-text tables): bbh.output's, re-exported."""
from __future__ import annotations

from ..output import emit_json, format_table

__all__ = ["emit_json", "format_table"]
