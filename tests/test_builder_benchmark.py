"""The builder benchmark: sah against sbvh on the same rays, hits compared, Mitsuba's build beside."""
from __future__ import annotations

import json

import pytest

from bbh.comparisons import builder_benchmark


def test_rows_compare_the_builders_on_every_mesh(capsys):
    out = builder_benchmark.run(meshes=("ico", "bunny_slivers"), rays=3000, repeats=1)
    rows = {(r["mesh"], r["builder"]): r for r in out["rows"]}
    assert set(rows) == {(m, b) for m in ("ico", "bunny_slivers") for b in builder_benchmark.BUILDERS}
    for r in rows.values():
        assert r["build_ms"] > 0 and r["mitsuba_build_ms"] > 0 and r["mrays_s"] > 0
        assert r["refs_per_tri"] >= 1.0
    assert rows[("ico", "sah")]["time_ratio"] == 1.0
    sah, sbvh = rows[("bunny_slivers", "sah")], rows[("bunny_slivers", "sbvh")]
    assert sah["refs_per_tri"] == 1.0 and 1.0 < sbvh["refs_per_tri"] <= 1.3
    assert sbvh["box_tests"] < sah["box_tests"]
    # A refit in place keeps either tree's cost: the split parts are clipped to their regions again.
    assert sah["refit_cost_ratio"] == pytest.approx(1.0, abs=1e-6)
    assert sbvh["refit_cost_ratio"] == pytest.approx(1.0, abs=0.01)
    builder_benchmark.main(["--meshes", "ico", "--rays", "2000", "--repeats", "1", "--no-mitsuba", "--json"])
    printed = json.loads(capsys.readouterr().out)
    assert [r["builder"] for r in printed["rows"]] == list(builder_benchmark.BUILDERS)
    assert all(r["mitsuba_build_ms"] is None for r in printed["rows"])


@pytest.mark.parametrize("args", [["--meshes", "teapot"], ["--rays", "0"], ["--repeats", "0"]])
def test_bad_arguments_are_refused(args):
    with pytest.raises(SystemExit):
        builder_benchmark.main(args)
