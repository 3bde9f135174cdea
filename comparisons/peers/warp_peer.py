"""NVIDIA Warp's mesh_query_ray on the CPU device (warp-lang, the optional 'warp' extra)."""
from __future__ import annotations

import contextlib
import io
import time

import numpy as np

from bbh.core import Hits

_KERNEL = None


def _kernel():
    """The tracing kernel, defined (and compiled by Warp on first launch) once per process."""
    global _KERNEL
    if _KERNEL is None:
        import warp as wp

        @wp.kernel
        def trace_rays(mesh: wp.uint64, origins: wp.array(dtype=wp.vec3), directions: wp.array(dtype=wp.vec3),
                       t: wp.array(dtype=float), prim: wp.array(dtype=int), u: wp.array(dtype=float),
                       v: wp.array(dtype=float)):
            i = wp.tid()
            q = wp.mesh_query_ray(mesh, origins[i], directions[i], 1.0e30)
            if q.result:
                t[i] = q.t
                prim[i] = q.face
                # Warp: p = u p0 + v p1 + (1-u-v) p2; Embree/Mitsuba (and bbh): p = (1-u-v) p0 + u p1 + v p2
                u[i] = q.v
                v[i] = 1.0 - q.u - q.v
            else:
                t[i] = wp.inf
                prim[i] = -1
                u[i] = 0.0
                v[i] = 0.0

        _KERNEL = trace_rays
    return _KERNEL


class WarpPeer:
    name = "warp-cpu"

    def __init__(self, vertices, faces):
        with contextlib.redirect_stdout(io.StringIO()):  # Warp's banners would corrupt --json output
            import warp as wp

            wp.config.quiet = True
            wp.init()
        self._wp = wp
        self._device = "cpu"
        points = wp.array(np.asarray(vertices, np.float32), dtype=wp.vec3, device=self._device)
        indices = wp.array(np.asarray(faces, np.int32).ravel(), dtype=int, device=self._device)
        start = time.perf_counter()
        self._mesh = wp.Mesh(points=points, indices=indices)
        self.build_seconds = time.perf_counter() - start
        self._points, self._indices = points, indices  # the mesh references them
        with contextlib.redirect_stdout(io.StringIO()):
            self.trace(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32))  # kernel compilation

    def trace(self, origins, directions) -> Hits:
        wp = self._wp
        o = wp.array(np.ascontiguousarray(origins, np.float32), dtype=wp.vec3, device=self._device)
        d = wp.array(np.ascontiguousarray(directions, np.float32), dtype=wp.vec3, device=self._device)
        n = len(o)
        t = wp.empty(n, dtype=float, device=self._device)
        prim = wp.empty(n, dtype=int, device=self._device)
        u = wp.empty(n, dtype=float, device=self._device)
        v = wp.empty(n, dtype=float, device=self._device)
        wp.launch(_kernel(), dim=n, inputs=[self._mesh.id, o, d, t, prim, u, v], device=self._device)
        wp.synchronize_device(self._device)
        return Hits(t.numpy(), prim.numpy().astype(np.int32), u.numpy(), v.numpy())
