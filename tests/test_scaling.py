"""`bbh bench --scaling`: generated icospheres and the scaling table against Mitsuba."""
from __future__ import annotations

import json

import numpy as np

import bbh
from bbh.cli import main
from comparisons.throughput import icosphere


def test_icosphere_is_a_closed_unit_sphere_with_four_times_the_triangles():
    for level in range(4):
        v, f = icosphere(level)
        assert len(f) == 20 * 4 ** level
        np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, rtol=1e-6)
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        _, counts = np.unique(edges, axis=0, return_counts=True)
        assert np.all(counts == 2), "every edge is shared by exactly two triangles"
        assert len(np.unique(f)) == len(v)  # no unused vertex


def test_rays_from_outside_hit_every_icosphere_and_agree_with_brute_force():
    v, f = icosphere(3)
    o, d = bbh.article_rays(v, 5000, seed=2)
    bvh = bbh.BBH(v, f, builder="sah")
    h = bvh.trace(o, d, traversal="wide8")
    ref = bbh.brute_force(v, f, o, d)
    np.testing.assert_array_equal(h.hit, ref.hit)
    np.testing.assert_allclose(h.t[h.hit], ref.t[h.hit], rtol=1e-6)


def test_scaling_json_has_a_row_per_mesh(capsys):
    assert main(["bench", "--scaling", "--rays", "3000", "--repeats", "1", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    rows = got["rows"]
    assert [r["triangles"] for r in rows] == [20 * 4 ** k for k in (3, 4, 5, 6, 7)]
    for r in rows:
        assert r["build_ms"] > 0 and r["mrays_per_s"] > 0 and r["mitsuba_mrays_per_s"] > 0
        assert 0 < r["layout_bytes_per_triangle"] < r["bytes_per_triangle"]
        assert r["agreement"] > 0.999  # same triangle as Mitsuba for (almost) every ray


def test_scaling_runs_outside_the_checkout(tmp_path):
    """The installed CLI finds its experiments as bbh.comparisons from any folder (a run from
    the checkout root would also find a top-level `comparisons` and hide a wrong import)."""
    import subprocess
    import sys

    code = ("import sys; from bbh.cli import main; "
            "sys.exit(main(['bench', '--scaling', '--rays', '2000', '--repeats', '1', '--json']))")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert '"triangles"' in out.stdout
