"""Embree through embreex (one thread, NumPy arrays in and out)."""
from __future__ import annotations

import time

import numpy as np

from bbh.core import Hits


class EmbreexPeer:
    name = "embreex"

    def __init__(self, vertices, faces):
        from embreex import mesh_construction, rtcore_scene

        start = time.perf_counter()
        self._scene = rtcore_scene.EmbreeScene()
        tris = np.ascontiguousarray(np.asarray(vertices, np.float32)[np.asarray(faces)], dtype=np.float32)
        self._mesh = mesh_construction.TriangleMesh(self._scene, tris)
        # embreex commits lazily on the first query; one tiny query makes the build count here.
        self._scene.run(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32), output=1)
        self.build_seconds = time.perf_counter() - start

    def trace(self, origins, directions) -> Hits:
        o = np.ascontiguousarray(origins, dtype=np.float32)
        d = np.ascontiguousarray(directions, dtype=np.float32)
        r = self._scene.run(o, d, output=1)
        prim = np.asarray(r["primID"], np.int32)
        hit = prim >= 0
        t = np.where(hit, r["tfar"], np.inf).astype(np.float32)
        return Hits(t, np.where(hit, prim, -1).astype(np.int32), np.asarray(r["u"], np.float32),
                    np.asarray(r["v"], np.float32))
