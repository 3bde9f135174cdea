"""The base of every bbh_* integrator: parameters, the cached accel, one evaluation per bounce.

Defined per Mitsuba variant (`define(mi)`): Mitsuba's ADIntegrator is a per-variant class.
Its `render()` is Python and calls `sample()` once, so our bounce loop is a plain Python loop
with the tracer called between Dr.Jit evaluations.
"""
from __future__ import annotations

import time

from ...names import ACCELS, BUILDERS, SCENE_BUILDER, SCENE_TRAVERSAL, TRAVERSALS


def read_common_params(props) -> dict:
    from ...params import get_bool

    accel = props.get("accel", "bbh")
    traversal = props.get("traversal", SCENE_TRAVERSAL)
    builder = props.get("builder", SCENE_BUILDER)
    robust = get_bool(props, "robust", False)
    if accel not in ACCELS:
        raise ValueError(f"integrator parameter accel='{accel}': expected one of {', '.join(ACCELS)}")
    if traversal not in TRAVERSALS:
        raise ValueError(f"integrator parameter traversal='{traversal}': expected one of {', '.join(TRAVERSALS)}")
    if builder not in BUILDERS:
        raise ValueError(f"integrator parameter builder='{builder}': expected one of {', '.join(BUILDERS)}")
    return {"accel": accel, "traversal": traversal, "builder": builder, "robust": robust}


def define(mi):
    import drjit as dr

    from ..accel import make_accel

    class BBHIntegrator(mi.ad.integrators.common.ADIntegrator):
        """Common parameters: accel ('bbh' | 'mitsuba'), traversal, builder, robust."""
        plugin_name = "bbh_?"

        def __init__(self, props):
            super().__init__(props)
            self.params = read_common_params(props)
            self._accel = None

        # -- accel, built once per scene -------------------------------------------------------
        def accel(self, scene):
            cached = self._accel
            if cached is None or cached.scene is not scene and not cached.matches(scene):
                p = self.params
                self._accel = make_accel(scene, mi, p["accel"], builder=p["builder"],
                                         traversal=p["traversal"], robust=p["robust"])
            return self._accel

        def evaluate(self, *values, sampler=None):
            """Evaluates everything the next bounce reads, in one go (one kernel launch)."""
            start = time.perf_counter()
            dr.schedule(*values)
            if sampler is not None:
                sampler.schedule_state()
            dr.eval()
            dr.sync_thread()
            if self._accel is not None:
                self._accel.stats.eval_seconds += time.perf_counter() - start

        # -- Mitsuba's interface ---------------------------------------------------------------
        def sample(self, mode, scene, sampler, ray, depth, δL, δaovs, state_in, active, **kwargs):
            if mode != dr.ADMode.Primal:
                raise NotImplementedError(f"{self.plugin_name} renders primal images only (not differentiable)")
            L, valid, aovs = self.sample_primal(scene, sampler, mi.Ray3f(ray), mi.Bool(active))
            return L, valid, aovs, None

        def render_forward(self, *args, **kwargs):
            raise NotImplementedError(f"{self.plugin_name} is not differentiable")

        def render_backward(self, *args, **kwargs):
            raise NotImplementedError(f"{self.plugin_name} is not differentiable")

        def sample_primal(self, scene, sampler, ray, active):
            raise NotImplementedError

        def masked(self, ray, active):
            """The ray with maxt 0 where inactive: no tracer finds a hit there (no mask needed)."""
            ray = mi.Ray3f(ray)
            ray.maxt = dr.select(active, ray.maxt, 0.0)
            return ray

        def to_string(self):
            p = self.params
            return (f"{type(self).__name__}[accel={p['accel']}, traversal={p['traversal']}, "
                    f"builder={p['builder']}, robust={p['robust']}]")

    return BBHIntegrator
