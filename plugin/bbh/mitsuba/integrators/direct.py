"""bbh_direct: direct illumination with emitter and BSDF samples combined by MIS, following
Mitsuba's `direct` integrator (parameters emitter_samples, bsdf_samples, hide_emitters)."""
from __future__ import annotations

from ...params import get_bool

def define(mi, Base):
    import drjit as dr

    mis_weight = mi.ad.integrators.common.mis_weight  # the power heuristic of Mitsuba's own integrators

    class BBHDirectIntegrator(Base):
        plugin_name = "bbh_direct"

        def __init__(self, props):
            super().__init__(props)
            shading = props.get("shading_samples", 1)
            self.emitter_samples = int(props.get("emitter_samples", shading))
            self.bsdf_samples = int(props.get("bsdf_samples", shading))
            if self.emitter_samples < 0 or self.bsdf_samples < 0:
                raise ValueError("bbh_direct: emitter_samples and bsdf_samples must be >= 0")
            self.hide_emitters = get_bool(props, "hide_emitters", False, "bbh_direct:")
            total = self.emitter_samples + self.bsdf_samples
            self.frac_lum = self.emitter_samples / total if total else 0.0
            self.frac_bsdf = self.bsdf_samples / total if total else 0.0

        def sample_primal(self, scene, sampler, ray, active):
            accel = self.accel(scene)
            ctx = mi.BSDFContext()
            ray = self.masked(ray, active)
            self.evaluate(ray, sampler=sampler)
            si = accel.ray_intersect(ray, True)
            L = mi.Spectrum(0.0)
            if not self.hide_emitters:
                L += si.emitter(scene).eval(si, active)
            valid = active & si.is_valid()
            alpha = si.is_valid() | ((not self.hide_emitters) and scene.environment() is not None)
            bsdf = si.bsdf(ray)
            it = mi.Interaction3f(si)

            # Emitter samples: shadow rays with their pending contributions.
            shadows = []
            if accel.pieces.needs_shadow_rays and self.emitter_samples > 0:
                active_e = valid & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth)
                for _ in range(self.emitter_samples):
                    ds, em_val = scene.sample_emitter_direction(si, sampler.next_2d(), False, active_e)
                    act = active_e & (ds.pdf != 0.0)
                    wo = si.to_local(ds.d)
                    bsdf_val, bsdf_pdf = bsdf.eval_pdf(ctx, si, wo, act)
                    mis = dr.select(ds.delta, 1.0,
                                    mis_weight(ds.pdf * self.frac_lum, bsdf_pdf * self.frac_bsdf))
                    contribution = dr.select(act, em_val * bsdf_val * mis / self.emitter_samples, 0.0)
                    shadows.append((self.masked(si.spawn_ray_to(ds.p), act), contribution))

            # BSDF samples: rays that may hit an emitter.
            bsdf_rays = []
            for _ in range(self.bsdf_samples):
                bs, bsdf_val = bsdf.sample(ctx, si, sampler.next_1d(), sampler.next_2d(), valid)
                act = valid & dr.any(mi.unpolarized_spectrum(bsdf_val) != 0.0)
                delta = mi.has_flag(bs.sampled_type, mi.BSDFFlags.Delta)
                bsdf_rays.append((self.masked(si.spawn_ray(si.to_world(bs.wo)), act), act, bsdf_val, bs.pdf,
                                  delta))

            self.evaluate(L, alpha, it, *[x for s in shadows for x in s], *[x for b in bsdf_rays for x in b],
                          sampler=sampler)
            for shadow_ray, contribution in shadows:
                occluded = accel.ray_test(shadow_ray, True)
                L = dr.select(occluded, L, L + contribution)
            for bray, act, bsdf_val, pdf, delta in bsdf_rays:
                si_b = accel.ray_intersect(bray, True)
                emitter = si_b.emitter(scene, act)
                act_b = act & (emitter != None)  # noqa: E711 (a Dr.Jit pointer comparison)
                em_val = emitter.eval(si_b, act_b)
                ds = mi.DirectionSample3f(scene, si_b, it)
                em_pdf = dr.select(delta, 0.0, scene.pdf_emitter_direction(it, ds, act_b & ~delta))
                w = mis_weight(pdf * self.frac_bsdf, em_pdf * self.frac_lum) / self.bsdf_samples
                L = dr.select(act_b, L + bsdf_val * em_val * w, L)
            return L, alpha, []

    return BBHDirectIntegrator
