"""Rendering a Mitsuba XML scene through the BBH: `render_file`, which reads the scene file
(scene_xml.SceneFile, once), resolves the accel settings and picks one of two routes:
- the shape-plugin route (scalar_* and llvm_* variants, the default; plugin_route.py): the scene
  keeps its own integrator, whatever it is, and every mesh is swapped for a `bbh` shape wrapping
  it, so Mitsuba's own integrators trace the meshes through the BBH; accel='mitsuba' renders the
  same scene over Mitsuba's own meshes (the A/B reference);
- the integrator route (cuda_* variants, where OptiX cannot call a custom shape, and whenever a
  bbh_* integrator is named; integrator_route.py): the scene's integrator (path, direct, depth,
  aov) is replaced by its bbh_ twin with the same parameters.
`integrator=` picks another integrator by name: a bbh_* one takes the integrator route, a native
one ('path') the shape-plugin route.
"""
from __future__ import annotations

from ..names import ACCELS, BUILDERS, INTEGRATORS as BBH_INTEGRATORS, SCENE_BUILDER, SCENE_TRAVERSAL, TRAVERSALS
from ..names import check_name
from ..params import check_flag
from .integrator_route import render_integrator_route
from .plugin_route import render_plugin_route
from .preflight import check_render_settings
from .scene_xml import BBH_ACCEL_PARAMS, SceneFile
from .shape_plugin import available as plugin_available, supports_variant
from .timed_render import RenderResult

DEFAULT_ACCEL_SETTINGS = {"accel": "bbh", "traversal": SCENE_TRAVERSAL, "builder": SCENE_BUILDER, "robust": False}
# How render_file's errors name its spp, seed and res arguments (preflight.check_render_settings).
_ARGUMENT_NAMES = ("spp", "--seed", "res")


def choose_route(variant: str, own_type: str | None, integrator: str | None) -> str:
    """'plugin' (Mitsuba's integrator over bbh shapes) or 'integrators' (bbh_* twins)."""
    named = integrator or own_type
    if named in BBH_INTEGRATORS:
        return "integrators"
    if not supports_variant(variant):
        return "integrators"  # cuda: OptiX cannot call the bbh shape
    ok, why = plugin_available()
    if not ok:
        raise RuntimeError(why)
    return "plugin"


def render_file(path, *, integrator=None, spp=None, res=None, variant="llvm_ad_rgb", accel=None,
                traversal=None, builder=None, robust=None, seed=0, defines=None,
                native_builtins=False, search_paths=()) -> RenderResult:
    """Renders an XML scene; see the module doc for the two routes and how the integrator is
    chosen. path: a scene file, or a scene_xml.SceneFile (files it has read are not read again;
    defines=None keeps its own). accel, traversal, builder and robust left at None take the
    scene's own bbh_* integrator parameters (if its integrator is a bbh_ one), else the defaults
    (accel bbh, builder sah, traversal wide8, robust off). spp None: the scene's sampler's
    count. native_builtins: on the plugin route, Mitsuba's built-in rectangles and cubes stay
    its own meshes. search_paths: more folders for Mitsuba's file resolver (load_scene)."""
    if robust is not None:
        robust = check_flag(robust, "robust")
    native_builtins = check_flag(native_builtins, "native_builtins")
    scene = SceneFile.of(path, defines)
    check_render_settings(spp, seed, res, _ARGUMENT_NAMES)
    scene.check_exists()
    given = {"accel": accel, "traversal": traversal, "builder": builder, "robust": robust}
    settings = scene.accel_settings(DEFAULT_ACCEL_SETTINGS, **given)
    own_type = scene.integrator[0]
    # Checked here: errors raised inside a constructor reach us wrapped by Mitsuba.
    for kind, allowed in (("accel", ACCELS), ("traversal", TRAVERSALS), ("builder", BUILDERS)):
        where = "" if given[kind] is not None else f"{scene.path}: integrator {own_type}: {kind}={settings[kind]!r}: "
        check_name(kind, settings[kind], allowed, where)
    accel, traversal, builder, robust = (settings[k] for k in BBH_ACCEL_PARAMS)
    if choose_route(variant, own_type, integrator) == "plugin":
        return render_plugin_route(scene, integrator, spp, res, variant, accel, traversal, builder, robust, seed,
                                   native_builtins, search_paths)
    return render_integrator_route(scene, integrator, spp, res, variant, accel, traversal, builder, robust, seed,
                                   search_paths)
