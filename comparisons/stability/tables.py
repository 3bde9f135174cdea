"""Human and Markdown tables of run_suite's results (one row per case and tracer)."""
from __future__ import annotations

HEADERS = ["case", "tracer", "rays", "leaks", "false hits", "t err max", "t err p99.9", "notes", "pass"]


def _num(x) -> str:
    return "-" if x is None else str(x)


def _err(x) -> str:
    return "-" if x is None else f"{x:.1e}"


def _notes(r: dict) -> str:
    notes = []
    if r.get("self_hits"):
        notes.append(f"self-hits {r['self_hits']}")
    u = r.get("unscored")
    if u and "self_hits" in u:
        notes.append(f"tmin=0: self-hits {u['self_hits']}/{u['rays']}")
    if r.get("nan"):
        notes.append(f"NaN {r['nan']}")
    if r.get("bf_mismatch"):
        notes.append(f"!= brute force {r['bf_mismatch']}")
    for trav, c in r.get("other_traversals", {}).items():
        if c.get("leaks", 0) != r.get("leaks", 0) or c.get("false_hits", 0) != r.get("false_hits", 0):
            notes.append(f"{trav}: leaks {c.get('leaks', 0)}, false {c.get('false_hits', 0)}")
    if "depths" in r:
        notes.append("depth " + "/".join(str(v) for v in r["depths"].values()))
    if r.get("errors"):
        notes.append("raised: " + "; ".join(e.split(":")[0] + ": " + e.split(":", 1)[1].strip()[:40]
                                            for e in r["errors"]))
    return ", ".join(notes) or "-"


def rows(results: dict) -> list[list[str]]:
    out = []
    for case in results["cases"]:
        label = case["title"].split(" ")[0] + " " + case["name"]
        for tracer, r in case["tracers"].items():
            out.append([label, tracer, _num(r.get("rays")), _num(r.get("leaks")), _num(r.get("false_hits")),
                        _err(r.get("t_rel_max")), _err(r.get("t_rel_p999")), _notes(r),
                        "pass" if r["pass"] else "FAIL"])
    return out


def criteria(results: dict) -> list[str]:
    return [f"{c['title']}: {c['criterion']}" for c in results["cases"]]


def format_markdown(results: dict) -> str:
    """The suite as a Markdown table (for README.md and the report), with each case's
    criterion listed under it and the command that reproduces it."""
    esc = lambda s: str(s).replace("|", "\\|")
    lines = ["| " + " | ".join(HEADERS) + " |", "|" + "|".join("---" for _ in HEADERS) + "|"]
    lines += ["| " + " | ".join(esc(c) for c in r) + " |" for r in rows(results)]
    lines.append("")
    lines.append(f"{results['rays_per_case']:,} rays per case (seed {results['seed']}); `bbh stability "
                 f"--rays {results['rays_per_case']}`. Leaks: rays that must hit but miss; false hits: rays that "
                 "must miss but hit (against the case's expectation or the float64 reference); t err: "
                 "|t - t_float64| / t_float64. Criteria:")
    lines.append("")
    lines += [f"- {c}" for c in criteria(results)]
    return "\n".join(lines)


def format_human(results: dict) -> str:
    from bbh.output import format_table

    title = (f"bbh stability: {results['rays_per_case']:,} rays per case, seed {results['seed']}, "
             f"against the float64 brute-force reference")
    out = [format_table(HEADERS, rows(results), title), "", "Criteria:"]
    out += [f"  {c}" for c in criteria(results)]
    out.append("")
    out.append("Passed: " + ", ".join(f"{t} {s['passed']}/{s['cases']}" for t, s in results["summary"].items()))
    return "\n".join(out)
