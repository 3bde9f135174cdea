"""`bbh report --quick`: every section present with real content (a stated "not available" only
where an optional dependency is missing), every figure a non-blank PNG, every table cell equal
to results.json (parsed back from the HTML and the Markdown), the HTML renders in Chromium, and
a failing section makes `bbh report` exit non-zero."""
from __future__ import annotations

import base64
import html
import html.parser
import json
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bbh.comparisons.report.sections import SECTION_IDS
from bbh.comparisons.report.sections.throughput import _warp_status
from bbh.data import project_scenes

REPORT_TIMEOUT_S = 900


def _bbh(*args, timeout=REPORT_TIMEOUT_S):
    return subprocess.run([sys.executable, "-m", "bbh.cli", *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    proc = _bbh("report", "--quick", "--out", str(out), "--json")
    assert proc.returncode == 0, proc.stderr[-4000:]
    summary = json.loads(proc.stdout)
    results = json.loads((out / "results.json").read_text())
    return {"out": out, "summary": summary, "results": results, "html": (out / "index.html").read_text(),
            "md": (out / "README.md").read_text()}


def _section(results, sid):
    return next(s for s in results["sections"] if s["id"] == sid)


def _blocks(section, kind):
    return [b for b in section["blocks"] if b["type"] == kind]


# ------------------------------------------------------------------ structure

def test_every_section_is_present_in_json_html_and_markdown(report):
    results, page, md = report["results"], report["html"], report["md"]
    assert [s["id"] for s in results["sections"]] == SECTION_IDS
    for s in results["sections"]:
        assert f'<section id="sec-{s["id"]}"' in page
        assert f"## {s['title']}" in md
        assert s["status"] in ("ok", "partial", "unavailable")
        if s["status"] != "ok":
            reasons = [b["text"] for b in _blocks(s, "unavailable")]
            assert reasons and all(r.startswith("not available: ") for r in reasons), s["id"]
            for r in reasons:
                assert r in md and r in html.unescape(page)


def test_header_states_date_machine_and_versions(report):
    meta = report["results"]["meta"]
    assert re.match(r"\d{4}-\d\d-\d\d \d\d:\d\d UTC", meta["date"])
    assert meta["machine"]["cpu"] and meta["machine"]["cores"] >= 1
    for pkg in ("mitsuba", "drjit", "numpy", "embreex", "mitsuba-bbh"):
        assert meta["packages"][pkg], pkg
        assert f"{pkg} {meta['packages'][pkg]}" in report["md"]
    assert meta["machine"]["cpu"] in report["html"]


def test_sections_whose_producers_exist_have_real_content(report):
    import bbh

    results = report["results"]
    article = _section(results, "article")
    assert article["status"] == "ok" and len(_blocks(article, "figure")) == 1
    cells = {(r["mesh"], r["builder"], r["traversal"]) for r in article["data"]["results"]}
    assert cells == {(m, b, t) for m in ("bunny", "suzanne", "ico") for b in bbh.BUILDERS for t in bbh.TRAVERSALS}

    tp = _section(results, "throughput")
    tracers = {(r["mesh"], r["tracer"], r["config"]) for r in tp["data"]["rows"]}
    for mesh in ("bunny", "suzanne", "ico"):
        assert (mesh, "mitsuba-llvm", "") in tracers and (mesh, "embreex", "") in tracers
        assert {(mesh, "bbh", f"{b}/{t}") for b in bbh.BUILDERS for t in bbh.TRAVERSALS} <= tracers
        assert ((mesh, "warp-cpu", "") in tracers) == (_warp_status() is None)  # optional: pip install .[warp]
    assert _blocks(tp, "figure")

    error = _section(results, "error")
    variants = {r["variant"] for r in error["data"]["accuracy"]}
    assert {"bbh fast (float32)", "bbh robust (watertight)", "brute force float64 (reference)"} <= variants
    conv_figs = [b for b in _blocks(error, "figure") if "convergence_" in b["file"]]
    cost = _section(results, "cost")
    assert len(conv_figs) == 2, "image error curves on the Cornell box and the bunny scene"
    for c in error["data"]["convergence"]:
        assert {p["renderer"] for p in c["points"]} == {"path over bbh shapes (plugin)", "bbh_path accel=bbh",
                                                        "bbh_path accel=mitsuba", "Mitsuba path (native C++)"}
    assert cost["status"] == "ok" and len(_blocks(cost, "figure")) == 2
    assert {r["traversal"] for r in cost["data"]} == set(bbh.TRAVERSALS)

    diffs = _section(results, "diffs")
    assert diffs["status"] == "ok"
    summary = next(b for b in _blocks(diffs, "table") if b["id"] == "diffs-summary")
    assert sorted(r[0] for r in summary["rows"]) == sorted(p.name for p in project_scenes())

    stability = _section(results, "stability")
    assert stability["status"] in ("ok", "partial") and _blocks(stability, "table")


# ------------------------------------------------------------------ figures

def _assert_nonblank_png(path: Path):
    from PIL import Image

    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", path
    a = np.asarray(Image.open(path).convert("RGB"), dtype=np.int16)
    assert a.shape[0] >= 16 and a.shape[1] >= 16, path
    colours = np.unique(a.reshape(-1, 3), axis=0)
    background = np.all(a == a[0, 0], axis=-1).mean()
    assert len(colours) >= 8 and background < 0.995, f"{path}: looks blank ({len(colours)} colours)"


def test_every_figure_is_a_nonblank_png_embedded_in_the_html(report):
    figures = [b for s in report["results"]["sections"] for b in _blocks(s, "figure")]
    assert figures
    for b in figures:
        path = report["out"] / b["file"]
        _assert_nonblank_png(path)
        assert f"data:image/png;base64,{base64.b64encode(path.read_bytes()).decode()}" in report["html"]
        assert f"]({b['file']})" in report["md"]
    assert sorted(p.name for p in (report["out"] / "figures").glob("*.png")) == \
        sorted(Path(b["file"]).name for b in figures)


# ------------------------------------------------------------------ tables

class _TableParser(html.parser.HTMLParser):
    """Rows of cell texts of every <table data-table=ID> in a page."""

    def __init__(self):
        super().__init__()
        self.tables, self._id, self._row, self._cell = {}, None, None, None

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "table":
            self._id = attrs.get("data-table")
            self.tables[self._id] = []
        elif tag == "tr" and self._id:
            self._row = []
        elif tag in ("td", "th") and self._row is not None:
            self._cell = ""

    def handle_data(self, data):
        if self._cell is not None:
            self._cell += data

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self._row.append(self._cell)
            self._cell = None
        elif tag == "tr" and self._row is not None:
            self.tables[self._id].append(self._row)
            self._row = None
        elif tag == "table":
            self._id = None


def _markdown_tables(md: str) -> dict:
    tables, lines = {}, md.splitlines()
    for i, line in enumerate(lines):
        m = re.fullmatch(r"<!-- table: (\S+) -->", line)
        if not m:
            continue
        j = i + 3  # marker, **title**, blank line, then the header row
        rows = []
        while j < len(lines) and lines[j].startswith("|"):
            if not re.fullmatch(r"\|(:?-+:?\|)+", lines[j]):
                cells = re.split(r"(?<!\\)\|", lines[j].strip()[1:-1])
                rows.append([c.strip().replace("\\|", "|") for c in cells])
            j += 1
        tables[m.group(1)] = rows
    return tables


def _tolerance(value: float, fmt: str) -> float:
    """Half a unit in the last place the format spec prints (written independently of format_cell)."""
    m = re.fullmatch(r",?(?:\.(\d+))?([fegd])", fmt)
    assert m, f"unexpected format spec {fmt!r}"
    digits, kind = int(m.group(1) or 0), m.group(2)
    if kind == "d":
        return 0.0
    if kind == "f":
        return 0.5 * 10.0 ** -digits * (1 + 1e-9)
    if value == 0:
        return 0.0
    exp = math.floor(math.log10(abs(value)))
    last = exp - digits if kind == "e" else exp - max(digits, 1) + 1
    return 0.5 * 10.0 ** last * (1 + 1e-6)


def _check_cell(text: str, value, fmt: str, where: str):
    if value is None:
        assert text == "-", where
    elif isinstance(value, bool):
        assert text == ("yes" if value else "no"), where
    elif fmt == "s" or isinstance(value, str):
        assert text == str(value), where
    else:
        parsed = float(text.replace(",", ""))
        assert abs(parsed - value) <= _tolerance(value, fmt), f"{where}: {text} vs {value} ({fmt})"


def _json_tables(results):
    return [results["summary"]] + [b for s in results["sections"] for b in _blocks(s, "table")]


@pytest.mark.parametrize("source", ["html", "md"])
def test_every_table_cell_matches_results_json(report, source):
    if source == "html":
        parser = _TableParser()
        parser.feed(report["html"])
        rendered = parser.tables
    else:
        rendered = _markdown_tables(report["md"])
    tables = _json_tables(report["results"])
    assert tables and set(rendered) == {t["id"] for t in tables}
    for t in tables:
        rows = rendered[t["id"]]
        assert rows[0] == [c["label"] for c in t["columns"]], t["id"]
        assert len(rows) - 1 == len(t["rows"]), t["id"]
        for r, (texts, values) in enumerate(zip(rows[1:], t["rows"])):
            assert len(texts) == len(values), (t["id"], r)
            for c, (text, value, col) in enumerate(zip(texts, values, t["columns"])):
                _check_cell(text, value, col["format"], f"{source} {t['id']} row {r} col {col['label']}")


def test_tables_are_derived_from_the_raw_results(report):
    """The tables' numbers are the experiments' own: recompute them from the section data."""
    results = report["results"]
    article = _section(results, "article")
    raw = {(r["mesh"], r["builder"], r["traversal"]): r for r in article["data"]["results"]}
    labels = {"Bunny": "bunny", "Monkey": "suzanne", "Ico": "ico"}
    tri = next(b for b in _blocks(article, "table") if b["id"] == "article-triangle-tests")
    heads = [c["label"] for c in tri["columns"]]
    base = heads.index("Baseline")
    for row in tri["rows"]:
        r = raw[(labels[row[0]], row[1], "baseline")]
        assert row[base] == pytest.approx(r["triangle_tests"] / r["rays"], rel=1e-12)
        assert row[base + 1] == article["data"]["article"]["triangle_tests"][labels[row[0]]]["baseline"]
        assert row[base + 2] == pytest.approx(row[base] / row[base + 1], rel=1e-12)
    dirheur = heads.index("+Ray dir. heuristic")
    bunny_median = next(row for row in tri["rows"] if row[:2] == ["Bunny", "median"])
    headline = results["summary"]["rows"][0]
    assert "triangle tests per ray" in headline[0]
    assert headline[1] == pytest.approx(bunny_median[dirheur + 2], rel=1e-12)

    tp = _section(results, "throughput")
    rows = tp["data"]["rows"]
    table = next(b for b in _blocks(tp, "table") if b["id"] == "throughput-cpu")
    for raw_row, row in zip(rows, table["rows"]):
        mitsuba = next(r for r in rows if r["mesh"] == raw_row["mesh"] and r["tracer"] == "mitsuba-llvm")
        assert row[3] == pytest.approx(raw_row["rays"] / raw_row["seconds"] / 1e6, rel=1e-9)
        expected = 1.0 if raw_row["tracer"] == "mitsuba-llvm" else (
            row[3] / mitsuba["mrays_per_s"] if raw_row["tracer"] == "bbh" else None)
        assert row[4] == (pytest.approx(expected, rel=1e-9) if expected is not None else None)


def _printed_tolerance(text: str) -> float:
    """Half a unit in the last printed digit of a number written as text ('3.5e-07', '0.25')."""
    mantissa, _, exp = text.lower().partition("e")
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    return 0.5 * 10.0 ** (int(exp or 0) - decimals) * (1 + 1e-6)


# column of the stability table -> the suite's result field it shows
_STABILITY_FIELDS = {"rays": "rays", "leaks": "leaks", "false hits": "false_hits", "t err max": "t_rel_max",
                     "t err p99.9": "t_rel_p999"}


def test_stability_table_cells_are_the_suite_results(report):
    """Each cell of the stability tables is its own (case, tracer) result of the suite: counts
    exactly, t errors to the printed precision, pass/FAIL as the suite decided; one row per
    case and tracer, none missing."""
    section = _section(report["results"], "stability")
    cases = {c["name"]: c for c in section["data"]["results"]["cases"]}
    seen = []
    for t in _blocks(section, "table"):
        heads = [c["label"] for c in t["columns"]]
        for row in t["rows"]:
            cell = dict(zip(heads, row))
            name = cell["case"].split(" ", 1)[1]
            r = cases[name]["tracers"][cell["tracer"]]
            where = f"{name}/{cell['tracer']}"
            for label, key in _STABILITY_FIELDS.items():
                value, text = r.get(key), cell[label]
                if value is None:
                    assert text == "-", (where, label)
                elif isinstance(value, int):
                    assert text == str(value), (where, label, text, value)
                else:
                    assert abs(float(text) - value) <= _printed_tolerance(text), (where, label, text, value)
            assert cell["pass"] == ("pass" if r["pass"] else "FAIL"), where
            seen.append((name, cell["tracer"]))
    assert sorted(seen) == sorted((c, tr) for c in cases for tr in cases[c]["tracers"])


# ------------------------------------------------------------------ browser

def test_html_renders_in_headless_chromium(report, tmp_path):
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("chromium is not installed (CI installs Debian's chromium in .ci/run)")
    shot = tmp_path / "screenshot.png"
    proc = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                           f"--screenshot={shot}", "--window-size=1280,2400",
                           (report["out"] / "index.html").as_uri()],
                          capture_output=True, text=True, timeout=180)
    assert shot.is_file(), proc.stderr[-2000:]
    _assert_nonblank_png(shot)


# ------------------------------------------------------------------ GPU rows and bad input

def test_gpu_rows_are_shown_with_their_device(tmp_path):
    gpu = tmp_path / "gpu_check.json"
    gpu.write_text(json.dumps({"device": "Test GPU X", "throughput": [
        {"mesh": "bunny", "tracer": "bbh-cuda", "traversal": "dirheur", "rays": 1000, "mrays_per_s": 123.5,
         "ratio_to_optix": 0.75}]}))
    out = tmp_path / "rep"
    proc = _bbh("report", "--quick", "--sections", "throughput", "--gpu-json", str(gpu), "--out", str(out), "--json")
    assert proc.returncode == 0, proc.stderr[-4000:]
    results = json.loads((out / "results.json").read_text())
    table = next(b for b in _blocks(results["sections"][0], "table") if b["id"] == "throughput-gpu")
    assert table["rows"] == [["Test GPU X", "bunny", "bbh-cuda", "dirheur", 1000, 123.5, 0.75]]
    assert "Test GPU X" in (out / "index.html").read_text()


def test_gpu_check_layout_is_read(tmp_path):
    """The layout scripts/gpu_check.py writes: per-mesh throughput with an OptiX row."""
    from bbh.comparisons.report.gpu import load_gpu_rows

    gpu = tmp_path / "gpu_check.json"
    gpu.write_text(json.dumps({"available": True, "device": "Test GPU Y", "meshes": {"ico": {"throughput": {
        "rays": 10, "reps": 5, "optix_mrays": 200.0, "drjit_path_prim_mismatch": 0,
        "dirheur": {"mrays": 100.0, "ratio_to_optix": 0.5}}}}}))
    rows = load_gpu_rows(gpu)
    assert [(r["device"], r["mesh"], r["config"], r["mrays_per_s"], r["ratios"]) for r in rows] == [
        ("Test GPU Y", "ico", None, 200.0, {}), ("Test GPU Y", "ico", "dirheur", 100.0, {"ratio_to_optix": 0.5})]
    gpu.write_text(json.dumps({"available": False, "device": "no CUDA driver"}))
    with pytest.raises(ValueError, match="no usable GPU"):
        load_gpu_rows(gpu)


def test_gpu_json_without_a_device_is_refused(tmp_path):
    from bbh.comparisons.report.gpu import load_gpu_rows

    bad = tmp_path / "gpu.json"
    bad.write_text(json.dumps({"rows": [{"mesh": "bunny", "mrays_per_s": 1.0}]}))
    with pytest.raises(ValueError, match="names no device"):
        load_gpu_rows(bad)
    bad.write_text(json.dumps({"device": "X", "rows": []}))
    with pytest.raises(ValueError, match="no throughput rows"):
        load_gpu_rows(bad)
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_gpu_rows(bad)


def test_bad_arguments_give_clear_errors(tmp_path):
    proc = _bbh("report", "--quick", "--sections", "article,nonsense", "--out", str(tmp_path), timeout=120)
    assert proc.returncode == 2 and "unknown section(s) nonsense" in proc.stderr
    proc = _bbh("report", "--quick", "--gpu-json", str(tmp_path / "missing.json"), "--out", str(tmp_path),
                timeout=120)
    assert proc.returncode == 2 and "GPU check JSON not found" in proc.stderr
    assert not (tmp_path / "results.json").exists()


def test_markdown_tables_of_the_stability_suite_are_split_into_cells():
    from bbh.comparisons.report.sections.stability import split_markdown

    parts = split_markdown("# Title\nsome text\n\n| case | leaks |\n|---|--:|\n| edge | 0 |\n| quad | 12 |\n\nafter\n"
                           "- one\n- two")
    assert parts == [("text", "Title some text"), ("table", (["case", "leaks"], [["edge", "0"], ["quad", "12"]])),
                     ("text", "after"), ("text", "one"), ("text", "two")]


# ------------------------------------------------------------------ failures are errors

def test_a_failing_section_makes_bbh_report_exit_nonzero(tmp_path, monkeypatch, capsys):
    """A section that raises, and a render inside a section that fails, are reported as failed
    (written into the report) and `bbh report` exits 1 with the error; the other sections stay."""
    import bbh.mitsuba.render
    from bbh.cli import main
    from bbh.comparisons.stability import runner

    def broken_suite(*args, **kwargs):
        raise RuntimeError("forced stability failure")

    def broken_render(*args, **kwargs):
        raise RuntimeError("forced render failure")

    monkeypatch.setattr(runner, "run_suite", broken_suite)  # what each stability piece runs
    monkeypatch.setattr(bbh.mitsuba.render, "render_file", broken_render)
    out = tmp_path / "rep"
    code = main(["report", "--quick", "--sections", "cost,stability", "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 1
    assert "forced stability failure" in err and "forced render failure" in err
    results = json.loads((out / "results.json").read_text())
    status = {s["id"]: s["status"] for s in results["sections"]}
    assert status == {"cost": "failed", "stability": "failed"}
    assert {f["section"] for f in results["failed"]} == {"cost", "stability"}
    assert not results["unavailable"]
    assert "RuntimeError: forced stability failure" in (out / "README.md").read_text()
