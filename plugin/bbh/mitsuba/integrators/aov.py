"""bbh_aov: first-hit buffers: t, world position, shading normal, shape index (in
scene.shapes_dr()) and primitive index; misses give t = 0 and indices -1. The RGB channels
show the normal mapped to [0, 1], so the PNG is readable."""
from __future__ import annotations

AOV_CHANNELS = ["t", "position.X", "position.Y", "position.Z", "normal.X", "normal.Y", "normal.Z",
                "shape_index", "prim_index"]


def define(mi, Base):
    import drjit as dr

    class BBHAovIntegrator(Base):
        plugin_name = "bbh_aov"

        def aov_names(self):
            return list(AOV_CHANNELS)

        def sample_primal(self, scene, sampler, ray, active):
            accel = self.accel(scene)
            ray = self.masked(ray, active)
            self.evaluate(ray, sampler=sampler)
            pi = accel.ray_intersect_preliminary(ray, True)
            si = pi.compute_surface_interaction(ray, mi.RayFlags.All, True)
            valid = si.is_valid()
            zero = mi.Float(0.0)
            n = si.sh_frame.n
            t = dr.select(valid, si.t, zero)
            aovs = [t] + [dr.select(valid, c, zero) for c in (si.p.x, si.p.y, si.p.z, n.x, n.y, n.z)]
            aovs += [dr.select(valid, mi.Float(pi.shape_index), -1.0), dr.select(valid, mi.Float(pi.prim_index), -1.0)]
            rgb = mi.Spectrum(dr.select(valid, 0.5 * n + 0.5, mi.Vector3f(0.0))) if mi.is_rgb else mi.Spectrum(t)
            return rgb, valid, aovs

    return BBHAovIntegrator
