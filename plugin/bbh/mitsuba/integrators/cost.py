"""bbh_cost: the BBH's cost of each camera ray as an image: box tests and triangle tests
(channels box_tests, tri_tests; per-pixel means over the pixel's samples, weighted by the
film's filter: use a box rfilter for plain means). The RGB channels hold box tests.
Embree and OptiX cannot show this: the counters are the core's own (bvh.trace(counters=True))."""
from __future__ import annotations

COST_CHANNELS = ["box_tests", "tri_tests"]


def define(mi, Base):
    import drjit as dr

    class BBHCostIntegrator(Base):
        plugin_name = "bbh_cost"

        def __init__(self, props):
            super().__init__(props)
            if self.params["accel"] != "bbh":
                raise ValueError("bbh_cost counts the BBH's own box and triangle tests: it needs accel='bbh'")

        def aov_names(self):
            return list(COST_CHANNELS)

        def sample_primal(self, scene, sampler, ray, active):
            accel = self.accel(scene)
            ray = self.masked(ray, active)
            self.evaluate(ray, sampler=sampler)
            if accel.bvh is None:  # no meshes: nothing for the BBH to count
                zero = mi.Float(0.0)
                return mi.Spectrum(0.0), mi.Bool(True), [zero, zero]
            h = accel.trace_hits(ray, True, counters=True)
            box, tri = mi.Float(h.box_tests), mi.Float(h.tri_tests)
            return mi.Spectrum(box), mi.Bool(True), [box, tri]

    return BBHCostIntegrator
