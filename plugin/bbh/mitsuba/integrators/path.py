"""bbh_path: unidirectional path tracing with next-event estimation and MIS, following Mitsuba's
own `path` integrator step by step (same parameters, same random numbers in the same order),
with every ray traced by the chosen accel between Dr.Jit evaluations."""
from __future__ import annotations

from ...params import get_bool
from .wavefront import Wavefront


def define(mi, Base):
    import drjit as dr

    mis_weight = mi.ad.integrators.common.mis_weight  # the power heuristic of Mitsuba's own integrators

    class BBHPathIntegrator(Base):
        """Parameters as Mitsuba's path: max_depth (-1: infinite), rr_depth, hide_emitters."""
        plugin_name = "bbh_path"

        def __init__(self, props):
            super().__init__(props)
            max_depth = props.get("max_depth", -1)  # Mitsuba's path defaults to infinite depth
            if max_depth < 0 and max_depth != -1:
                raise ValueError("bbh_path: max_depth must be -1 (infinite) or >= 0")
            self.max_depth = max_depth if max_depth != -1 else 0xFFFFFFFF
            self.hide_emitters = get_bool(props, "hide_emitters", False, "bbh_path:")

        def sample_primal(self, scene, sampler, ray, active):
            accel = self.accel(scene)
            nee = accel.pieces.needs_shadow_rays
            ctx = mi.BSDFContext()
            L = mi.Spectrum(0.0)
            beta = mi.Spectrum(1.0)
            eta = mi.Float(1.0)
            valid_ray = mi.Bool((not self.hide_emitters) and scene.environment() is not None)
            prev_it = dr.zeros(mi.Interaction3f)
            prev_pdf = mi.Float(1.0)
            prev_delta = mi.Bool(True)
            shadow = ()      # (shadow ray with maxt masked, its pending contribution)
            wavefront = Wavefront(mi, dr)
            depth = 0
            while True:
                ray = self.masked(ray, active)
                self.evaluate(ray, L, beta, eta, active, valid_ray, prev_it, prev_pdf, prev_delta, *shadow,
                              sampler=sampler)
                if shadow:
                    occluded = accel.ray_test(shadow[0], True)
                    L = dr.select(occluded, L, L + shadow[1])
                    shadow = ()
                if depth >= self.max_depth or not dr.any(active):
                    break
                if wavefront.worth_compacting(active):
                    # Terminated paths leave the wavefront: their radiance goes to the full-size
                    # image arrays, the live ones are gathered densely.
                    state = wavefront.compact(active, L, valid_ray,
                                              [ray, beta, eta, prev_it, prev_pdf, prev_delta])
                    ray, beta, eta, prev_it, prev_pdf, prev_delta = state
                    L, valid_ray, active = mi.Spectrum(0.0), mi.Bool(False), mi.Bool(True)
                    ray = self.masked(ray, active)
                si = accel.ray_intersect(ray, True)

                # Emission at the vertex found (MIS against the emitter sample of the last bounce).
                if not (self.hide_emitters and depth == 0):
                    ds = mi.DirectionSample3f(scene, si, prev_it)
                    em_pdf = dr.select(prev_delta, 0.0, scene.pdf_emitter_direction(prev_it, ds, ~prev_delta))
                    emitted = ds.emitter.eval(si, active & (prev_pdf > 0))
                    L = dr.select(active, dr.fma(beta, emitted * mis_weight(prev_pdf, em_pdf), L), L)

                if depth + 1 >= self.max_depth:
                    active = mi.Bool(False)
                    depth += 1
                    continue
                active_next = active & si.is_valid()
                bsdf = si.bsdf(ray)
                # This bounce's random numbers, in the order Mitsuba's path draws them.
                s_em, s1, s2, s_rr = wavefront.samples(sampler, nee)

                # Emitter sampling: the shadow ray is traced after the next evaluation.
                wo = mi.Vector3f(0.0)
                if nee:
                    active_em = active_next & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth)
                    ds_em, em_weight = scene.sample_emitter_direction(si, s_em, False, active_em)
                    active_em &= ds_em.pdf != 0.0
                    wo = si.to_local(ds_em.d)

                bsdf_val, bsdf_pdf, bs, bsdf_weight = bsdf.eval_pdf_sample(ctx, si, wo, s1, s2, active_next)

                if nee:
                    mis_em = dr.select(ds_em.delta, 1.0, mis_weight(ds_em.pdf, bsdf_pdf))
                    contribution = dr.select(active_em, beta * bsdf_val * em_weight * mis_em, 0.0)
                    shadow = (self.masked(si.spawn_ray_to(ds_em.p), active_em), contribution)

                # BSDF sampling: the next ray.
                ray = si.spawn_ray(si.to_world(bs.wo))
                beta *= bsdf_weight
                eta *= bs.eta
                valid_ray |= active & si.is_valid() & ~mi.has_flag(bs.sampled_type, mi.BSDFFlags.Null)
                prev_it = mi.Interaction3f(si)
                prev_pdf = bs.pdf
                prev_delta = mi.has_flag(bs.sampled_type, mi.BSDFFlags.Delta)
                depth += 1

                # Russian roulette, as in Mitsuba's path.
                beta_max = dr.max(mi.unpolarized_spectrum(beta))
                rr_prob = dr.minimum(beta_max * dr.square(eta), 0.95)
                if depth >= self.rr_depth:
                    beta = beta * dr.rcp(rr_prob)
                    active = active_next & (s_rr < rr_prob) & (beta_max != 0.0)
                else:
                    active = active_next & (beta_max != 0.0)
            L, valid_ray = wavefront.finish(L, valid_ray)
            return L, valid_ray, []

    return BBHPathIntegrator
