"""Mitsuba 3's own ray tracing (llvm variant: Embree inside) over the same triangles."""
from __future__ import annotations

import time

import numpy as np

from bbh.core import Hits


def mitsuba_module(variant: str = "llvm_ad_rgb"):
    from bbh._llvm import configure_llvm

    configure_llvm()
    import mitsuba as mi

    if mi.variant() != variant:
        mi.set_variant(variant)
    return mi


def mesh_from_arrays(mi, vertices, faces, name: str = "mesh"):
    v = np.asarray(vertices, np.float32)
    f = np.asarray(faces, np.uint32)
    mesh = mi.Mesh(name, vertex_count=len(v), face_count=len(f), has_vertex_normals=False,
                   has_vertex_texcoords=False)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(v.ravel())
    params["faces"] = mi.UInt32(f.ravel())
    params.update()
    return mesh


class MitsubaNativePeer:
    """scene.ray_intersect_preliminary on a scene holding just this mesh.

    robust=True sets the scene's embree_use_robust_intersections flag."""

    def __init__(self, vertices, faces, robust: bool = False, variant: str = "llvm_ad_rgb"):
        mi = self.mi = mitsuba_module(variant)
        self.name = "mitsuba-llvm" + ("-robust" if robust else "")
        mesh = mesh_from_arrays(mi, vertices, faces)
        start = time.perf_counter()
        scene_dict = {"type": "scene", "mesh": mesh}
        if robust:
            scene_dict["embree_use_robust_intersections"] = True
        self._scene = mi.load_dict(scene_dict)
        self.build_seconds = time.perf_counter() - start

    def rays(self, origins, directions):
        """Dr.Jit rays from (N,3) arrays, evaluated (kept apart so timing covers tracing only)."""
        import drjit as dr

        mi = self.mi
        o = np.ascontiguousarray(np.asarray(origins, np.float32).T)
        d = np.ascontiguousarray(np.asarray(directions, np.float32).T)
        ray = mi.Ray3f(mi.Point3f(o), mi.Vector3f(d))
        dr.eval(ray)
        dr.sync_thread()
        return ray

    def intersect(self, ray):
        import drjit as dr

        pi = self._scene.ray_intersect_preliminary(ray, coherent=False)
        dr.eval(pi.t, pi.prim_index, pi.prim_uv)
        dr.sync_thread()
        return pi

    def trace(self, origins, directions, tmin=None, tmax=None) -> Hits:
        """Hits of (N,3) rays; tmin/tmax are scalars or (N,) arrays (default 0 and inf).

        tmax becomes the ray's maxt. Mitsuba 3 rays have no minimum distance, so a tmin is
        applied as Mitsuba's own spawned rays do it: the origin moves to o + tmin d (float32)
        and the reported t is measured from the original origin again."""
        o = np.asarray(origins, np.float32)
        d = np.asarray(directions, np.float32)
        n = len(o)
        t0 = None if tmin is None else np.broadcast_to(np.asarray(tmin, np.float32), (n,))
        if t0 is not None:
            with np.errstate(invalid="ignore"):  # NaN/inf rays stay NaN: Mitsuba misses them
                o = (o + t0[:, None] * d).astype(np.float32)
        ray = self.rays(o, d)
        if tmax is not None:
            t1 = np.broadcast_to(np.asarray(tmax, np.float32), (n,))
            ray.maxt = self.mi.Float(np.ascontiguousarray(t1 - t0 if t0 is not None else t1, dtype=np.float32))
        pi = self.intersect(ray)
        t = np.array(pi.t, dtype=np.float32)
        hit = np.isfinite(t)
        if t0 is not None:
            t = np.where(hit, t + t0, np.inf).astype(np.float32)
        prim = np.where(hit, np.array(pi.prim_index, dtype=np.int64), -1).astype(np.int32)
        uv = np.array(pi.prim_uv, dtype=np.float32)
        return Hits(np.where(hit, t, np.inf).astype(np.float32), prim, uv[0], uv[1])
