"""The drop-in benchmark: a `bbh` shape where Mitsuba's users put a mesh, against that mesh, in
one run (llvm_ad_rgb):

    python -m bbh.comparisons.dropin_benchmark [--sections gradients,optimisation,refit] [--json]

- gradients: the gradient image of the Stanford bunny translated along x (48x48, 32 spp,
  direct_projective and prb_projective with their defaults) over the bbh shape against over
  the mesh at the same seed, and, as the scale of Monte Carlo noise, the mesh against itself at
  another seed: correlation and relative L2.
- optimisation: the README's loop (the bunny's position recovered from a reference image
  through `mi.ad.Adam`, as in Mitsuba's pose-estimation tutorial) over both, iterations
  interleaved: seconds per iteration (update, render, backward; medians) and the distance to
  the true position at the end.
- refit: new vertex positions for the bunny: `params.update()` of a scene holding the mesh
  (Mitsuba rebuilds Embree's triangle tree) against one holding the bbh shape (the BBH is
  refitted, Embree's one-box top level rebuilt), and the core's refit (`BBH.refit`) against a
  new build (medians of --repeats, interleaved).
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from bbh.data import mesh_dir

SECTIONS = ("gradients", "optimisation", "refit")
GRADIENT_INTEGRATORS = ("direct_projective", "prb_projective")
TRUE_POSITION = (0.0, 0.0)
START_POSITION = (0.12, -0.08)
# The pose tutorial's choice: the silhouettes the camera sees are what moves the loss; the
# indirect ones (shadows on the floor) would add an octree of guiding per iteration.
POSE_INTEGRATOR = {"type": "direct_projective", "sppi": 0}


def bunny_scene(mi, kind: str, integrator="direct_projective", res: int = 48, spp: int = 32):
    """The bunny on a floor under an environment and a point light; kind 'bbh' or 'mesh';
    integrator: a name or a dict."""
    T = mi.ScalarTransform4f
    mesh = {"type": "ply", "filename": str(mesh_dir() / "bunny.ply"),
            "to_world": T().translate([0.05, -0.55, 0]).scale(6)}
    bsdf = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.7, 0.45, 0.3]}}
    bunny = {"type": "bbh", "mesh": mesh, "bsdf": bsdf} if kind == "bbh" else dict(mesh, bsdf=bsdf)
    return mi.load_dict({
        "type": "scene", "integrator": integrator if isinstance(integrator, dict) else {"type": integrator},
        "sun": {"type": "point", "position": [1.0, 2.5, 3.0], "intensity": 10.0},  # before the meshes: same emitter order
        "sky": {"type": "constant", "radiance": 0.4},
        "sensor": {"type": "perspective", "fov": 35,
                   "to_world": T().look_at(origin=[0, 0.1, 2.6], target=[0, 0.05, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": res, "height": res, "rfilter": {"type": "box"},
                            "sample_border": True},
                   "sampler": {"type": "independent", "sample_count": spp}},
        "floor": {"type": "rectangle", "to_world": T().translate([0, -0.4, 0]).rotate([1, 0, 0], -90).scale(3),
                  "bsdf": {"type": "diffuse"}},
        "bunny": bunny})


def _agreement(a: np.ndarray, b: np.ndarray) -> dict:
    a, b = a.ravel(), b.ravel()
    return {"correlation": float(np.corrcoef(a, b)[0, 1]), "relative_l2": float(np.linalg.norm(a - b) / np.linalg.norm(b))}


def translate(mi, dr, scene, key: str, direction=(1.0, 0.0, 0.0)):
    """Moves the mesh under `key` (its vertex_positions) by theta * direction with theta = 0
    carrying gradients; returns (params, theta)."""
    params = mi.traverse(scene)
    p0 = dr.unravel(mi.Point3f, params[key])
    theta = mi.Float(0.0)
    dr.enable_grad(theta)
    params[key] = dr.ravel(p0 + mi.Vector3f(*direction) * theta)
    params.update()
    return params, theta


def translation_gradient(mi, dr, scene, key: str, seed: int, mode: str = "forward") -> np.ndarray:
    """d(image)/d(theta) (forward) or d(mean image)/d(theta) (reverse) for the mesh under
    `key` moved by theta along x."""
    params, theta = translate(mi, dr, scene, key)
    image = mi.render(scene, params, seed=seed)
    if mode == "forward":
        dr.forward(theta)
        return np.array(dr.grad(image)).ravel()
    dr.backward(dr.mean(image, axis=None))
    return np.array(dr.grad(theta))


def translated_gradient(mi, dr, kind: str, integrator: str, seed: int) -> np.ndarray:
    """The bunny's translation gradient image (forward mode)."""
    return translation_gradient(mi, dr, bunny_scene(mi, kind, integrator), "bunny.vertex_positions", seed)


def gradients(mi, dr, progress=None) -> list[dict]:
    rows = []
    for integrator in GRADIENT_INTEGRATORS:
        mesh0 = translated_gradient(mi, dr, "mesh", integrator, 0)
        ours = translated_gradient(mi, dr, "bbh", integrator, 0)
        mesh1 = translated_gradient(mi, dr, "mesh", integrator, 1)
        rows.append({"integrator": integrator, "bbh_vs_mesh_same_seed": _agreement(ours, mesh0),
                     "mesh_vs_mesh_other_seed": _agreement(mesh1, mesh0)})
        if progress:
            progress.update(1)
    return rows


class PoseOptimisation:
    """The README's optimisation loop, one iteration at a time (so that two can be interleaved)."""

    def __init__(self, mi, dr, kind: str, lr: float = 0.02, spp: int = 16):
        self.mi, self.dr, self.spp = mi, dr, spp
        self.scene = bunny_scene(mi, kind, POSE_INTEGRATOR, res=48, spp=spp)
        self.params = mi.traverse(self.scene)
        self.initial = dr.unravel(mi.Point3f, self.params["bunny.vertex_positions"])
        self.reference = mi.render(self.scene, seed=1234, spp=128)
        self.opt = mi.ad.Adam(lr=lr)
        self.opt["trans"] = mi.Point2f(*START_POSITION)
        self.times = {"update": [], "render": [], "backward": []}
        self.losses = []

    def step(self, it: int) -> None:
        mi, dr = self.mi, self.dr
        t0 = time.perf_counter()
        self.opt["trans"] = dr.clip(self.opt["trans"], -0.5, 0.5)
        move = mi.Transform4f().translate(mi.Vector3f(self.opt["trans"].x, self.opt["trans"].y, 0.0))
        self.params["bunny.vertex_positions"] = dr.ravel(move @ self.initial)
        self.params.update()
        dr.sync_thread()
        t1 = time.perf_counter()
        image = mi.render(self.scene, self.params, seed=it, spp=self.spp)
        loss = dr.mean(dr.square(image - self.reference), axis=None)
        dr.eval(loss)
        dr.sync_thread()
        t2 = time.perf_counter()
        dr.backward(loss)
        self.opt.step()
        dr.eval(self.opt["trans"])
        dr.sync_thread()
        t3 = time.perf_counter()
        self.losses.append(float(np.array(loss).ravel()[0]))
        for k, dt in zip(self.times, (t1 - t0, t2 - t1, t3 - t2)):
            self.times[k].append(dt)

    def error(self) -> float:
        """Distance of the optimised position from the true one."""
        x, y = (float(self.dr.slice(c)) for c in (self.opt["trans"].x, self.opt["trans"].y))
        return float(np.hypot(x - TRUE_POSITION[0], y - TRUE_POSITION[1]))


def optimisation(mi, dr, iterations: int, progress=None) -> dict:
    runs = {kind: PoseOptimisation(mi, dr, kind) for kind in ("mesh", "bbh")}
    for it in range(iterations):
        for run in runs.values():  # interleaved: machine noise hits both alike
            run.step(it)
        if progress:
            progress.update(1)
    out = {"iterations": iterations, "start_error": float(np.hypot(*START_POSITION))}
    for kind, run in runs.items():
        timed = {k: v[1:] for k, v in run.times.items()}  # the first iteration compiles the kernels
        out[kind] = {"final_error": run.error(), "final_loss": run.losses[-1], "losses": run.losses,
                     **{f"{k}_seconds": statistics.median(v) for k, v in timed.items()},
                     "iteration_seconds": statistics.median(sum(ts) for ts in zip(*timed.values()))}
    out["iteration_ratio"] = out["bbh"]["iteration_seconds"] / out["mesh"]["iteration_seconds"]
    return out


def refit(mi, dr, repeats: int, progress=None) -> dict:
    import bbh

    rng = np.random.default_rng(3)
    scenes = {kind: bunny_scene(mi, kind, "path", res=8, spp=1) for kind in ("mesh", "bbh")}
    params = {kind: mi.traverse(s) for kind, s in scenes.items()}
    initial = {kind: np.array(p["bunny.vertex_positions"]) for kind, p in params.items()}
    update = {kind: [] for kind in scenes}
    v, f = bbh.named_mesh("bunny")
    core = bbh.BBH(v, f, builder="sah")
    core.trace(v[:8], v[:8] * 0 + 1, traversal="wide8")  # the 8-wide layout, as the shape holds it
    core_refit, core_build = [], []
    for r in range(repeats):
        moved_core = (v + rng.normal(0, 1e-4, v.shape)).astype(np.float32)
        for kind, p in params.items():
            moved = initial[kind] + rng.normal(0, 1e-4, initial[kind].shape).astype(np.float32)
            p["bunny.vertex_positions"] = mi.Float(moved)
            dr.eval(p["bunny.vertex_positions"])
            dr.sync_thread()
            t0 = time.perf_counter()
            p.update()
            dr.sync_thread()
            update[kind].append(time.perf_counter() - t0)
        core_refit.append(core.refit(moved_core))
        t0 = time.perf_counter()
        fresh = bbh.BBH(moved_core, f, builder="sah")
        fresh.trace(v[:8], v[:8] * 0 + 1, traversal="wide8")
        core_build.append(time.perf_counter() - t0)
        if progress:
            progress.update(1)
    med = statistics.median
    return {"triangles": int(len(f)), "repeats": repeats,
            "mesh_scene_update_seconds": med(update["mesh"]), "bbh_scene_update_seconds": med(update["bbh"]),
            "update_ratio": med(update["bbh"]) / med(update["mesh"]),
            "bbh_refit_seconds": med(core_refit), "bbh_build_seconds": med(core_build),
            "shape_after_update": str(next(s for s in scenes["bbh"].shapes() if s.id() == "bunny"))}


def run(sections=SECTIONS, iterations: int = 40, repeats: int = 7, progress=None) -> dict:
    import bbh.mitsuba  # noqa: F401  (the plugin)
    import drjit as dr
    import mitsuba as mi

    mi.set_variant("llvm_ad_rgb")
    mi.set_log_level(mi.LogLevel.Error)
    out = {"variant": "llvm_ad_rgb"}
    if "gradients" in sections:
        out["gradients"] = gradients(mi, dr, progress)
    if "optimisation" in sections:
        out["optimisation"] = optimisation(mi, dr, iterations, progress)
    if "refit" in sections:
        out["refit"] = refit(mi, dr, repeats, progress)
    return out


def parse_sections(text: str) -> tuple:
    names = tuple(s.strip() for s in text.split(",") if s.strip())
    bad = [n for n in names if n not in SECTIONS]
    if not names or bad:
        raise argparse.ArgumentTypeError(f"--sections takes a comma-separated list of {', '.join(SECTIONS)}; "
                                         f"got '{text}'")
    return names


def main(argv=None) -> int:
    from tqdm import tqdm

    from bbh.output import emit_json, format_table

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sections", type=parse_sections, default=SECTIONS, help="default: all three")
    p.add_argument("--iterations", type=int, default=40, help="optimisation steps (default 40)")
    p.add_argument("--repeats", type=int, default=7, help="refit repeats (default 7)")
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    if a.iterations < 2 or a.repeats < 1:
        p.error("--iterations must be at least 2 and --repeats at least 1")
    total = (len(GRADIENT_INTEGRATORS) if "gradients" in a.sections else 0) + \
        (a.iterations if "optimisation" in a.sections else 0) + (a.repeats if "refit" in a.sections else 0)
    with tqdm(total=total, desc="drop-in benchmark", disable=a.json) as bar:
        out = run(a.sections, a.iterations, a.repeats, progress=bar)
    if a.json:
        emit_json(out)
        return 0
    if "gradients" in out:
        rows = [[r["integrator"], f"{r['bbh_vs_mesh_same_seed']['correlation']:.4f}",
                 f"{r['bbh_vs_mesh_same_seed']['relative_l2']:.4f}", f"{r['mesh_vs_mesh_other_seed']['correlation']:.4f}",
                 f"{r['mesh_vs_mesh_other_seed']['relative_l2']:.4f}"] for r in out["gradients"]]
        print(format_table(["integrator", "bbh vs mesh corr", "rel L2", "mesh seed 1 vs 0 corr", "rel L2"], rows,
                           "gradient image of the translated bunny, 48x48, 32 spp, same seed"))
    if "optimisation" in out:
        o = out["optimisation"]
        rows = [[k, f"{o[k]['update_seconds']:.4f}", f"{o[k]['render_seconds']:.3f}", f"{o[k]['backward_seconds']:.3f}",
                 f"{o[k]['iteration_seconds']:.3f}", f"{o[k]['final_error']:.4f}", f"{o[k]['final_loss']:.3e}"]
                for k in ("mesh", "bbh")]
        print(format_table(["shape", "update s", "render s", "backward s", "iteration s", "final error", "final loss"],
                           rows, f"pose optimisation, {o['iterations']} iterations (start error {o['start_error']:.3f}), "
                                 f"medians; bbh / mesh per iteration: {o['iteration_ratio']:.2f}"))
    if "refit" in out:
        r = out["refit"]
        print(format_table(["what", "seconds"], [
            ["params.update(), scene with the mesh (Embree rebuild)", f"{r['mesh_scene_update_seconds']:.4f}"],
            ["params.update(), scene with the bbh shape (refit)", f"{r['bbh_scene_update_seconds']:.4f}"],
            ["BBH.refit", f"{r['bbh_refit_seconds']:.4f}"], ["BBH build (sah + 8-wide)", f"{r['bbh_build_seconds']:.4f}"]],
            f"new vertex positions for the bunny ({r['triangles']:,} triangles), median of {r['repeats']}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
