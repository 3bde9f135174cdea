"""The report's sections, one module each, in report order. Each has ID, TITLE and run(ctx) -> section."""
from . import article, cost, diffs, error, stability, throughput

SECTIONS = [article, throughput, error, cost, diffs, stability]
SECTION_IDS = [s.ID for s in SECTIONS]
