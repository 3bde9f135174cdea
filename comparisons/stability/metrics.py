"""Scoring one tracer's hits on one part against the part's expectation and the float64 reference.

leaks       rays that must hit (expect "hit"/True, or the float64 reference hits) but miss
false_hits  rays that must miss (expect "miss"/False, or the reference misses) but hit
self_hits   hits on the ray's own starting triangle or nearer than part.self_hit_t (case 8)
nan         rays with NaN in t, u or v (on hits), or a NaN t on a miss
t errors    |t - t_ref| / t_ref over rays both hit (t_ref > 0)
"""
from __future__ import annotations

import numpy as np

def expected_hits(part, reference) -> np.ndarray | None:
    """Per-ray 'must hit' flags, or None where only the reference could say and is missing."""
    e = part.expect
    if isinstance(e, np.ndarray):
        return e.astype(bool)
    if e == "hit":
        return np.ones(part.rays, bool)
    if e == "miss":
        return np.zeros(part.rays, bool)
    return None if reference is None else reference.hit


def relative_t_errors(hits, reference) -> np.ndarray:
    if reference is None:
        return np.zeros(0)
    both = hits.hit & reference.hit & (reference.t > 0)
    tr = np.asarray(reference.t, np.float64)[both]
    return np.abs(np.asarray(hits.t, np.float64)[both] - tr) / tr


def score(part, hits, reference) -> tuple[dict, np.ndarray]:
    """Counts for one part and tracer, and its relative t errors (kept for percentiles)."""
    must = expected_hits(part, reference)
    hit = hits.hit
    with np.errstate(invalid="ignore"):
        nan = (hit & (np.isnan(hits.t) | np.isnan(hits.u) | np.isnan(hits.v))) | np.isnan(hits.t)
    out = {"rays": part.rays, "hits": int(hit.sum()), "nan": int(nan.sum())}
    if must is not None:
        out["leaks"] = int((must & ~hit).sum())
        out["false_hits"] = int((~must & hit).sum())
    if part.source_prim is not None:
        out["self_hits"] = int((hit & ((hits.prim == part.source_prim) | (hits.t < part.self_hit_t))).sum())
    if reference is not None:
        out["reference_disagreements"] = int((hit != reference.hit).sum())
    return out, relative_t_errors(hits, reference)


def t_error_summary(errors: np.ndarray) -> dict:
    if len(errors) == 0:
        return {"t_rel_max": None, "t_rel_p999": None}
    return {"t_rel_max": float(errors.max()), "t_rel_p999": float(np.quantile(errors, 0.999))}


def merge(a: dict, b: dict) -> dict:
    """Sums the counts of two part results (a key missing on both sides stays missing)."""
    out = dict(a)
    for k, v in b.items():
        if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
            out[k] = out.get(k, 0) + int(v)
    return out
