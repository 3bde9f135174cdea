"""Rendering a Mitsuba XML scene through the BBH integrators: `render_file`.

The scene's own integrator (path, direct, depth, aov) is replaced by its bbh_ twin with the same
parameters; `integrator=` picks another one by name, including Mitsuba's native ones ('path')
for comparisons.
"""
from __future__ import annotations

import re
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core import SCENE_BUILDER, SCENE_TRAVERSAL
from ..params import parse_bool
from .scene_parts import scene_pieces

# The scene's integrator -> its twin; parameters copied over.
TWINS = {"path": "bbh_path", "direct": "bbh_direct", "depth": "bbh_depth", "aov": "bbh_aov"}
BBH_INTEGRATORS = ("bbh_path", "bbh_direct", "bbh_depth", "bbh_aov", "bbh_cost")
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

    def to_dict(self) -> dict:
        return {"integrator": self.integrator, "variant": self.variant, "shape": list(self.image.shape),
                "channels": self.channels, "seconds": self.seconds, "rays": self.rays, "parts": self.parts,
                "timings": self.timings}


def _mitsuba(variant: str):
    from .._llvm import configure_llvm

    configure_llvm()
    import mitsuba as mi

    if variant.startswith("scalar"):
        raise ValueError(f"variant '{variant}': the BBH traces batches of rays; a scalar variant traces one ray "
                         "at a time and cannot call it. Use llvm_ad_rgb (or another llvm_/cuda_ variant)")
    if variant not in mi.variants():
        raise ValueError(f"unknown Mitsuba variant '{variant}' (available: {', '.join(mi.variants())})")
    if mi.variant() != variant:
        try:
            mi.set_variant(variant)
        except (ImportError, RuntimeError) as e:
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise ValueError(f"variant '{variant}' cannot be used on this machine ({first})") from e
    from . import register

    register()
    return mi


def _xml_defaults(root) -> dict:
    return {d.get("name"): d.get("value") for d in root.findall("default")}


def _resolve(value: str, values: dict) -> str:
    return re.sub(r"\$(\w+)", lambda m: str(values.get(m.group(1), m.group(0))), value)


def _read_param(tag: str, name: str, text: str, itype: str):
    where = f"integrator {itype}: parameter"
    if tag == "boolean" or (tag == "string" and name == "robust"):
        return parse_bool(text, name, where)
    try:
        return _PARAM_TAGS[tag](text)
    except ValueError:
        raise ValueError(f"{where} {name}={text!r}: expected an {tag}") from None


def scene_integrator(path: Path, defines: dict, accel_params: bool = False) -> tuple[str | None, dict]:
    """The top-level <integrator> of the XML file: its type and plain parameters (defines resolved).
    With accel_params, the bbh_* accel settings (BBH_ACCEL_PARAMS) it sets, instead."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise ValueError(f"{path}: XML error: {e}") from None
    values = {**_xml_defaults(root), **{k: str(v) for k, v in defines.items()}}
    node = root.find("integrator")
    if node is None:
        return None, {}
    itype = _resolve(node.get("type", ""), values)
    wanted = set(BBH_ACCEL_PARAMS) if accel_params else _TWIN_PARAMS
    params = {}
    for child in node:
        if child.tag in _PARAM_TAGS and child.get("name") in wanted:
            name = child.get("name")
            params[name] = _read_param(child.tag, name, _resolve(child.get("value", ""), values), itype)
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


def uses_define(path: Path, name: str) -> bool:
    return re.search(r"\$" + re.escape(name) + r"\b", Path(path).read_text()) is not None


def load_scene(path, variant="llvm_ad_rgb", defines=None, res=None):
    """Loads an XML scene (Mitsuba's own errors pass through unchanged); res sets $res."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path} is a directory, not a scene file")
    if not path.is_file():
        raise FileNotFoundError(f"scene file not found: {path}")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise ValueError(f"{path}: not a Mitsuba XML scene (XML error: {e})") from None
    if root.tag != "scene":
        raise ValueError(f"{path}: the XML root element is <{root.tag}>, a Mitsuba scene file needs <scene>")
    params = {k: str(v) for k, v in (defines or {}).items()}
    for name in params:
        if not uses_define(path, name):
            raise ValueError(f"-D {name}: the scene uses no parameter ${name}")
    if res is not None:
        if not uses_define(path, "res"):
            raise ValueError(f"{path}: --res needs a film sized by $res (<integer name=\"width\" value=\"$res\"/>)")
        params["res"] = str(int(res))
    _check_meshes_exist(path, params)
    mi = _mitsuba(variant)
    scene = mi.load_file(str(path), **params)
    if not scene.sensors():
        raise ValueError(f"{path}: the scene has no <sensor> (a camera is needed to render it)")
    scene_pieces(scene)  # refuses instancing and media here, before mi.render wraps the error
    return mi, scene


def _check_meshes_exist(path: Path, defines: dict) -> None:
    """Names a missing mesh file before Mitsuba's loader does (with a hint where meshes come from)."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise ValueError(f"{path}: XML error: {e}") from None
    values = {**_xml_defaults(root), **defines}
    for shape in root.iter("shape"):
        for s in shape.findall("string"):
            if s.get("name") == "filename":
                f = path.parent / _resolve(s.get("value", ""), values)
                if not f.is_file():
                    hint = (" (project meshes: cp ../shared/meshes/* scenes/meshes/, see scenes/meshes/README.md)"
                            if "meshes" in f.parts else "")
                    raise FileNotFoundError(f"{path}: shape '{shape.get('id', shape.get('type'))}' refers to "
                                            f"missing mesh file {f}{hint}")
                if shape.get("type") == "ply":
                    # Mitsuba's "invalid PLY header" is lost on the way to Python (its message
                    # quotes the file's bytes, which are not UTF-8): checked here instead.
                    with open(f, "rb") as fh:
                        head = fh.read(4)
                    if head.rstrip(b"\r\n") != b"ply" and not head.startswith(b"ply\n") and \
                            not head.startswith(b"ply\r"):
                        raise ValueError(f"{path}: shape '{shape.get('id', 'ply')}': {f}: invalid PLY header "
                                         "(the file does not start with 'ply')")


def make_integrator(mi, name: str, params: dict, accel="bbh", traversal=SCENE_TRAVERSAL, builder=SCENE_BUILDER,
                    robust=False):
    d = {"type": name, **params}
    if name in BBH_INTEGRATORS:
        d.update(accel=accel, traversal=traversal, builder=builder, robust=bool(robust))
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


def render_file(path, *, integrator=None, spp=None, res=None, variant="llvm_ad_rgb", accel=None,
                traversal=None, builder=None, robust=None, seed=0, defines=None) -> RenderResult:
    """Renders an XML scene; see the module doc for how the integrator is chosen. accel,
    traversal, builder and robust left at None take the scene's own bbh_* integrator parameters
    (if its integrator is a bbh_ one), else the defaults (accel bbh, builder sah, traversal wide,
    robust off). spp None: the scene's sampler's count."""
    import drjit as dr

    from .preflight import check_render_size, check_seed, check_spp

    path = Path(path)
    check_spp(spp, "spp")
    check_seed(seed)
    if res is not None and int(res) < 1:
        raise ValueError(f"res must be at least 1, got {res}")
    mi, scene = load_scene(path, variant, defines, res)
    settings = resolve_accel_settings(path, defines or {}, accel=accel, traversal=traversal, builder=builder,
                                      robust=robust)
    accel, traversal, builder, robust = (settings[k] for k in BBH_ACCEL_PARAMS)
    own_type, own_params = scene_integrator(path, defines or {})
    if integrator is None:
        if own_type in BBH_INTEGRATORS:
            name = own_type
        elif own_type in TWINS:
            name = TWINS[own_type]
        elif own_type is None:
            name = "bbh_path"
        else:
            raise ValueError(f"{path}: the scene's integrator '{own_type}' has no bbh_ twin "
                             f"(twins exist for {', '.join(TWINS)}); pick one with integrator=")
        params = own_params
    else:
        name = integrator
        # The scene's own path-length settings carry over to whatever integrator is asked for.
        params = {k: v for k, v in own_params.items() if k in ("max_depth", "rr_depth", "hide_emitters")}
        if name in ("bbh_depth", "bbh_aov", "bbh_cost", "depth", "aov"):
            params = {}
        if name in ("bbh_direct", "direct"):
            params = {k: v for k, v in own_params.items() if k in ("emitter_samples", "bsdf_samples",
                                                                   "shading_samples", "hide_emitters")}
    from ..core import BUILDERS, TRAVERSALS

    # Checked here: errors raised inside an integrator's constructor reach us wrapped by Mitsuba.
    if accel not in ("bbh", "mitsuba"):
        raise ValueError(f"unknown accel '{accel}' (expected 'bbh' or 'mitsuba')")
    if traversal not in TRAVERSALS:
        raise ValueError(f"unknown traversal '{traversal}' (expected one of {', '.join(TRAVERSALS)})")
    if builder not in BUILDERS:
        raise ValueError(f"unknown builder '{builder}' (expected one of {', '.join(BUILDERS)})")
    if name == "bbh_cost" and accel != "bbh":
        raise ValueError("bbh_cost counts the BBH's own box and triangle tests: it needs accel='bbh'")
    integ = make_integrator(mi, name, params, accel, traversal, builder, robust)
    sensor = scene.sensors()[0]
    passes = check_render_size(sensor, spp, name)  # refuses spp 0 and renders that cannot fit
    dr.sync_thread()
    start = time.perf_counter()
    image = None
    for k, pass_spp in enumerate(passes):
        # More than one pass only where one would not fit in memory: independent seeds, the
        # images averaged by their sample counts.
        img = mi.render(scene, integrator=integ, spp=int(pass_spp), seed=int(seed) + k)
        dr.eval(img)
        dr.sync_thread()
        part = np.array(img, dtype=np.float32)
        del img
        if len(passes) > 1:
            part *= np.float32(pass_spp / sum(passes))
        image = part if image is None else image + part
    seconds = time.perf_counter() - start
    if image.ndim == 2:
        image = image[..., None]
    channels = _channel_names(sensor.film(), image.shape[-1])
    acc = getattr(integ, "_accel", None)
    timings = {}
    rays = None
    if acc is not None:
        rays = acc.stats.rays
        timings = acc.stats.to_dict()
        timings["build_seconds"] = getattr(acc, "build_seconds", 0.0)
    return RenderResult(image=image, channels=channels, seconds=seconds, rays=rays,
                        parts=parts_report(integ, name, accel), integrator=name, variant=variant, timings=timings)


def _channel_names(film, count: int) -> list:
    try:
        names = [f.name for f in film.bitmap().struct_()]  # the developed film's channels
    except Exception:
        names = []
    if len(names) != count:
        names = (["R", "G", "B", "A"] + [f"ch{i}" for i in range(4, count)])[:count]
    return names


def write_outputs(result: RenderResult, exr_path, png_path=None):
    """The image as EXR (all channels, float32) and, tonemapped (sRGB, clipped), as PNG."""
    import mitsuba as mi

    exr_path = Path(exr_path)
    exr_path.parent.mkdir(parents=True, exist_ok=True)
    bmp = mi.Bitmap(result.image, mi.Bitmap.PixelFormat.MultiChannel, result.channels)
    bmp.write(str(exr_path))
    png_path = Path(png_path) if png_path else exr_path.with_suffix(".png")
    image = result.image
    if image.shape[-1] < 3:  # mono variants (and mono + alpha): grey in all three channels
        image = np.repeat(image[..., :1], 3, axis=-1)
    write_png(image[..., :3], png_path)
    return exr_path, png_path


def write_png(rgb: np.ndarray, path) -> Path:
    import matplotlib.image as mpimg

    x = np.clip(np.nan_to_num(rgb.astype(np.float64), nan=0.0, posinf=1.0), 0.0, None)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mpimg.imsave(str(path), np.clip(srgb, 0, 1))
    return path
