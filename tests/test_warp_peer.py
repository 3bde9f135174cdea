"""The NVIDIA Warp CPU peer (optional: skipped without warp-lang) finds the same hits as ours."""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest

import bbh
from helpers import mesh_arrays

pytestmark = pytest.mark.skipif(importlib.util.find_spec("warp") is None, reason="warp-lang is not installed")


def test_warp_peer_agrees_with_the_bbh():
    from comparisons.peers.warp_peer import WarpPeer

    v, f = mesh_arrays("suzanne")
    o, d = bbh.article_rays(v, 20_000, seed=4)
    got = WarpPeer(v, f).trace(o, d)
    ref = bbh.BBH(v, f, builder="sah").trace(o, d, traversal="wide8")
    np.testing.assert_array_equal(got.hit, ref.hit)
    same = ref.hit & (got.prim == ref.prim)
    assert same.sum() >= 0.999 * ref.hit.sum()
    np.testing.assert_allclose(got.t[same], ref.t[same], rtol=1e-4)
    # barycentrics converted to Embree's convention (p = (1-u-v) p0 + u p1 + v p2)
    np.testing.assert_allclose(got.u[same], ref.u[same], atol=1e-3)
    np.testing.assert_allclose(got.v[same], ref.v[same], atol=1e-3)


def test_throughput_lists_the_warp_row(capsys):
    import json

    from bbh.cli import main

    assert main(["bench", "--throughput", "--warp", "--meshes", "ico", "--builders", "sah", "--traversals", "wide8",
                 "--rays", "2000", "--repeats", "1", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["rows"]
    assert {r["tracer"] for r in rows} == {"mitsuba-llvm", "embreex", "warp-cpu", "bbh"}
