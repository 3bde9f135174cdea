"""Ray tracing of a loaded mi.Scene: our BBH over its meshes (`BBHSceneAccel`) or Mitsuba's own
(`MitsubaSceneAccel`), behind the same three calls the integrators use:

    ray_intersect_preliminary(ray, active) -> mi.PreliminaryIntersection3f (valid set)
    ray_intersect(ray, active, ray_flags)  -> mi.SurfaceInteraction3f
    ray_test(ray, active)                  -> mi.Bool (any-hit)

Both turn preliminary intersections into surface interactions the same way
(`pi.compute_surface_interaction`), so images made with either differ only where the tracers do.
"""
from __future__ import annotations

import time

import numpy as np

from ..names import ACCELS, SCENE_BUILDER, SCENE_TRAVERSAL, check_name
from ..params import check_flag
from .convert import hits_to_drjit
from .scene_parts import ScenePieces, scene_pieces


class TraceStats:
    """What the tracer did during a render: rays by kind, and seconds by stage.

    eval_seconds: waiting for Dr.Jit to evaluate the ray arrays (the shading kernels run then,
    Dr.Jit being lazy); trace_seconds: inside the core traversal (or Mitsuba's accel);
    convert_seconds: turning hit arrays into Mitsuba interactions (the Dr.Jit glue).
    """

    def __init__(self):
        self.reset()

    def reset(self):
        self.closest_rays = 0
        self.shadow_rays = 0
        self.eval_seconds = 0.0
        self.trace_seconds = 0.0
        self.convert_seconds = 0.0
        self.box_tests = 0
        self.tri_tests = 0

    @property
    def rays(self) -> int:
        return self.closest_rays + self.shadow_rays

    def to_dict(self) -> dict:
        return {"rays": self.rays, "closest_rays": self.closest_rays, "shadow_rays": self.shadow_rays,
                "eval_seconds": self.eval_seconds, "trace_seconds": self.trace_seconds,
                "convert_seconds": self.convert_seconds}


def _is_true_literal(dr, active) -> bool:
    if active is None or active is True:
        return True
    return dr.width(active) == 1 and bool(active[0]) if dr.is_array_v(active) else bool(active)


def _masked_maxt(dr, mi, ray, active):
    """ray.maxt, 0 where inactive: a ray with tmax 0 finds nothing, so the core skips it."""
    if _is_true_literal(dr, active):
        return ray.maxt
    return dr.select(active, ray.maxt, mi.Float(0.0))


class _AccelBase:
    name = "?"

    def __init__(self, scene, mi, pieces: ScenePieces | None = None):
        import drjit as dr

        self.mi, self.dr, self.scene = mi, dr, scene
        self.pieces = pieces or scene_pieces(scene)
        self.stats = TraceStats()
        self._shape_ids = _registry_ids(dr, mi, scene)

    def matches(self, scene) -> bool:
        """True while `scene` is the scene this accel was built for (shapes alive, ids the same)."""
        return np.array_equal(_registry_ids(self.dr, self.mi, scene), self._shape_ids)

    def _sync_rays(self, ray, tmax):
        dr = self.dr
        start = time.perf_counter()
        dr.eval(ray.o, ray.d, tmax)  # once per call: a no-op when the integrator already evaluated them
        dr.sync_thread()
        self.stats.eval_seconds += time.perf_counter() - start

    def ray_intersect(self, ray, active=True, ray_flags=None):
        pi = self.ray_intersect_preliminary(ray, active)
        flags = self.mi.RayFlags.All if ray_flags is None else ray_flags
        return pi.compute_surface_interaction(ray, flags, active)


class MitsubaSceneAccel(_AccelBase):
    """Mitsuba's own ray tracing (Embree in the llvm variants, OptiX in cuda)."""
    name = "mitsuba"

    def ray_intersect_preliminary(self, ray, active=True):
        dr, mi = self.dr, self.mi
        tmax = _masked_maxt(dr, mi, ray, active)
        self._sync_rays(ray, tmax)
        start = time.perf_counter()
        pi = self.scene.ray_intersect_preliminary(ray, coherent=False, active=mi.Bool(active))
        dr.eval(pi)
        dr.sync_thread()
        self.stats.trace_seconds += time.perf_counter() - start
        self.stats.closest_rays += dr.width(tmax) if dr.width(tmax) > 1 else dr.width(ray.d)
        return pi

    def ray_test(self, ray, active=True):
        dr, mi = self.dr, self.mi
        tmax = _masked_maxt(dr, mi, ray, active)
        self._sync_rays(ray, tmax)
        start = time.perf_counter()
        hit = self.scene.ray_test(ray, active=mi.Bool(active))
        dr.eval(hit)
        dr.sync_thread()
        self.stats.trace_seconds += time.perf_counter() - start
        self.stats.shadow_rays += max(dr.width(tmax), dr.width(ray.d))
        return hit


class BBHSceneAccel(_AccelBase):
    """One BBH over every mesh triangle of the scene (world space), plus Mitsuba's own
    intersection routines for analytic shapes (sphere, disk, ...), merged by distance.

    Global triangle g belongs to shape `tri_shape[g]` (index into scene.shapes_dr()) as its
    primitive `tri_local[g]`.
    """
    name = "bbh"

    def __init__(self, scene, mi, builder=SCENE_BUILDER, traversal=SCENE_TRAVERSAL, robust=False, leaf_size=None,
                 pieces: ScenePieces | None = None):
        super().__init__(scene, mi, pieces)
        from ..core import BBH, traversal_id

        traversal_id(traversal)  # ValueError for unknown names, before any work
        self.traversal, self.robust, self.builder = traversal, check_flag(robust, "robust"), builder
        dr = self.dr
        self.bvh = None
        self.build_seconds = 0.0
        if self.pieces.meshes:
            verts, faces, tri_shape, tri_local = _world_triangles(self.pieces.meshes)
            start = time.perf_counter()
            self.bvh = BBH(verts, faces, builder=builder, leaf_size=leaf_size)
            self.build_seconds = time.perf_counter() - start
            self.tri_shape = mi.UInt32(tri_shape)
            self.tri_local = mi.UInt32(tri_local)
            dr.eval(self.tri_shape, self.tri_local)
        self._shapes_dr = scene.shapes_dr()
        # Analytic shapes as (index into shapes_dr, shape, its ShapePtr literal).
        self._analytic = [(i, s, mi.ShapePtr(s)) for i, s in self.pieces.analytic]

    @property
    def triangle_count(self) -> int:
        return 0 if self.bvh is None else self.bvh.tri_count

    def trace_hits(self, ray, active=True, any_hit=False, counters=False):
        """Core hits (global triangle indices) of the mesh BBH as Dr.Jit arrays."""
        dr, mi = self.dr, self.mi
        tmax = _masked_maxt(dr, mi, ray, active)
        self._sync_rays(ray, tmax)
        start = time.perf_counter()
        # output='drjit': the core writes into Dr.Jit buffers on both backends, so the
        # conversion below only passes the arrays through.
        hits = self.bvh.trace(ray.o, ray.d, tmax=tmax, traversal=self.traversal, counters=counters,
                              robust=self.robust, any_hit=any_hit, output="drjit")
        mid = time.perf_counter()
        out = hits_to_drjit(hits, mi)
        self.stats.trace_seconds += mid - start
        self.stats.convert_seconds += time.perf_counter() - mid
        n = len(hits.t)
        if any_hit:
            self.stats.shadow_rays += n
        else:
            self.stats.closest_rays += n
        if counters:
            self.stats.box_tests += int(hits.totals.get("box_tests", 0))
            self.stats.tri_tests += int(hits.totals.get("tri_tests", 0))
        return out

    def ray_intersect_preliminary(self, ray, active=True, counters=False):
        dr, mi = self.dr, self.mi
        if self.bvh is not None:
            h = self.trace_hits(ray, active, counters=counters)
            start = time.perf_counter()
            valid = h.prim >= 0
            prim = mi.UInt32(dr.maximum(h.prim, 0))
            shape_index = dr.gather(mi.UInt32, self.tri_shape, prim, valid)
            pi = dr.zeros(mi.PreliminaryIntersection3f, dr.width(h.t))
            pi.t = h.t
            pi.prim_uv = mi.Point2f(h.u, h.v)
            pi.prim_index = dr.gather(mi.UInt32, self.tri_local, prim, valid)
            pi.shape_index = shape_index
            pi.shape = dr.gather(mi.ShapePtr, self._shapes_dr, shape_index, valid)
            pi.valid = valid
            self.stats.convert_seconds += time.perf_counter() - start
            if counters:
                pi = (pi, h)
        else:
            pi = dr.zeros(mi.PreliminaryIntersection3f, max(dr.width(ray.o), dr.width(ray.d)))
            pi.t = mi.Float(dr.inf)
            if counters:
                pi = (pi, None)
        if self._analytic:
            if counters:
                pi = (self._merge_analytic(pi[0], ray, active), pi[1])
            else:
                pi = self._merge_analytic(pi, ray, active)
        return pi

    def _merge_analytic(self, pi, ray, active):
        """The closest of the mesh hit and each analytic shape's own hit (Mitsuba's routines)."""
        dr, mi = self.dr, self.mi
        act = mi.Bool(active)
        for index, shape, ptr in self._analytic:
            ps = shape.ray_intersect_preliminary(ray, 0, act)
            closer = act & ps.is_valid() & (ps.t < pi.t) & (ps.t < ray.maxt)
            pi.t = dr.select(closer, ps.t, pi.t)
            pi.prim_uv = dr.select(closer, ps.prim_uv, pi.prim_uv)
            pi.prim_index = dr.select(closer, ps.prim_index, pi.prim_index)
            pi.shape_index = dr.select(closer, mi.UInt32(index), pi.shape_index)
            pi.shape = dr.select(closer, ptr, pi.shape)
            pi.valid = pi.valid | closer
        return pi

    def ray_test(self, ray, active=True):
        dr, mi = self.dr, self.mi
        if self.bvh is not None:
            h = self.trace_hits(ray, active, any_hit=True)
            hit = h.prim >= 0
        else:
            hit = mi.Bool(False)
        if self._analytic:
            act = mi.Bool(active)
            for _, shape, _ in self._analytic:
                hit = hit | shape.ray_test(ray, act)
        return hit


def _registry_ids(dr, mi, scene) -> np.ndarray:
    shapes = scene.shapes_dr()
    if dr.width(shapes) == 0:
        return np.zeros(0, np.uint32)
    return np.asarray(dr.reinterpret_array(mi.UInt32, shapes), dtype=np.uint32)


def _world_triangles(meshes):
    """Concatenated world-space vertices and faces of the meshes, with the per-triangle maps."""
    verts, faces, tri_shape, tri_local = [], [], [], []
    offset = 0
    for index, mesh in meshes:
        v = np.asarray(mesh.vertex_positions_buffer(), dtype=np.float32).reshape(-1, 3)
        f = np.asarray(mesh.faces_buffer(), dtype=np.int64).reshape(-1, 3)
        verts.append(v)
        faces.append(f + offset)
        tri_shape.append(np.full(len(f), index, np.uint32))
        tri_local.append(np.arange(len(f), dtype=np.uint32))
        offset += len(v)
    return (np.concatenate(verts), np.concatenate(faces).astype(np.int32), np.concatenate(tri_shape),
            np.concatenate(tri_local))


def make_accel(scene, mi, accel="bbh", builder=SCENE_BUILDER, traversal=SCENE_TRAVERSAL, robust=False):
    """The accel an integrator asked for; ValueError for unknown names."""
    check_name("accel", accel, ACCELS)
    pieces = scene_pieces(scene)
    if accel == "bbh":
        return BBHSceneAccel(scene, mi, builder=builder, traversal=traversal, robust=robust, pieces=pieces)
    return MitsubaSceneAccel(scene, mi, pieces=pieces)
