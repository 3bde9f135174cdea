"""run_suite: every case through every tracer, scored against the float64 reference."""
from __future__ import annotations

import time

import numpy as np

from bbh.core import TRAVERSALS, brute_force
from . import metrics
from .cases import CASES
from .tracers import ALL_TRACERS, OURS, brute_force_mismatches, make_tracer

DEFAULT_RAYS = 20_000
DEFAULT_SEED = 6


def _reference(part):
    try:
        return brute_force(part.vertices, part.faces, part.origins, part.directions, part.tmin, part.tmax,
                           precision="float64"), None
    except ValueError as e:  # e.g. NaN vertices: no reference, the part's expectation decides
        return None, str(e)


def _run_tracer(name, part, reference) -> tuple[dict, np.ndarray]:
    start = time.perf_counter()
    try:
        tracer = make_tracer(name, part.vertices, part.faces, builder=part.builders[0])
        hits = tracer.trace(part.origins, part.directions, part.tmin, part.tmax)
    except ValueError as e:  # a clear error: acceptable only where the part says so
        return {"rays": part.rays, "error": str(e), "clear_error": True}, np.zeros(0)
    except Exception as e:  # noqa: BLE001 - anything else is reported, not hidden
        return {"rays": part.rays, "error": f"{type(e).__name__}: {e}", "unclear_errors": 1}, np.zeros(0)
    result, errors = metrics.score(part, hits, reference)
    if name in OURS:
        # The row is the default traversal; every other one is scored too, so that a traversal
        # of its own (e.g. a wide tree's box test) cannot leak unseen.
        by_trav = {}
        for trav in TRAVERSALS:
            if trav != "dirheur":
                r, _ = metrics.score(part, tracer.trace(part.origins, part.directions, part.tmin, part.tmax,
                                                        traversal=trav), reference)
                by_trav[trav] = {k: r[k] for k in ("leaks", "false_hits") if k in r}
        result["other_traversals"] = by_trav
        if len(part.builders) > 1 or part.all_traversals:
            result.update(brute_force_mismatches(part, robust=name == "bbh-robust"))
    result["seconds"] = time.perf_counter() - start
    return result, errors


def _passes(case, agg: dict, errors: np.ndarray, part_results: list) -> bool:
    for res, part in part_results:
        if "error" in res and not (part.error_ok and res.get("clear_error")):
            return False
    if any(agg.get(k, 0) for k in case.must_be_zero + ("unclear_errors",)):
        return False
    for counts in agg.get("other_traversals", {}).values():  # ours: every traversal must pass
        if any(counts.get(k, 0) for k in case.must_be_zero):
            return False
    if case.t_p999_max is not None and len(errors) and np.quantile(errors, 0.999) > case.t_p999_max:
        return False
    return True


def run_suite(rays_per_case: int = DEFAULT_RAYS, cases=None, progress: bool = True, tracers=None,
              seed: int = DEFAULT_SEED) -> dict:
    """Runs the named cases (default: all) through the tracers (default: all) and returns a
    JSON-serialisable dict: per case its parts and per tracer the summed counts (scored parts
    only), t errors, and pass/fail against the case's criterion (see cases.CASES)."""
    from tqdm import tqdm

    names = list(CASES) if cases is None else list(cases)
    for n in names:
        if n not in CASES:
            raise ValueError(f"unknown case '{n}' (expected one of {', '.join(CASES)})")
    tracers = list(ALL_TRACERS) if tracers is None else list(tracers)
    for t in tracers:
        if t not in ALL_TRACERS:
            raise ValueError(f"unknown tracer '{t}' (expected one of {', '.join(ALL_TRACERS)})")
    if rays_per_case < 1:
        raise ValueError(f"rays_per_case must be at least 1, got {rays_per_case}")
    # Each case's rays are seeded by its place in CASES, so they do not depend on which other
    # cases run with it (the report runs one case per task).
    order = list(CASES)
    built = {n: CASES[n].build(rays_per_case, np.random.default_rng([seed, order.index(n)])) for n in names}
    total = sum(len(p) for p in built.values()) * (len(tracers) + 1)
    out = {"suite": "bbh stability", "rays_per_case": rays_per_case, "seed": seed, "tracers": tracers,
           "environment": _environment(tracers), "cases": []}
    with tqdm(total=total, desc="stability", unit="run", disable=not progress) as bar:
        for name in names:
            case = CASES[name]
            start = time.perf_counter()
            parts_out, per_tracer = [], {t: [] for t in tracers}
            for part in built[name]:
                bar.set_postfix_str(f"{name}/{part.name}")
                reference, ref_error = _reference(part)
                bar.update(1)
                entry = {"name": part.name, "rays": part.rays, "scored": part.scored, "info": part.info,
                         "reference": ({"hits": int(reference.hit.sum())} if reference is not None
                                       else {"error": ref_error}), "tracers": {}}
                for t in tracers:
                    res, errs = _run_tracer(t, part, reference)
                    entry["tracers"][t] = dict(res, **metrics.t_error_summary(errs))
                    per_tracer[t].append((part, res, errs))
                    bar.update(1)
                parts_out.append(entry)
            summary = {t: _summarise(case, rows) for t, rows in per_tracer.items()}
            out["cases"].append({"name": name, "title": case.title, "criterion": case.criterion,
                                 "seconds": time.perf_counter() - start, "parts": parts_out, "tracers": summary})
    out["summary"] = suite_summary(out["cases"], tracers)
    return out


def suite_summary(cases: list, tracers: list) -> dict:
    """Per tracer: how many of the cases passed."""
    return {t: {"passed": sum(bool(c["tracers"][t]["pass"]) for c in cases), "cases": len(cases)} for t in tracers}


def merge_results(parts: list) -> dict:
    """One suite result from results of disjoint sets of cases (run_suite calls), in CASES order."""
    if not parts:
        raise ValueError("no stability results to merge")
    out = {k: v for k, v in parts[0].items() if k not in ("cases", "summary")}
    order = list(CASES)
    out["cases"] = sorted((c for p in parts for c in p["cases"]), key=lambda c: order.index(c["name"]))
    out["summary"] = suite_summary(out["cases"], out["tracers"])
    return out


def _summarise(case, rows) -> dict:
    scored = [(p, r, e) for p, r, e in rows if p.scored]
    agg: dict = {}
    for _, r, _ in scored:
        agg = metrics.merge(agg, {k: v for k, v in r.items() if k != "configs"})
    errors = np.concatenate([e for _, _, e in scored]) if scored else np.zeros(0)
    agg.update(metrics.t_error_summary(errors))
    agg["errors"] = [f"{p.name}: {r['error']}" for p, r, _ in rows if "error" in r]
    unscored = [(p, r) for p, r, _ in rows if not p.scored]
    if unscored:
        u: dict = {}
        for _, r in unscored:
            u = metrics.merge(u, r)
        agg["unscored"] = u
    other: dict = {}
    for _, r, _ in scored:
        for trav, counts in r.get("other_traversals", {}).items():
            other[trav] = metrics.merge(other.get(trav, {}), counts)
    agg.pop("other_traversals", None)
    if other:
        agg["other_traversals"] = other
    depths = {}
    for p, r, _ in rows:
        for k, v in r.get("depths", {}).items():
            depths[f"{p.name}/{k}"] = v
    if depths:
        agg["depths"] = depths
    agg.pop("seconds", None)
    agg["pass"] = _passes(case, agg, errors, [(r, p) for p, r, _ in scored])
    return agg


def _environment(tracers) -> dict:
    env = {}
    try:
        import mitsuba
        import drjit

        env["mitsuba"], env["drjit"] = mitsuba.__version__, drjit.__version__
    except Exception:  # noqa: BLE001
        pass
    try:
        from importlib.metadata import version

        env["embreex"] = version("embreex")
    except Exception:  # noqa: BLE001
        pass
    return env
