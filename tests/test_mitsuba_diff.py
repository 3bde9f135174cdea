"""`diff_scene` passes on every project scene, and its checks can fail."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import bbh.mitsuba  # noqa: F401
import mitsuba as mi

from bbh.comparisons.hit_agreement import HitArrays, classify
from bbh.comparisons.image_stats import tile_welch_test
from bbh.comparisons.scene_diff import diff_scene

SCENES_DIR = Path(__file__).resolve().parents[1] / "scenes"
SCENES = sorted(p.stem for p in SCENES_DIR.glob("*.xml"))
mi.set_log_level(mi.LogLevel.Error)


@pytest.mark.parametrize("scene", SCENES)
def test_diff_passes(scene, tmp_path):
    s = diff_scene(SCENES_DIR / f"{scene}.xml", tmp_path, res=32, spp=8, replicates=3, random_rays=8192)
    json.dumps(s)  # JSON-serialisable
    assert s["passed"], json.dumps({k: s[k] for k in ("hits", "images")}, indent=1, default=float)
    for key in ("primary/mitsuba-llvm", "primary/embreex"):
        h = s["hits"][key]
        assert h["agreement_outside_edge_grazing"] >= 0.9999 and h["disagreements"]["neither"] == 0
        assert h["hit_miss_agreement"] > 0.999 and h["rays"] == 32 * 32
    assert all(Path(f).is_file() for f in s["figures"]) and len(s["figures"]) >= 4


def _hits(prim, t, u=None):
    n = len(prim)
    prim = np.asarray(prim)
    return HitArrays(np.where(prim >= 0, 0, -1), prim, np.asarray(t, float),
                     np.full(n, 0.3) if u is None else np.asarray(u, float), np.full(n, 0.3), np.full(n, 0.5),
                     prim >= 0)


def test_classify_flags_a_wrong_primitive_as_neither():
    ref = _hits([1, 2, 3, -1], [1.0, 2.0, 3.0, np.inf])
    bad = _hits([1, 5, 3, -1], [1.0, 2.5, 3.0, np.inf])
    s = classify(ref, bad)
    assert s["disagreements"]["neither"] == 1 and s["agreement_outside_edge_grazing"] == 0.75
    edge = _hits([1, 5, 3, -1], [1.0, 2.5, 3.0, np.inf], u=[0.3, 1e-6, 0.3, 0.3])
    assert classify(ref, edge)["disagreements"] == {"edge": 1, "grazing": 0, "coincident": 0, "neither": 0}


def test_welch_test_detects_a_small_bias_and_accepts_noise():
    rng = np.random.default_rng(0)
    truth = rng.uniform(0.2, 1.0, (32, 32, 3))
    reps = lambda k, scale: scale * truth + rng.normal(0, 0.05, (k, 32, 32, 3))
    assert tile_welch_test(reps(4, 1.0), reps(4, 1.0))["passed"]
    assert not tile_welch_test(reps(4, 1.0), reps(4, 1.03))["passed"]
