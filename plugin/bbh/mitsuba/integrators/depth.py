"""bbh_depth: distance to the first hit (0 on a miss), as Mitsuba's `depth` integrator."""
from __future__ import annotations


def define(mi, Base):
    import drjit as dr

    class BBHDepthIntegrator(Base):
        plugin_name = "bbh_depth"

        def sample_primal(self, scene, sampler, ray, active):
            accel = self.accel(scene)
            ray = self.masked(ray, active)
            self.evaluate(ray, sampler=sampler)
            pi = accel.ray_intersect_preliminary(ray, True)
            valid = pi.is_valid()
            return mi.Spectrum(dr.select(valid, pi.t, 0.0)), valid, []

    return BBHDepthIntegrator
