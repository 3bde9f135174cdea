"""render_file's integrator route (cuda_* variants, where OptiX cannot call a custom shape, and
whenever a bbh_* integrator is named): the scene's integrator (path, direct, depth, aov) is
replaced by its bbh_ twin with the same parameters, every ray traced by the scene accel
(bbh.mitsuba.accel). With the parts report of what such a render used."""
from __future__ import annotations

from ..names import INTEGRATORS as BBH_INTEGRATORS, SCENE_BUILDER, SCENE_TRAVERSAL, TWINS
from ..params import check_flag
from .loading import load_scene
from .timed_render import RenderResult, channel_names, timed_render


def make_integrator(mi, name: str, params: dict, accel="bbh", traversal=SCENE_TRAVERSAL, builder=SCENE_BUILDER,
                    robust=False):
    d = {"type": name, **params}
    if name in BBH_INTEGRATORS:
        d.update(accel=accel, traversal=traversal, builder=builder, robust=check_flag(robust, "robust"))
    return mi.load_dict(d)


def render_integrator_route(scene_file, integrator, spp, res, variant, accel, traversal, builder, robust, seed,
                            search_paths=()) -> RenderResult:
    """scene_file: a scene_xml.SceneFile; integrator: None (the scene's own one's bbh_ twin) or
    an integrator's name; the accel settings as render_file resolved them."""
    own_type, own_params = scene_file.integrator
    if integrator is None:
        if own_type in BBH_INTEGRATORS:
            name = own_type
        elif own_type in TWINS:
            name = TWINS[own_type]
        elif own_type is None:
            name = "bbh_path"
        else:
            raise ValueError(f"{scene_file.path}: the scene's integrator '{own_type}' has no bbh_ twin for the "
                             f"{variant} variant (twins exist for {', '.join(TWINS)}); pick one with integrator=")
        params = own_params
    else:
        name = integrator
        params = scene_file.carried_params(name)
    if name == "bbh_cost" and accel != "bbh":
        raise ValueError("bbh_cost counts the BBH's own box and triangle tests: it needs accel='bbh'")
    mi, scene, _ = load_scene(scene_file, variant, None, res, spp, search_paths=search_paths)
    integ = make_integrator(mi, name, params, accel, traversal, builder, robust)
    image, seconds = timed_render(mi, scene, integ, seed, spp, name)
    channels = channel_names(scene.sensors()[0].film(), image.shape[-1])
    acc = getattr(integ, "_accel", None)
    timings = {"route": "integrators"}
    rays = None
    if acc is not None:
        rays = acc.stats.rays
        timings.update(acc.stats.to_dict())
        timings["build_seconds"] = getattr(acc, "build_seconds", 0.0)
    parts = {"route": f"integrators: {name}" + (" (bbh_* twin)" if name in BBH_INTEGRATORS else "")}
    parts.update(parts_report(integ, name, accel))
    return RenderResult(image=image, channels=channels, seconds=seconds, rays=rays, parts=parts, integrator=name,
                        variant=variant, timings=timings)


def parts_report(integrator_obj, name: str, accel_kind: str) -> dict:
    """Which parts of the plugin the render used and which it left out, with the reason."""
    accel = getattr(integrator_obj, "_accel", None)
    if accel is None:
        return {"integrator": f"{name} (Mitsuba native: all tracing by Mitsuba)"}
    pieces = accel.pieces
    parts = {}
    if accel.name == "bbh" and accel.bvh is not None:
        b = accel.bvh
        parts["mesh BBH"] = (f"used: {b.tri_count} triangles of {len(pieces.meshes)} meshes, builder {b.builder}, "
                             f"{b.node_count} nodes, depth {b.depth}, traversal {accel.traversal}, "
                             f"built in {1e3 * accel.build_seconds:.1f} ms")
    elif accel.name == "bbh":
        parts["mesh BBH"] = "left out: the scene has no meshes"
    else:
        parts["mesh BBH"] = "left out: accel=mitsuba (Mitsuba's own ray tracing)"
    names = [s.class_name() for _, s in pieces.analytic]
    if accel.name == "mitsuba":
        parts["analytic shapes"] = f"traced by Mitsuba ({', '.join(names) or 'none'})"
    else:
        parts["analytic shapes"] = (f"used: {len(names)} ({', '.join(names)}), Mitsuba's routines merged by distance"
                                    if names else "left out: none in the scene")
    if accel.stats.shadow_rays:
        parts["shadow rays"] = f"used: {accel.stats.shadow_rays} any-hit rays"
    elif not pieces.needs_shadow_rays:
        parts["shadow rays"] = "left out: " + ("no emitters" if pieces.emitter_count == 0 else "nothing to block them")
    else:
        parts["shadow rays"] = f"left out: {name} traces none"
    parts["counters"] = "used: box and triangle tests per camera ray" if name == "bbh_cost" else \
        "left out: only bbh_cost counts"
    if accel.name == "bbh":
        parts["robust mode"] = ("on: watertight triangle test, conservative boxes" if accel.robust
                                else "off: fast Moller-Trumbore (robust=true for watertight)")
    else:
        parts["robust mode"] = "n/a (Mitsuba's Embree settings apply)"
    return parts
