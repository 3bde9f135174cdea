"""The headline table at the top of the report, computed from the sections' own data (so each
headline figure is one of the section tables' numbers, restated)."""
from __future__ import annotations

from ..convergence import NATIVE, PLUGIN_ROUTE
from . import model as m


def _section(sections, sid):
    return next((s for s in sections if s["id"] == sid), None)


def _article_rows(s):
    rows = []
    data = s["data"]
    for r in data["results"]:
        if r["mesh"] == "bunny" and r["builder"] == "median" and r["traversal"] == "dirheur":
            for key, name in (("triangle_tests", "triangle"), ("box_tests", "box")):
                ours = r[f"{key}_per_ray"]
                ref = data["article"][key]["bunny"]["dirheur"]
                rows.append([f"Bunny, median builder, ray-direction heuristic: {name} tests per ray "
                             f"(article {ref:.2f}); ours / article", ours / ref, s["title"]])
    best = {}
    for r in data["results"]:  # fewest box tests per ray on the bunny, over all builders and traversals
        if r["mesh"] == "bunny" and (not best or r["box_tests_per_ray"] < best["box_tests_per_ray"]):
            best = r
    if best:
        rows.append([f"Bunny, fewest box tests per ray ({best['builder']}/{best['traversal']}); "
                     f"article's best {data['article']['box_tests']['bunny']['dirheur']:.2f}",
                     best["box_tests_per_ray"], s["title"]])
    return rows


def _throughput_rows(s):
    rows = []
    for mesh in dict.fromkeys(r["mesh"] for r in s["data"]["rows"]):
        ours = [r for r in s["data"]["rows"] if r["mesh"] == mesh and r["tracer"] == "bbh"
                and r.get("ratio_to_mitsuba") is not None]
        if ours:
            top = max(ours, key=lambda r: r["mrays_per_s"])
            rows.append([f"{mesh}: fastest BBH configuration ({top['config']}), Mrays/s over Mitsuba llvm's "
                         "on the same rays", top["ratio_to_mitsuba"], s["title"]])
    return rows


def _accuracy_rows(s):
    rows = []
    for r in s["data"].get("accuracy") or []:
        if r["ray_set"] == "edge" and r["kind"] != "reference" and r["mesh"] == "suzanne":
            rows.append([f"Suzanne, rays aimed at shared edges: hit mismatches against float64, % ({r['variant']})",
                         100 * r["hit_mismatch_rate"], s["title"]])
    return rows


def _convergence_rows(s):
    rows = []
    for c in s["data"].get("convergence") or []:
        top = max(p["spp"] for p in c["points"])
        at = {p["renderer"]: p for p in c["points"] if p["spp"] == top}
        native = at.get(NATIVE)
        for label, text in ((PLUGIN_ROUTE, "path over bbh shapes"), ("bbh_path accel=bbh", "bbh_path accel=bbh")):
            ours = at.get(label)
            if ours and native and native["seconds"] > 0:
                rows.append([f"{c['scene']}: render time at {top} spp, {text} over Mitsuba's path over its meshes",
                             ours["seconds"] / native["seconds"], s["title"]])
    return rows


def summary_table(sections) -> dict:
    rows = []
    for sid, fn in (("article", _article_rows), ("throughput", _throughput_rows), ("error", _accuracy_rows),
                    ("error", _convergence_rows)):
        s = _section(sections, sid)
        if s is not None and s["data"]:
            rows += fn(s)
    return m.table("summary", "Headline figures (each restated from the section named)",
                   [m.column("figure"), m.column("value", ".3g"), m.column("section")], rows)
