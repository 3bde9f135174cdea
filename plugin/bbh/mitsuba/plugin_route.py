"""render_file's shape-plugin route (scalar_* and llvm_* variants, the default): the scene keeps
its own integrator, whatever it is, and every mesh is swapped for a `bbh` shape wrapping it
(scene_load.wrap_meshes), so Mitsuba's own integrators trace the meshes through the BBH;
accel='mitsuba' renders the same scene over Mitsuba's own meshes (the A/B reference). With the
parts report of what such a render used."""
from __future__ import annotations

from .loading import load_scene
from .scene_load import MERGEABLE_PLUGINS, takes_scene_route
from .scene_parts import BBH_SHAPE_CLASS
from .timed_render import RenderResult, channel_names, timed_render


def render_plugin_route(scene_file, integrator, spp, res, variant, accel, traversal, builder, robust, seed,
                        native_builtins=False, search_paths=()) -> RenderResult:
    """scene_file: a scene_xml.SceneFile; integrator: None (the scene's own) or a Mitsuba
    integrator's name; the accel settings as render_file resolved them."""
    own_type = scene_file.integrator[0]
    shapes = {"builder": builder, "traversal": traversal, "robust": bool(robust)} if accel == "bbh" else None
    mi, scene, edits = load_scene(scene_file, variant, None, res, spp, bbh_shapes=shapes, for_integrators=False,
                                  keep_builtin=native_builtins, search_paths=search_paths)
    if (integrator is None or integrator == own_type) and scene.integrator() is not None:
        integ = scene.integrator()
    elif integrator is None:
        integ = mi.load_dict({"type": "path"})  # what mi.load_file gives a scene without one
    else:
        integ = mi.load_dict({"type": integrator, **scene_file.carried_params(integrator)})
    name = integrator or own_type or "path"
    image, seconds = timed_render(mi, scene, integ, seed, spp, name)
    channels = channel_names(scene.sensors()[0].film(), image.shape[-1])
    parts = plugin_parts_report(scene, edits, name, accel, traversal, builder, robust)
    return RenderResult(image=image, channels=channels, seconds=seconds, rays=None, parts=parts, integrator=name,
                        variant=variant, timings={"route": "plugin"},
                        meshes_wrapped=edits.mesh_count if accel == "bbh" else 0)


def plugin_parts_report(scene, edits, name, accel, traversal, builder, robust) -> dict:
    """Which parts the shape-plugin route used and which it left out, with the reason."""
    parts = {"route": f"shape plugin: Mitsuba's own '{name}' integrator traces the scene"}
    if accel != "bbh":
        parts["mesh BBH"] = "left out: accel=mitsuba (Mitsuba's own meshes and Embree)"
    elif edits.wrapped:
        ours = {sid for sid, _ in edits.wrapped}  # not the scene's own bbh shapes
        tris = sum(int(s.effective_primitive_count()) for s in scene.shapes()
                   if s.class_name() == BBH_SHAPE_CLASS and s.id() in ours)
        grouped = (f", {edits.grouped} of them traced through one group BBH (one Embree callback per ray)"
                   if edits.grouped else
                   f", each traced on its own (their boxes overlap too little for one group BBH to pay)"
                   if edits.apart else "")
        parts["mesh BBH"] = (f"used: {len(edits.wrapped)} bbh shapes wrapping {edits.mesh_count} meshes "
                             f"({tris} triangles), builder {builder}, traversal {traversal}{grouped}")
    elif not edits.own_bbh:
        parts["mesh BBH"] = "left out: the scene has no meshes"
    if accel == "bbh" and (edits.wrapped or edits.own_bbh):
        parts["scene route"] = ("taken: the scene's rays go straight to its one BBH, past Embree "
                                "(plugin/mitsuba_cpp/scene_route.h)" if takes_scene_route(scene) else
                                "left out: Embree's top level joins the scene's shapes (it holds other geometry, "
                                "several traced bbh shapes, instances, or a variant other than llvm)")
    if edits.own_bbh:
        own = (f"kept as written: {len(edits.own_bbh)} ({', '.join(edits.own_bbh)}), traced by the BBH with "
               "their own parameters")
        if accel != "bbh":
            own += " (accel=mitsuba leaves the scene's own bbh shapes as they are)"
        parts["scene's bbh shapes"] = own
    others = sorted(set(edits.native_shapes) - MERGEABLE_PLUGINS)
    builtin = sorted(set(edits.native_shapes) & MERGEABLE_PLUGINS)
    parts["analytic shapes"] = (f"traced by Mitsuba ({', '.join(others)})" if others else "left out: none in the scene")
    if builtin:
        parts["built-in meshes"] = f"traced by Mitsuba's Embree triangles ({', '.join(builtin)}; --native-builtins)"
    parts["shadow rays"] = ("any-hit BBH traversal (ray_test)" if accel == "bbh" and edits.wrapped
                            else "traced by Mitsuba")
    parts["robust mode"] = ("n/a (Mitsuba's Embree settings apply)" if accel != "bbh" else
                            "on: watertight triangle test, conservative boxes" if robust else
                            "off: fast Moller-Trumbore (--robust for watertight)")
    parts["counters"] = "left out: only bbh_cost counts (integrator route)"
    return parts
