"""Rendering a Mitsuba XML scene through the BBH: `render_file`.

Two routes:
- the shape-plugin route (scalar_* and llvm_* variants, the default): the scene keeps its own
  integrator, whatever it is, and every mesh is swapped for a `bbh` shape wrapping it
  (scene_load.wrap_meshes), so Mitsuba's own integrators trace the meshes through the BBH;
  accel='mitsuba' renders the same scene over Mitsuba's own meshes (the A/B reference);
- the integrator route (cuda_* variants, where OptiX cannot call a custom shape, and whenever a
  bbh_* integrator is named): the scene's integrator (path, direct, depth, aov) is replaced by its
  bbh_ twin with the same parameters.
`integrator=` picks another integrator by name: a bbh_* one takes the integrator route, a native
one ('path') the shape-plugin route.
"""
from __future__ import annotations

import re
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..data import mesh_dir, missing_mesh_message, scene_dir
from ..image_marks import MARK_KEY, MARK_VALUE
from ..mesh_files import check_obj, check_ply
from ..names import ACCELS, BUILDERS, INTEGRATORS as BBH_INTEGRATORS, SCENE_BUILDER, SCENE_TRAVERSAL, TRAVERSALS
from ..names import TWINS, check_name
from ..params import check_flag, parse_bool
from .scene_files import MESH_PREFIX, find_scene_file, resolve_params, xml_defaults
from .scene_load import load_scene_edited
from .scene_parts import BBH_SHAPE_CLASS, scene_pieces
from .shape_plugin import available as plugin_available, supports_variant
from .variants import use_variant

# Mitsuba's <integer>/<float>/<boolean>/<string> elements and how to read their values.
_PARAM_TAGS = {"integer": int, "float": float, "boolean": None, "string": str}
# Parameters of a Mitsuba integrator that mean the same for its twin.
_TWIN_PARAMS = {"max_depth", "rr_depth", "hide_emitters", "emitter_samples", "bsdf_samples", "shading_samples"}
# Parameters of a bbh_* integrator in the scene that choose the accel; the scene's own values
# are used unless the caller sets them (render_file's accel/traversal/builder/robust).
BBH_ACCEL_PARAMS = ("accel", "traversal", "builder", "robust")
DEFAULT_ACCEL_SETTINGS = {"accel": "bbh", "traversal": SCENE_TRAVERSAL, "builder": SCENE_BUILDER, "robust": False}


@dataclass
class RenderResult:
    image: np.ndarray                 # float32 (H, W, C)
    channels: list
    seconds: float                    # mi.render, wall clock (kernels synchronised)
    rays: int | None                  # rays traced (None for Mitsuba's native integrators)
    parts: dict
    integrator: str
    variant: str = ""
    timings: dict = field(default_factory=dict)
    meshes_wrapped: int | None = None  # plugin route: meshes swapped for bbh shapes (None: integrator route)

    def to_dict(self) -> dict:
        return {"integrator": self.integrator, "variant": self.variant, "shape": list(self.image.shape),
                "channels": self.channels, "seconds": self.seconds, "rays": self.rays, "parts": self.parts,
                "timings": self.timings, "meshes_wrapped": self.meshes_wrapped}


def _read_param(tag: str, name: str, text: str, itype: str):
    where = f"integrator {itype}: parameter"
    if tag == "boolean" or (tag == "string" and name == "robust"):
        return parse_bool(text, name, where)
    try:
        return _PARAM_TAGS[tag](text)
    except ValueError:
        raise ValueError(f"{where} {name}={text!r}: expected an {tag}") from None


def scene_root(path: Path):
    """The XML root of a scene file, with clear errors for what is not a Mitsuba scene."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise ValueError(f"{path}: not a Mitsuba XML scene (XML error: {e})") from None
    if root.tag != "scene":
        raise ValueError(f"{path}: the XML root element is <{root.tag}>, a Mitsuba scene file needs <scene>")
    return root


def scene_integrator(path: Path, defines: dict, accel_params: bool = False) -> tuple[str | None, dict]:
    """The top-level <integrator> of the XML file: its type and plain parameters (defines resolved).
    With accel_params, the bbh_* accel settings (BBH_ACCEL_PARAMS) it sets, instead."""
    root = scene_root(path)
    values = {**xml_defaults(root), **{k: str(v) for k, v in defines.items()}}
    node = root.find("integrator")
    if node is None:
        return None, {}
    itype = resolve_params(node.get("type", ""), values)
    wanted = set(BBH_ACCEL_PARAMS) if accel_params else _TWIN_PARAMS
    params = {}
    for child in node:
        if child.tag in _PARAM_TAGS and child.get("name") in wanted:
            name = child.get("name")
            try:
                params[name] = _read_param(child.tag, name, resolve_params(child.get("value", ""), values), itype)
            except ValueError as e:
                raise ValueError(f"{path}: {e}") from None
    return itype, params


def resolve_accel_settings(path: Path, defines: dict, **given) -> dict:
    """accel/traversal/builder/robust: the caller's value where it is not None, else the scene's
    own bbh_* integrator parameter, else the default (DEFAULT_ACCEL_SETTINGS)."""
    own_type, own = scene_integrator(path, defines, accel_params=True)
    scene = own if own_type in BBH_INTEGRATORS else {}
    out = {}
    for k in BBH_ACCEL_PARAMS:
        out[k] = given.get(k) if given.get(k) is not None else scene.get(k, DEFAULT_ACCEL_SETTINGS[k])
    return out


def included_files(path: Path) -> list[Path]:
    """The scene file and every file it <include>s, recursively (each resolved beside the file
    that names it, else beside the scene, as Mitsuba's parser finds them; missing ones left out:
    Mitsuba names them)."""
    path = Path(path)
    out, todo = [], [path]
    while todo:
        f = todo.pop(0)
        if f in out or not f.is_file():
            continue
        out.append(f)
        try:
            root = ET.parse(f).getroot()
        except ET.ParseError:
            continue
        for inc in root.iter("include"):
            name = inc.get("filename", "")
            for base in (f.parent, path.parent):
                if (base / name).is_file():
                    todo.append(base / name)
                    break
    return out


def uses_define(path: Path, name: str) -> bool:
    """Whether the scene, or a file it includes, reads $name."""
    pattern = re.compile(r"\$" + re.escape(name) + r"\b")
    return any(pattern.search(f.read_text(errors="replace")) for f in included_files(path))


def load_scene(path, variant="llvm_ad_rgb", defines=None, res=None, spp=None, bbh_shapes=None,
               for_integrators=True, keep_builtin=False, search_paths=(), group_meshes=True):
    """Loads an XML scene (Mitsuba's own errors pass through unchanged). res: film width (height
    keeps the aspect ratio) or (width, height); spp: the sampler's count; bbh_shapes: None keeps
    Mitsuba's meshes, a dict of bbh shape parameters wraps every mesh in a bbh shape.
    for_integrators: the scene is for the bbh_* integrators (which refuse instances and media).
    search_paths: more folders for Mitsuba's file resolver (after the scene's own folder), such as
    the `common/` folder of Mitsuba's render-test scenes. group_meshes: the bbh shapes of the
    scene are traced through one group BBH (scene_load.group_wrappers)."""
    for_integrators = check_flag(for_integrators, "for_integrators")
    group_meshes = check_flag(group_meshes, "group_meshes")
    keep_builtin = check_flag(keep_builtin, "keep_builtin")
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path} is a directory, not a scene file")
    if not path.is_file():
        raise FileNotFoundError(f"scene file not found: {path}")
    scene_root(path)
    params = {k: str(v) for k, v in (defines or {}).items()}
    for name in params:
        if not uses_define(path, name):
            raise ValueError(f"-D {name}: the scene uses no parameter ${name}")
    search_paths = [Path(f) for f in search_paths or ()]
    _check_meshes_exist(path, params, search_paths)
    mi = use_variant(variant, batch=for_integrators)
    _add_search_paths(mi)
    scene, edits = load_scene_edited(mi, path, variant, params, res=res, spp=spp, bbh_shapes=bbh_shapes,
                                     keep_builtin=keep_builtin, search_paths=search_paths, group_meshes=group_meshes)
    if not scene.sensors():
        raise ValueError(f"{path}: the scene has no <sensor> (a camera is needed to render it)")
    if for_integrators:
        try:
            scene_pieces(scene)  # refuses instancing, media and curves here, before mi.render wraps the error
        except ValueError as e:
            raise ValueError(f"{path}: {e}") from None
    return mi, scene, edits


def _check_meshes_exist(path: Path, defines: dict, search_paths=()) -> None:
    """Names a missing mesh file before Mitsuba's loader does (with a hint where meshes come from).
    The scene's own <path> folders and search_paths are looked in too, as Mitsuba's resolver does."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise ValueError(f"{path}: XML error: {e}") from None
    values = {**xml_defaults(root), **defines}
    folders = [path.parent / resolve_params(p.get("value", ""), values) for p in root.findall("path")]
    folders += list(search_paths)
    for shape in root.iter("shape"):
        for s in shape.findall("string"):
            if s.get("name") == "filename":
                rel = resolve_params(s.get("value", ""), values)
                f = find_scene_file(path, rel, folders)
                if f is None:
                    f = path.parent / rel
                    hint = ""
                    if Path(rel).parts[:1] == (MESH_PREFIX,):
                        hint = f" (nor {mesh_dir() / Path(*Path(rel).parts[1:])}): " + \
                            missing_mesh_message(Path(rel).name)
                    raise FileNotFoundError(f"{path}: shape '{shape.get('id', shape.get('type'))}' refers to "
                                            f"missing mesh file {f}{hint}")
                # Mitsuba's own errors for these files hide the cause (its "invalid PLY header"
                # quotes the file's bytes, which are not UTF-8, and is lost on the way to Python;
                # a PLY without faces fails in a Dr.Jit kernel): checked here instead.
                check = {"ply": check_ply, "obj": check_obj}.get(resolve_params(shape.get("type", ""), values))
                if check is not None:
                    try:
                        check(f)
                    except ValueError as e:
                        raise ValueError(f"{path}: shape '{shape.get('id', shape.get('type'))}': {e}") from None


def _mesh_root() -> Path:
    """A folder holding meshes/ = the mesh folder (a link in a temporary folder where the mesh
    folder has another name), for Mitsuba's file resolver."""
    folder = mesh_dir().resolve()
    if folder.name == MESH_PREFIX:
        return folder.parent
    import hashlib
    import tempfile

    root = Path(tempfile.gettempdir()) / f"bbh-mesh-root-{hashlib.sha1(str(folder).encode()).hexdigest()[:12]}"
    link = root / MESH_PREFIX
    if not (link.is_symlink() and link.resolve() == folder):
        root.mkdir(parents=True, exist_ok=True)
        if link.is_symlink() or link.exists():
            link.unlink()
        link.symlink_to(folder, target_is_directory=True)
    return root


_ADDED_PATHS: set = set()  # the folders _add_search_paths put into Mitsuba's file resolver


def _add_search_paths(mi) -> None:
    """Puts the mesh folder's root and the project scenes' folder at the end of Mitsuba's file
    resolver (after the scene's own folder, which load_file puts first); folders added for an
    earlier mesh folder are taken out, so the current one wins."""
    fr = mi.file_resolver()
    wanted = list(dict.fromkeys(str(f) for f in (_mesh_root(), scene_dir()) if f.is_dir()))
    entries = [str(fr[i]) for i in range(len(fr))]
    if [e for e in entries if e in _ADDED_PATHS] == wanted and entries[-len(wanted):] == wanted:
        return
    keep = [e for e in entries if e not in _ADDED_PATHS]
    fr.clear()
    for e in keep + wanted:
        fr.append(e)
    _ADDED_PATHS.update(wanted)


def make_integrator(mi, name: str, params: dict, accel="bbh", traversal=SCENE_TRAVERSAL, builder=SCENE_BUILDER,
                    robust=False):
    d = {"type": name, **params}
    if name in BBH_INTEGRATORS:
        d.update(accel=accel, traversal=traversal, builder=builder, robust=check_flag(robust, "robust"))
    return mi.load_dict(d)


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
    chosen. accel, traversal, builder and robust left at None take the scene's own bbh_*
    integrator parameters (if its integrator is a bbh_ one), else the defaults (accel bbh, builder
    sah, traversal wide8, robust off). spp None: the scene's sampler's count. native_builtins: on
    the plugin route, Mitsuba's built-in rectangles and cubes stay its own meshes. search_paths:
    more folders for Mitsuba's file resolver (load_scene)."""
    from .preflight import check_seed, check_spp

    if robust is not None:
        robust = check_flag(robust, "robust")
    native_builtins = check_flag(native_builtins, "native_builtins")
    path = Path(path)
    check_spp(spp, "spp")
    check_seed(seed)
    if res is not None and int(res) < 1:
        raise ValueError(f"res must be at least 1, got {res}")
    if path.is_dir():
        raise ValueError(f"{path} is a directory, not a scene file")
    if not path.is_file():
        raise FileNotFoundError(f"scene file not found: {path}")
    given = {"accel": accel, "traversal": traversal, "builder": builder, "robust": robust}
    settings = resolve_accel_settings(path, defines or {}, **given)
    own_type, own_params = scene_integrator(path, defines or {})
    # Checked here: errors raised inside a constructor reach us wrapped by Mitsuba.
    for kind, allowed in (("accel", ACCELS), ("traversal", TRAVERSALS), ("builder", BUILDERS)):
        where = "" if given[kind] is not None else f"{path}: integrator {own_type}: {kind}={settings[kind]!r}: "
        check_name(kind, settings[kind], allowed, where)
    accel, traversal, builder, robust = (settings[k] for k in BBH_ACCEL_PARAMS)
    if choose_route(variant, own_type, integrator) == "plugin":
        return _render_plugin_route(path, integrator, own_type, own_params, spp, res, variant, accel, traversal,
                                    builder, robust, seed, defines, native_builtins, search_paths)
    return _render_integrator_route(path, integrator, own_type, own_params, spp, res, variant, accel, traversal,
                                    builder, robust, seed, defines, search_paths)


def carried_params(name: str, own_params: dict) -> dict:
    """The scene's own integrator settings that mean the same for another integrator `name`."""
    if name in ("bbh_depth", "bbh_aov", "bbh_cost", "depth", "aov"):
        return {}
    if name in ("bbh_direct", "direct"):
        return {k: v for k, v in own_params.items() if k in ("emitter_samples", "bsdf_samples",
                                                             "shading_samples", "hide_emitters")}
    return {k: v for k, v in own_params.items() if k in ("max_depth", "rr_depth", "hide_emitters")}


def _timed_render(mi, scene, integrator, seed, spp, name):
    """The render's image and wall-clock seconds. More than one pass only where one would not fit
    in memory (preflight.check_render_size): independent seeds, averaged by sample counts."""
    import drjit as dr

    from .preflight import check_render_size

    passes = check_render_size(scene.sensors()[0], spp, name)  # refuses spp 0 and renders that cannot fit
    dr.sync_thread()
    start = time.perf_counter()
    image = None
    for k, pass_spp in enumerate(passes):
        img = mi.render(scene, integrator=integrator, spp=int(pass_spp), seed=int(seed) + k)
        dr.eval(img)
        dr.sync_thread()
        part = np.array(img, dtype=np.float32)
        del img
        if len(passes) > 1:
            part *= np.float32(pass_spp / sum(passes))
        image = part if image is None else image + part
    seconds = time.perf_counter() - start
    return (image[..., None] if image.ndim == 2 else image), seconds


def _render_plugin_route(path, integrator, own_type, own_params, spp, res, variant, accel, traversal, builder,
                         robust, seed, defines, native_builtins=False, search_paths=()) -> RenderResult:
    shapes = {"builder": builder, "traversal": traversal, "robust": bool(robust)} if accel == "bbh" else None
    mi, scene, edits = load_scene(path, variant, defines, res, spp, bbh_shapes=shapes, for_integrators=False,
                                  keep_builtin=native_builtins, search_paths=search_paths)
    if (integrator is None or integrator == own_type) and scene.integrator() is not None:
        integ = scene.integrator()
    elif integrator is None:
        integ = mi.load_dict({"type": "path"})  # what mi.load_file gives a scene without one
    else:
        integ = mi.load_dict({"type": integrator, **carried_params(integrator, own_params)})
    name = integrator or own_type or "path"
    image, seconds = _timed_render(mi, scene, integ, seed, spp, name)
    channels = _channel_names(scene.sensors()[0].film(), image.shape[-1])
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
                   if edits.grouped else "")
        parts["mesh BBH"] = (f"used: {len(edits.wrapped)} bbh shapes wrapping {edits.mesh_count} meshes "
                             f"({tris} triangles), builder {builder}, traversal {traversal}{grouped}")
    elif not edits.own_bbh:
        parts["mesh BBH"] = "left out: the scene has no meshes"
    if edits.own_bbh:
        own = (f"kept as written: {len(edits.own_bbh)} ({', '.join(edits.own_bbh)}), traced by the BBH with "
               "their own parameters")
        if accel != "bbh":
            own += " (accel=mitsuba leaves the scene's own bbh shapes as they are)"
        parts["scene's bbh shapes"] = own
    from .scene_load import MERGEABLE_PLUGINS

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


def _render_integrator_route(path, integrator, own_type, own_params, spp, res, variant, accel, traversal, builder,
                             robust, seed, defines, search_paths=()) -> RenderResult:
    if integrator is None:
        if own_type in BBH_INTEGRATORS:
            name = own_type
        elif own_type in TWINS:
            name = TWINS[own_type]
        elif own_type is None:
            name = "bbh_path"
        else:
            raise ValueError(f"{path}: the scene's integrator '{own_type}' has no bbh_ twin for the {variant} "
                             f"variant (twins exist for {', '.join(TWINS)}); pick one with integrator=")
        params = own_params
    else:
        name = integrator
        params = carried_params(name, own_params)
    if name == "bbh_cost" and accel != "bbh":
        raise ValueError("bbh_cost counts the BBH's own box and triangle tests: it needs accel='bbh'")
    mi, scene, _ = load_scene(path, variant, defines, res, spp, search_paths=search_paths)
    integ = make_integrator(mi, name, params, accel, traversal, builder, robust)
    image, seconds = _timed_render(mi, scene, integ, seed, spp, name)
    channels = _channel_names(scene.sensors()[0].film(), image.shape[-1])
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


def _channel_names(film, count: int) -> list:
    try:
        names = [f.name for f in film.bitmap().struct_()]  # the developed film's channels
    except Exception:
        names = []
    if len(names) != count:
        names = (["R", "G", "B", "A"] + [f"ch{i}" for i in range(4, count)])[:count]
    return names


def write_outputs(result: RenderResult, exr_path, png_path=None):
    """The image as EXR (all channels, float32) and, tonemapped (sRGB, clipped), as PNG; both
    carry bbh's mark (bbh.image_marks), which tells a later `bbh render` it may replace them."""
    import mitsuba as mi

    exr_path = Path(exr_path)
    exr_path.parent.mkdir(parents=True, exist_ok=True)
    bmp = mi.Bitmap(result.image, mi.Bitmap.PixelFormat.MultiChannel, result.channels)
    bmp.metadata()[MARK_KEY] = MARK_VALUE
    bmp.write(str(exr_path))
    png_path = Path(png_path) if png_path else exr_path.with_suffix(".png")
    image = result.image
    if image.shape[-1] < 3:  # mono variants (and mono + alpha): grey in all three channels
        image = np.repeat(image[..., :1], 3, axis=-1)
    write_png(image[..., :3], png_path)
    return exr_path, png_path


def tonemap_srgb(rgb: np.ndarray) -> np.ndarray:
    """Linear RGB to display sRGB in [0, 1] (clipped; NaN black, inf white)."""
    x = np.clip(np.nan_to_num(np.asarray(rgb, np.float64), nan=0.0, posinf=1.0), 0.0, None)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return np.clip(srgb, 0, 1)


def write_png(rgb: np.ndarray, path) -> Path:
    import matplotlib.image as mpimg

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mpimg.imsave(str(path), tonemap_srgb(rgb), metadata={MARK_KEY: MARK_VALUE})
    return path
