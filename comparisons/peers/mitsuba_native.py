"""Mitsuba 3's own ray tracing (llvm variant: Embree inside) over the same triangles."""
from __future__ import annotations

import time

import numpy as np

from bbh.hits import Hits

from .ray_range import from_origin, offset_rays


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
        from bbh.mitsuba.variants import use_variant

        mi = self.mi = use_variant(variant)
        self.name = "mitsuba-llvm" + ("-robust" if robust else "")
        mesh = mesh_from_arrays(mi, vertices, faces)
        start = time.perf_counter()
        scene_dict = {"type": "scene", "mesh": mesh}
        if robust:
            scene_dict["embree_use_robust_intersections"] = True
        self._scene = mi.load_dict(scene_dict)
        self.build_seconds = time.perf_counter() - start

    @property
    def scene(self):
        """The Mitsuba scene holding the mesh."""
        return self._scene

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
        and the reported t is measured from the original origin again (ray_range)."""
        o, d, t0, maxt = offset_rays(origins, directions, tmin, tmax)
        ray = self.rays(o, d)
        if maxt is not None:
            ray.maxt = self.mi.Float(maxt)
        pi = self.intersect(ray)
        t = np.array(pi.t, dtype=np.float32)
        hit = np.isfinite(t)
        prim = np.where(hit, np.array(pi.prim_index, dtype=np.int64), -1).astype(np.int32)
        uv = np.array(pi.prim_uv, dtype=np.float32)
        return Hits(from_origin(t, hit, t0), prim, uv[0], uv[1])
