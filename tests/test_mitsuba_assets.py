"""The generated scene assets match their generator; hits_to_drjit converts NumPy and passes Dr.Jit through."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

import bbh
import bbh.mitsuba  # noqa: F401
import drjit as dr
import mitsuba as mi

from bbh.mitsuba.convert import hits_to_drjit

ROOT = Path(__file__).resolve().parents[1]


def _generator():
    spec = importlib.util.spec_from_file_location("make_scene_assets", ROOT / "scripts" / "make_scene_assets.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_committed_assets_match_the_generator(tmp_path):
    gen = _generator()
    written = gen.write_assets(tmp_path)
    assert (tmp_path / "icosahedron.ply").read_text() == (ROOT / "scenes/assets/icosahedron.ply").read_text()
    ours = np.array(mi.Bitmap(str(tmp_path / "sky.exr")))
    committed = np.array(mi.Bitmap(str(ROOT / "scenes/assets/sky.exr")))
    assert len(written) == 2 and np.array_equal(ours, committed)
    v, f = bbh.load_mesh(ROOT / "scenes/assets/icosahedron.ply")
    assert len(f) == 20 and np.allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-6)


def test_hits_to_drjit_converts_numpy_and_passes_drjit_through():
    h = bbh.Hits(np.array([1.0, np.inf], np.float32), np.array([3, -1], np.int32),
                 np.array([0.1, 0.0], np.float32), np.array([0.2, 0.0], np.float32))
    d = hits_to_drjit(h, mi)
    assert isinstance(d.t, mi.Float) and isinstance(d.prim, mi.Int32)
    assert list(d.valid) == [True, False] and d.box_tests is None
    t = mi.Float([5.0])
    h2 = bbh.Hits(t, mi.Int32([0]), mi.Float([0.0]), mi.Float([0.0]))
    assert hits_to_drjit(h2, mi).t is t  # already Dr.Jit: the same object, no copy
    assert dr.width(hits_to_drjit(h2, mi).prim) == 1
