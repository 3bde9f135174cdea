"""bbh.comparisons.stability: numerical stability cases run through ours (fast, robust), Mitsuba llvm
(Embree fast, robust) and embreex, scored against the float64 brute-force reference.

run_suite(...) -> dict (what `bbh stability --json` prints); format_markdown(results) -> str.
"""
from .cases import CASES, Case, Part
from .runner import DEFAULT_RAYS, run_suite
from .tables import format_human, format_markdown
from .tracers import ALL_TRACERS

__all__ = ["CASES", "Case", "Part", "DEFAULT_RAYS", "run_suite", "format_human", "format_markdown", "ALL_TRACERS"]
