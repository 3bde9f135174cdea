"""Embree through embreex (one thread, NumPy arrays in and out)."""
from __future__ import annotations

import time

import numpy as np

from bbh.hits import Hits

from .ray_range import from_origin, offset_rays


class EmbreexPeer:
    """robust=None keeps EmbreeScene's default flags (measured here to behave like Embree's
    robust mode: 0 of Mitsuba's 1,024 quad-diagonal rays leak, 178 with robust=False)."""

    def __init__(self, vertices, faces, robust: bool | None = None):
        from embreex import mesh_construction, rtcore_scene

        self.name = "embreex" if robust is None else f"embreex-{'robust' if robust else 'fast'}"
        start = time.perf_counter()
        self._scene = rtcore_scene.EmbreeScene() if robust is None else rtcore_scene.EmbreeScene(robust=robust)
        tris = np.ascontiguousarray(np.asarray(vertices, np.float32)[np.asarray(faces)], dtype=np.float32)
        self._mesh = mesh_construction.TriangleMesh(self._scene, tris)
        # embreex commits lazily on the first query; one tiny query makes the build count here.
        self._scene.run(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32), output=1)
        self.build_seconds = time.perf_counter() - start

    def trace(self, origins, directions, tmin=None, tmax=None) -> Hits:
        """Hits of (N,3) rays; tmin/tmax as for bbh's trace (see ray_range.offset_rays)."""
        o, d, t0, maxt = offset_rays(origins, directions, tmin, tmax)
        r = self._scene.run(o, d, dists=maxt, output=1)
        prim = np.asarray(r["primID"], np.int32)
        hit = prim >= 0
        return Hits(from_origin(r["tfar"], hit, t0), np.where(hit, prim, -1).astype(np.int32),
                    np.asarray(r["u"], np.float32), np.asarray(r["v"], np.float32))
