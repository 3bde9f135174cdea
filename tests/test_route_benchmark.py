"""The route benchmark: Mitsuba's mesh, the bbh shape and the core on the same rays."""
from __future__ import annotations

import json

import pytest

from bbh.comparisons import route_benchmark


def test_rows_time_every_tracer_on_every_set(capsys):
    rows = route_benchmark.run(rays=3000, repeats=1, meshes=("ico",))
    assert [(r["rays"], r["query"]) for r in rows] == [
        (s, q) for s in ("article", "pixel samples", "shadows") for q in ("closest", "any hit")]
    for r in rows:
        assert r["count"] > 0
        assert all(r[f"{k}_ns_per_ray"] > 0 for k in route_benchmark.TRACERS)
        assert r["route_overhead_ns_per_ray"] == pytest.approx(r["bbh_shape_ns_per_ray"] - r["core_ns_per_ray"])
    route_benchmark.main(["--rays", "2000", "--repeats", "1", "--meshes", "ico", "--json"])
    assert len(json.loads(capsys.readouterr().out)) == 6


@pytest.mark.parametrize("args", [["--meshes", "teapot"], ["--rays", "0"], ["--repeats", "0"]])
def test_bad_arguments_are_refused(args):
    with pytest.raises(SystemExit):
        route_benchmark.main(args)
