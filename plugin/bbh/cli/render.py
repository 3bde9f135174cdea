"""`bbh render`: renders a Mitsuba XML scene through the BBH integrators."""
from __future__ import annotations

import argparse
import os
from pathlib import Path

from ..image_marks import written_by_bbh
from ..names import ACCELS, BUILDERS, INTEGRATORS, SCENE_BUILDER, SCENE_TRAVERSAL, TRAVERSALS
from ..paths import check_utf8_path
from .output import emit_json, format_table



def parse_defines(items) -> dict:
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep or not name or not name.isidentifier():
            raise ValueError(f"-D expects name=value, got '{item}'")
        out[name] = value
    return out


def add_common_render_args(p) -> None:
    p.add_argument("scene", type=Path, help="Mitsuba XML scene file")
    p.add_argument("--spp", type=int, default=None, help="samples per pixel (default: the scene's)")
    p.add_argument("--res", type=int, default=None,
                   help="image width; the height keeps the film's aspect ratio (any film, $res or not)")
    p.add_argument("--variant", default="llvm_ad_rgb",
                   help="Mitsuba variant: scalar_*/llvm_* (bbh shapes) or cuda_* (bbh_* integrators)")
    p.add_argument("--traversal", default=None, choices=list(TRAVERSALS),
                   help=f"BBH traversal (default: the scene's bbh_* integrator's, else {SCENE_TRAVERSAL})")
    p.add_argument("--builder", default=None, choices=list(BUILDERS),
                   help=f"BBH builder (default: the scene's bbh_* integrator's, else {SCENE_BUILDER})")
    p.add_argument("--robust", action=argparse.BooleanOptionalAction, default=None,
                   help="watertight triangle test, conservative boxes (default: the scene's bbh_* integrator's, "
                        "else off)")
    p.add_argument("--seed", type=int, default=0, help="sampler seed")
    p.add_argument("-D", dest="defines", action="append", metavar="NAME=VALUE",
                   help="set a scene parameter ($NAME in the XML); repeatable")
    p.add_argument("--json", action="store_true", help="machine-readable output")


def register(sub) -> None:
    p = sub.add_parser(
        "render", help="render a Mitsuba XML scene through the BBH",
        description="Loads a Mitsuba 3 XML scene and renders it through the BBH. In scalar_* and llvm_* "
                    "variants the scene keeps its own integrator, whatever it is (path, volpath, prb, "
                    "direct_projective, ...), and every mesh is swapped for a `bbh` shape (the C++ shape plugin) "
                    "wrapping it, so Mitsuba's own integrator traces the meshes through the BBH; --accel mitsuba "
                    "renders the same scene over Mitsuba's own meshes. In cuda_* variants (Mitsuba's OptiX "
                    "pipeline cannot call a custom shape) and with --integrator bbh_*, the scene's integrator is "
                    "replaced by its bbh_ twin (path -> bbh_path, direct -> bbh_direct, depth -> bbh_depth, "
                    "aov -> bbh_aov), every ray traced by the BBH. Writes an EXR (all channels) and a tonemapped "
                    "sRGB PNG beside it; prints the render time and which parts the render used or left out.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_common_render_args(p)
    p.add_argument("-o", "--output", type=Path, default=None,
                   help="output EXR (default: out/<scene>.exr); the PNG goes beside it. Never a file the scene "
                        "reads; an existing PNG (or, without -o, EXR) is replaced only if bbh wrote it")
    p.add_argument("--force", action="store_true",
                   help="replace an existing PNG (or default EXR) that bbh did not write (files the scene reads "
                        "are refused even so)")
    p.add_argument("--accel", default=None, choices=list(ACCELS),
                   help="who traces the meshes: the BBH (bbh shapes / bbh_* integrators) or Mitsuba's own Embree "
                        "(default: the scene's bbh_* integrator's, else bbh)")
    p.add_argument("--integrator", default=None, metavar="NAME",
                   help="integrator instead of the scene's own: a bbh_* one (" + ", ".join(INTEGRATORS) +
                        ") takes the integrator route; any Mitsuba integrator (path, volpath, prb, ...) renders "
                        "over bbh shapes")
    p.add_argument("--native-builtins", action="store_true",
                   help="leave Mitsuba's built-in rectangle and cube meshes (2 and 12 triangles) to its own Embree "
                        "triangles instead of wrapping them in bbh shapes (faster: a callback per tiny shape costs "
                        "more than the BBH saves)")
    p.set_defaults(func=run)


def check_scene_path(scene: Path) -> None:
    """The scene and the mesh folder Mitsuba's resolver is given: UTF-8 names (bbh.paths)."""
    from ..data import MESH_DIR_ENV, MESH_OPTION, mesh_dir

    check_utf8_path(scene, "scene")
    check_utf8_path(mesh_dir(), f"the mesh folder ({MESH_OPTION} / ${MESH_DIR_ENV})")


def check_output_path(out: Path, option: str = "-o", scene=None, defines: dict | None = None,
                      named: bool = True, force: bool = False) -> None:
    """An EXR path that can be written: the PNG goes beside it. With the scene (a path, or a
    bbh.mitsuba.scene_xml.SceneFile): neither file is one the scene reads (symlinks and hard
    links followed), and an existing PNG (and, unless the user named it, EXR) must carry bbh's
    mark (bbh.image_marks) or --force."""
    check_utf8_path(out, option)
    if out.suffix.lower() != ".exr":
        raise ValueError(f"{option} {out}: the output must be an .exr file (the PNG is written beside it)")
    if out.is_dir():
        raise ValueError(f"{option} {out}: is a directory")
    for parent in [out.parent, *out.parent.parents]:
        if parent.exists():
            if not parent.is_dir():
                raise ValueError(f"{option} {out}: {parent} is a file, not a folder")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise ValueError(f"{option} {out}: folder {parent} is not writable")
            break
    png = out.with_suffix(".png")
    for f in (out, png):
        if f.exists() and not os.access(f, os.W_OK):
            raise ValueError(f"{option} {out}: {f} exists and is not writable")
    if scene is not None:
        from ..mitsuba.scene_files import read_by_scene  # (bbh.mitsuba imports Mitsuba)
        from ..mitsuba.scene_xml import SceneFile

        inputs = SceneFile.of(scene, defines).inputs
        for f in (out, png):
            why = read_by_scene(f, inputs)
            if why is not None:
                real = os.path.realpath(f)
                alias = f" (that is {real})" if real != os.path.abspath(f) else ""
                raise ValueError(f"{option} {out}: the scene reads {f}{alias}: {why}; a render must not overwrite "
                                 "its own input: choose another output")
    for f, may_replace in ((out, named), (png, False)):
        if f.is_dir():
            raise ValueError(f"{option} {out}: {f} is a directory")
        if f.exists() and not may_replace and not force and not written_by_bbh(f):
            raise ValueError(f"{option} {out}: {f} exists and was not written by bbh (it has no bbh mark); "
                             "move it, choose another output, or pass --force to replace it")


def run(args) -> int:
    from tqdm import tqdm

    from ..mitsuba.image_files import write_outputs
    from ..mitsuba.preflight import check_render_settings
    from ..mitsuba.render import render_file
    from ..mitsuba.scene_xml import SceneFile

    check_render_settings(args.spp, args.seed, args.res)
    check_scene_path(args.scene)
    scene = SceneFile(args.scene, parse_defines(args.defines))  # read once, by the checks and the render
    out = args.output or Path("out") / (args.scene.stem + ".exr")
    check_output_path(out, scene=scene, named=args.output is not None, force=args.force)
    with tqdm(total=2, desc=f"render {args.scene.name}", unit="step", disable=args.json) as bar:
        bar.set_postfix_str("loading and rendering")
        result = render_file(scene, integrator=args.integrator, spp=args.spp, res=args.res,
                             variant=args.variant, accel=args.accel, traversal=args.traversal,
                             builder=args.builder, robust=args.robust, seed=args.seed,
                             native_builtins=args.native_builtins)
        bar.update(1)
        bar.set_postfix_str("writing")
        exr, png = write_outputs(result, out)
        bar.update(1)
    if args.json:
        emit_json(dict(result.to_dict(), exr=str(exr), png=str(png)))
        return 0
    h, w, c = result.image.shape
    print(f"{args.scene}: {result.integrator} ({result.variant}), {w}x{h}, channels {', '.join(result.channels)}")
    t = result.timings
    rows = [["render time", f"{result.seconds:.3f} s"]]
    if result.rays is not None:
        rows.append(["rays traced", f"{result.rays:,}"])
    if "closest_rays" in t:  # the integrator route counts its own rays
        rows += [["  closest-hit rays", f"{t['closest_rays']:,}"], ["  shadow rays (any-hit)", f"{t['shadow_rays']:,}"],
                 ["  tracing", f"{t['trace_seconds']:.3f} s"], ["  Dr.Jit kernels (shading)", f"{t['eval_seconds']:.3f} s"],
                 ["  hits to Mitsuba (glue)", f"{t['convert_seconds']:.3f} s"]]
    print(format_table(["", "value"], rows))
    print()
    print(format_table(["part", "used / left out"], [[k, v] for k, v in result.parts.items()]))
    print(f"\nwrote {exr} and {png}")
    return 0
