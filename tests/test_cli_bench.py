"""`bbh bench`: the article's block, its tables and JSON, and clear errors."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from bbh.cli import main


def run_cli(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bbh.cli", *args], capture_output=True, text=True, timeout=300)


def test_single_bench_prints_the_article_block(capsys):
    assert main(["bench", "--mesh", "ico", "--rays", "20000"]) == 0
    out = capsys.readouterr().out
    for line in ("== Benchmark Finished ==", "Number of rays: 20'000", "Triangle hits:", "Triangle tests:",
                 "BBox tests:", "== Benchmark Reported ==", "Mrays/s"):
        assert line in out


def test_bench_json_matches_the_python_api(capsys):
    import bbh
    from bbh.bench import run_article_bench

    assert main(["bench", "--mesh", "suzanne", "--traversal", "cutoff", "--rays", "30000", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    v, f = bbh.named_mesh("suzanne")
    ref = run_article_bench(bbh.BBH(v, f), "suzanne", "cutoff", 30000, production=False)
    assert got["box_tests"] == ref.box_tests and got["triangle_tests"] == ref.triangle_tests
    assert got["production_mrays_per_s"] > 0


def test_table_json_has_every_cell(capsys):
    import bbh

    assert main(["bench", "--table", "--rays", "5000", "--builders", "median,sah", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    cells = {(r["mesh"], r["builder"], r["traversal"]) for r in got["results"]}
    assert len(cells) == 3 * 2 * len(bbh.TRAVERSALS)
    assert got["article"]["box_tests"]["bunny"]["dirheur"] == pytest.approx(57.93)


def test_table_text_shows_article_columns():
    r = run_cli("bench", "--table", "--rays", "3000")
    assert r.returncode == 0, r.stderr
    assert "Triangle tests per ray" in r.stdout and "BBox tests per ray" in r.stdout
    assert "136.43" in r.stdout and "Monkey" in r.stdout


def test_bad_arguments_give_clear_errors():
    r = run_cli("bench", "--rays", "0")
    assert r.returncode == 2 and "--rays must be at least 1" in r.stderr
    r = run_cli("bench", "--traversal", "nope")
    assert r.returncode == 2 and "invalid choice" in r.stderr
    r = run_cli("bench", "--table", "--builders", "median,kd")
    assert r.returncode == 2 and "unknown builder 'kd'" in r.stderr
