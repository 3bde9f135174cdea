"""The plugin benchmark: each scene's own integrator over `bbh` shapes against over Mitsuba's
meshes, scene by scene, in one run (llvm_ad_rgb; the shape-plugin route of `bbh render`):

    python -m bbh.comparisons.plugin_benchmark [--scenes NAME,...] [--repeats 3] [--json]
    python -m bbh.comparisons.plugin_benchmark --profile bbh|mesh [--scenes ...] [--repeats N]

Scenes (camera rays and short rays, where Embree's own triangle packets are cheapest, and many
meshes, where every entry into a `bbh` shape's box is a callback):

| name | what |
|---|---|
| bunny_direct | the bunny on a floor lit by two point lights, `direct`, 128 px, 64 spp |
| homo_area_light_volpath | Mitsuba's participating_media/test_homo_area_light_volpath (4 meshes, `volpath`), 64 px, 64 spp |
| many_meshes | 439 icospheres (2.2M triangles) under `path`, 128 px, 16 spp |
| roughplastic | Mitsuba's bsdf_spheres/test_roughplastic_linear_path, 64 spp |
| homo_obj_inside_medium | Mitsuba's participating_media/test_homo_obj_inside_medium_volpath, 64 spp |
| cbox | the project's Cornell box (scenes/cbox.xml), 256x256, 64 spp |
| icosahedron | the project's small-mesh scene (scenes/icosahedron.xml), 128 px, 64 spp |
| instancing | Mitsuba's instancing/test_instancing_path, 64 spp |

Each scene is loaded once per tracer and rendered once untimed (kernel compilation), then
`repeats` times, the two tracers interleaved; rows quote medians and bbh over Mitsuba. The
geometric mean of the ratios closes the table.
"""
from __future__ import annotations

import argparse
import math
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bbh.data import mesh_dir, scene_dir
from bbh.names import BUILDERS, SCENE_BUILDER

TEST_SCENES = Path(__file__).resolve().parents[1] / "data" / "mitsuba-test-scenes"


@dataclass(frozen=True)
class BenchScene:
    name: str
    res: int | None       # None: the scene's own film
    spp: int
    xml: str | None = None  # a project scene (scenes/...) or a Mitsuba test scene (tests/scenes/...)
    integrator: str | None = None  # the test layout's $integrator


SCENES = (
    BenchScene("bunny_direct", 128, 64),
    BenchScene("homo_area_light_volpath", 64, 64, "tests/scenes/participating_media/test_homo_area_light_volpath.xml",
               "volpath"),
    BenchScene("many_meshes", 128, 16),
    BenchScene("roughplastic", None, 64, "tests/scenes/bsdf_spheres/test_roughplastic_linear_path.xml", "path"),
    BenchScene("homo_obj_inside_medium", None, 64,
               "tests/scenes/participating_media/test_homo_obj_inside_medium_volpath.xml", "volpath"),
    BenchScene("cbox", 256, 64, "cbox.xml"),
    BenchScene("icosahedron", 128, 64, "icosahedron.xml"),
    BenchScene("instancing", None, 64, "tests/scenes/instancing/test_instancing_path.xml", "path"),
)
ICOSPHERES = 439
ICOSPHERE_LEVEL = 4  # 5,120 triangles each


def _bunny_direct(mi, kind: str, res: int, spp: int, params: dict):
    T = mi.ScalarTransform4f
    mesh = {"type": "ply", "filename": str(mesh_dir() / "bunny.ply"),
            "to_world": T().translate([0.1, -0.6, 0]).scale(6)}
    bsdf = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.7, 0.5, 0.3]}}
    floor = {"type": "rectangle", "to_world": T().translate([0, -0.4, 0]).rotate([1, 0, 0], -90).scale(3)}
    return mi.load_dict(_grouped(kind, params, {
        "type": "scene", "integrator": {"type": "direct"},
        "l1": {"type": "point", "position": [1, 2, 3], "intensity": 10},
        "l2": {"type": "point", "position": [-2, 1, 2], "intensity": 6},
        "sensor": _camera(mi, [0, 0.2, 2.5], [0, 0, 0], 30, res, spp),
        "bunny": _shape(kind, params, mesh, bsdf=bsdf), "floor": _shape(kind, params, floor)}))


def _many_meshes(mi, kind: str, res: int, spp: int, folder: Path, params: dict):
    """ICOSPHERES spheres of one PLY file at random places, sizes and in ten colours."""
    ply = folder / f"icosphere{ICOSPHERE_LEVEL}.ply"
    if not ply.is_file():
        from bbh.comparisons.throughput import icosphere

        v, f = icosphere(ICOSPHERE_LEVEL)
        mesh = mi.Mesh("icosphere", len(v), len(f))
        mesh_params = mi.traverse(mesh)
        mesh_params["vertex_positions"] = mi.Float(v.ravel())
        mesh_params["faces"] = mi.UInt32(f.ravel().astype(np.uint32))
        mesh_params.update()
        folder.mkdir(parents=True, exist_ok=True)
        mesh.write_ply(str(ply))
    T = mi.ScalarTransform4f
    rng = np.random.default_rng(7)
    d = {"type": "scene", "integrator": {"type": "path", "max_depth": 4},
         "sky": {"type": "constant", "radiance": 0.6},
         "sun": {"type": "directional", "direction": [-1, -2, -1], "irradiance": 3.0},
         "sensor": _camera(mi, [0, 2, 14], [0, 0, 0], 45, res, spp)}
    for c in range(10):
        d[f"bsdf{c}"] = {"type": "diffuse", "reflectance": {"type": "rgb", "value": rng.uniform(0.1, 0.9, 3).tolist()}}
    for i in range(ICOSPHERES):
        mesh = {"type": "ply", "filename": str(ply),
                "to_world": T().translate(rng.uniform([-6, -3, -6], [6, 3, 6]).tolist()).scale(float(rng.uniform(0.2, 0.6)))}
        d[f"sphere{i}"] = _shape(kind, params, mesh, bsdf={"type": "ref", "id": f"bsdf{i % 10}"})
    return mi.load_dict(_grouped(kind, params, d))


def _camera(mi, origin, target, fov, res, spp):
    return {"type": "perspective", "fov": fov,
            "to_world": mi.ScalarTransform4f().look_at(origin=origin, target=target, up=[0, 1, 0]),
            "film": {"type": "hdrfilm", "width": res, "height": res, "rfilter": {"type": "box"}},
            "sampler": {"type": "independent", "sample_count": spp}}


def _shape(kind: str, params: dict, mesh: dict, **extra) -> dict:
    return {"type": "bbh", "mesh": mesh, **params, **extra} if kind == "bbh" else dict(mesh, **extra)


def _grouped(kind: str, params: dict, scene: dict) -> dict:
    """The scene's bbh shapes put in one group BBH, as `bbh render` loads XML scenes
    (scene_load.group_wrappers): these scenes hold nothing else, so the group is their only
    traced geometry and takes the scene route (grouping "always")."""
    if kind != "bbh":
        return scene
    from bbh.mitsuba.scene_load import GROUP_ID, group_grouping

    members = [k for k, v in scene.items() if isinstance(v, dict) and v.get("type") == "bbh"]
    for k in members:
        scene[k]["group_member"] = True
    scene[GROUP_ID] = {"type": "bbh", **params, "grouping": group_grouping(params.get("scene_route", True)),
                       **{f"_member_{k}": {"type": "ref", "id": k} for k in members}}
    return scene


def load(mi, scene: BenchScene, kind: str, work: Path, builder: str = SCENE_BUILDER):
    """The scene over Mitsuba's meshes (kind 'mesh') or over bbh shapes ('bbh') built by `builder`."""
    params = {"builder": builder}
    if scene.name == "bunny_direct":
        return _bunny_direct(mi, kind, scene.res, scene.spp, params)
    if scene.name == "many_meshes":
        return _many_meshes(mi, kind, scene.res, scene.spp, work, params)
    from bbh.mitsuba.loading import load_scene

    test = scene.xml.startswith("tests/")
    path = (TEST_SCENES / scene.xml) if test else (scene_dir() / scene.xml)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing (Mitsuba's test scenes: see data/README.md)")
    defines = {"integrator": scene.integrator, "spp": scene.spp} if test else None
    search = [TEST_SCENES / "common"] if test else []
    _, s, _ = load_scene(path, "llvm_ad_rgb", defines, scene.res, scene.spp,
                         bbh_shapes=dict(params) if kind == "bbh" else None, for_integrators=False, search_paths=search)
    return s


def _timed(mi, dr, s, spp, seed) -> float:
    dr.sync_thread()
    start = time.perf_counter()
    image = mi.render(s, spp=spp, seed=seed)
    dr.eval(image)
    dr.sync_thread()
    return time.perf_counter() - start


def run(scenes=SCENES, repeats: int = 3, work: Path | None = None, progress=None, builder: str = SCENE_BUILDER) -> dict:
    import bbh.mitsuba  # noqa: F401  (the plugin)
    import drjit as dr
    import mitsuba as mi

    from bbh.mitsuba.scene_load import group_traces, takes_scene_route

    mi.set_variant("llvm_ad_rgb")
    mi.set_log_level(mi.LogLevel.Error)
    work = work or Path("out") / "plugin_benchmark"
    rows = []
    for sc in scenes:
        loaded = {kind: load(mi, sc, kind, work, builder) for kind in ("mesh", "bbh")}
        for s in loaded.values():
            _timed(mi, dr, s, sc.spp, 0)  # compiles the kernels
        times = {kind: [] for kind in loaded}
        for r in range(repeats):
            for kind, s in loaded.items():
                times[kind].append(_timed(mi, dr, s, sc.spp, r + 1))
            if progress:
                progress.update(1)
        med = {k: statistics.median(v) for k, v in times.items()}
        film = loaded["mesh"].sensors()[0].film().size()
        rows.append({"scene": sc.name, "res": f"{film[0]}x{film[1]}", "spp": sc.spp,
                     "bbh_shapes": sum(s.class_name() == "BBHShape" for s in loaded["bbh"].shapes()),
                     "grouped": any(group_traces(s) for s in loaded["bbh"].shapes()),
                     "scene_route": takes_scene_route(loaded["bbh"]),
                     "mesh_seconds": med["mesh"], "bbh_seconds": med["bbh"], "ratio": med["bbh"] / med["mesh"]})
        del loaded
    geo = math.exp(statistics.fmean(math.log(r["ratio"]) for r in rows)) if rows else float("nan")
    return {"variant": "llvm_ad_rgb", "builder": builder, "repeats": repeats, "rows": rows, "geometric_mean_ratio": geo}


def profile(scenes, kind: str, repeats: int, work: Path | None = None, builder: str = SCENE_BUILDER) -> dict:
    """Renders each scene over one tracer only (kind 'mesh' or 'bbh'), once untimed and then
    `repeats` times: a run for a profiler, whose samples then belong to that tracer alone."""
    import bbh.mitsuba  # noqa: F401  (the plugin)
    import drjit as dr
    import mitsuba as mi

    mi.set_variant("llvm_ad_rgb")
    mi.set_log_level(mi.LogLevel.Error)
    work = work or Path("out") / "plugin_benchmark"
    seconds = {}
    for sc in scenes:
        s = load(mi, sc, kind, work, builder)
        _timed(mi, dr, s, sc.spp, 0)
        seconds[sc.name] = statistics.median(_timed(mi, dr, s, sc.spp, r + 1) for r in range(repeats))
        del s
    return {"variant": "llvm_ad_rgb", "tracer": kind, "repeats": repeats, "median_seconds": seconds}


def parse_scenes(text: str) -> tuple:
    by_name = {s.name: s for s in SCENES}
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in by_name]
    if not names or bad:
        raise argparse.ArgumentTypeError(f"--scenes takes names among {', '.join(by_name)}; got '{text}'")
    return tuple(by_name[n] for n in names)


def main(argv=None) -> int:
    from tqdm import tqdm

    from bbh.output import emit_json, format_table

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenes", type=parse_scenes, default=SCENES, help="comma-separated names (default: all)")
    p.add_argument("--repeats", type=int, default=3, help="timed renders per scene and tracer (default 3)")
    p.add_argument("--builder", choices=BUILDERS, default=SCENE_BUILDER,
                   help=f"builder of the bbh shapes (default: {SCENE_BUILDER}, the scenes' default)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--profile", choices=("mesh", "bbh"), default=None,
                   help="render over this tracer only and print the median seconds: a run to profile, "
                        "e.g. perf record -- python -m bbh.comparisons.plugin_benchmark --profile bbh ...")
    a = p.parse_args(argv)
    if a.repeats < 1:
        p.error("--repeats must be at least 1")
    if a.profile:
        out = profile(a.scenes, a.profile, a.repeats, builder=a.builder)
        if a.json:
            emit_json(out)
        else:
            for name, sec in out["median_seconds"].items():
                print(f"{name}: {sec:.3f} s over {a.profile} (median of {a.repeats})")
        return 0
    with tqdm(total=len(a.scenes) * a.repeats, desc="plugin benchmark", disable=a.json) as bar:
        out = run(a.scenes, a.repeats, progress=bar, builder=a.builder)
    if a.json:
        emit_json(out)
        return 0
    rows = [[r["scene"], r["res"], r["spp"], f"{r['bbh_shapes']}" + (" (grouped)" if r["grouped"] else "")
             + (", routed" if r.get("scene_route") else ""),
             f"{r['mesh_seconds']:.3f}", f"{r['bbh_seconds']:.3f}", f"{r['ratio']:.2f}"] for r in out["rows"]]
    rows.append(["geometric mean", "", "", "", "", "", f"{out['geometric_mean_ratio']:.2f}"])
    print(format_table(["scene", "film", "spp", "bbh shapes", "Mitsuba's meshes s", "bbh shapes s", "bbh / Mitsuba"],
                       rows, f"the scene's own integrator, llvm_ad_rgb, median of {a.repeats}, tracers interleaved, "
                             f"bbh shapes built by {a.builder}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
