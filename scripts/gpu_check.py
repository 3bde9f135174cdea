"""The GPU check's measurements (run by scripts/gpu_check.sh; see the comment there).

For bunny, Suzanne and the icosahedron with the article's rays (10M by default):
  1. agreement, GPU against CPU, every traversal with counters: identical prim, t within 1e-6
     relative, identical counter totals and per-ray counters; robust and any-hit for dirheur;
     the Dr.Jit CUDA path with unevaluated inputs (stream ordering) against the CPU;
  2. throughput of every traversal (production mode, no counters) on the GPU, on the same
     Dr.Jit CUDA rays as Mitsuba cuda_ad_rgb's scene.ray_intersect_preliminary (OptiX), and
     the ratio bbh / OptiX;
  3. one project scene rendered with bbh_path under cuda_ad_rgb and under llvm_ad_rgb, diffed.
Each part is guarded: a failure is recorded in the JSON and the others still run. Exit status
0 only when every part ran and every agreement check passed.
"""
from __future__ import annotations

import argparse
import inspect
import json
import os
import platform
import statistics
import sys
import time
import traceback

import numpy as np

import bbh
from bbh import cuda

MESHES = ("bunny", "suzanne", "ico")
T_RTOL = 1e-6


def log(msg: str) -> None:
    print(msg, flush=True)


def progress(iterable, desc):
    try:
        from tqdm import tqdm

        return tqdm(iterable, desc=desc, file=sys.stdout, leave=False)
    except ImportError:
        return iterable


class DeviceArrays:
    """Host -> device copies with the first CUDA array library found: PyTorch, CuPy, else
    Dr.Jit's CUDA backend (which the Mitsuba wheels bring)."""

    def __init__(self):
        self.name = None
        for name in ("torch", "cupy", "drjit"):
            try:
                self.mod = __import__(name)
            except ImportError:
                continue
            if name == "drjit" and not self.mod.has_backend(self.mod.JitBackend.CUDA):
                continue
            self.name = name
            break
        if self.name is None:
            raise RuntimeError("no CUDA array library: neither PyTorch, CuPy nor Dr.Jit's CUDA backend")

    def put(self, a):
        if self.name == "torch":
            return self.mod.from_numpy(np.ascontiguousarray(a)).cuda()
        if self.name == "cupy":
            return self.mod.asarray(a)
        arr = self.mod.cuda.ad.Array3f(np.ascontiguousarray(a.T))
        self.mod.eval(arr)
        return arr

    def get(self, a):
        if self.name == "torch":
            return a.cpu().numpy()
        if self.name == "cupy":
            return self.mod.asnumpy(a)
        return np.array(a)


def compare(ref, hits, get) -> dict:
    """GPU hits against CPU hits: the figures and a pass flag."""
    prim, t = get(hits.prim), get(hits.t)
    r = {"rays": int(len(ref.prim)), "prim_mismatch": int(np.count_nonzero(prim != ref.prim))}
    both = ref.hit & (prim == ref.prim)
    rel = np.abs(t[both].astype(np.float64) - ref.t[both]) / np.maximum(np.abs(ref.t[both]), 1e-30)
    r["t_max_rel"] = float(rel.max()) if rel.size else 0.0
    r["miss_t_not_inf"] = int(np.count_nonzero(~ref.hit & np.isfinite(t)))
    ok = r["prim_mismatch"] == 0 and r["t_max_rel"] <= T_RTOL and r["miss_t_not_inf"] == 0
    if ref.box_tests is not None:
        r["cpu_totals"] = dict(ref.totals)
        r["gpu_totals"] = dict(hits.totals)
        r["box_tests_mismatch_rays"] = int(np.count_nonzero(get(hits.box_tests).astype(np.uint32) != ref.box_tests))
        r["tri_tests_mismatch_rays"] = int(np.count_nonzero(get(hits.tri_tests).astype(np.uint32) != ref.tri_tests))
        ok = ok and r["cpu_totals"] == r["gpu_totals"] and r["box_tests_mismatch_rays"] == 0 \
            and r["tri_tests_mismatch_rays"] == 0
    r["pass"] = bool(ok)
    return r


def median_seconds(fn, reps: int) -> float:
    fn()  # warm-up: kernel loading, OptiX pipeline, allocator pools
    times = []
    for _ in range(reps):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def agreement(name, bvh, o, d, dev) -> dict:
    go, gd = dev.put(o), dev.put(d)
    out = {}
    cases = [(t, {}) for t in bbh.TRAVERSALS] + [("dirheur", {"robust": True}), ("dirheur", {"any_hit": True})]
    for trav, mode in progress(cases, f"{name}: GPU vs CPU"):
        key = trav + "".join(f"+{k}" for k in mode)
        ref = bvh.trace(o, d, traversal=trav, counters=True, **mode)
        hits = bvh.trace(go, gd, traversal=trav, counters=True, **mode)
        out[key] = compare(ref, hits, dev.get)
        log(f"  {name:8s} {key:18s} prim mismatches {out[key]['prim_mismatch']:>7d}  "
            f"t max rel {out[key]['t_max_rel']:.2e}  totals equal "
            f"{out[key].get('cpu_totals') == out[key].get('gpu_totals')}  -> {'ok' if out[key]['pass'] else 'FAIL'}")
        del hits
    return out


def throughput(name, bvh, v, f, o, d, reps) -> dict:
    """Mrays/s of every traversal and of OptiX on the same Dr.Jit CUDA rays."""
    import drjit as dr
    from bbh.comparisons.peers.mitsuba_native import MitsubaNativePeer

    peer = MitsubaNativePeer(v, f, variant="cuda_ad_rgb")
    ray = peer.rays(o, d)
    n = len(o)
    res = {"rays": n, "reps": reps}
    res["optix_mrays"] = n / median_seconds(lambda: peer.intersect(ray), reps) / 1e6
    # The Dr.Jit path, unevaluated inputs, read back in Dr.Jit: must match the CPU too.
    ref = bvh.trace(o, d, traversal="dirheur")
    idx = dr.arange(dr.uint32_array_t(type(ray.o.x)), n)
    o_lazy, d_lazy = dr.gather(type(ray.o), ray.o, idx), dr.gather(type(ray.d), ray.d, idx)  # exact, unevaluated
    hits = bvh.trace(o_lazy, d_lazy, tmin=0.0, traversal="dirheur")
    res["drjit_path_prim_mismatch"] = int(np.count_nonzero(np.array(hits.prim + 0) != ref.prim))
    for trav in progress(bbh.TRAVERSALS, f"{name}: timing"):
        def run(trav=trav):
            h = cuda.trace(bvh, ray.o, ray.d, traversal=trav)
            dr.eval(h.t)
            dr.sync_thread()
        mrays = n / median_seconds(run, reps) / 1e6
        res[trav] = {"mrays": mrays, "ratio_to_optix": mrays / res["optix_mrays"]}
        log(f"  {name:8s} {trav:10s} {mrays:9.1f} Mrays/s   OptiX {res['optix_mrays']:9.1f} Mrays/s   "
            f"ratio {res[trav]['ratio_to_optix']:.2f}")
    return res


def render_diff(scene, spp, res) -> dict:
    """bbh_path under cuda_ad_rgb against llvm_ad_rgb on one project scene."""
    from bbh.mitsuba.render import render_file

    images = {}
    for variant in ("llvm_ad_rgb", "cuda_ad_rgb"):
        start = time.perf_counter()
        wanted = {"variant": variant, "integrator": "bbh_path", "spp": spp, "res": res, "seed": 0}
        params = inspect.signature(render_file).parameters
        if not any(p.kind == p.VAR_KEYWORD for p in params.values()):
            wanted = {k: x for k, x in wanted.items() if k in params}
        img = render_file(scene, **wanted)
        img = getattr(img, "image", img)
        images[variant] = np.asarray(img, np.float64)
        log(f"  rendered {os.path.basename(scene)} under {variant} in {time.perf_counter() - start:.1f} s")
    a, b = images["llvm_ad_rgb"], images["cuda_ad_rgb"]
    if a.shape != b.shape:
        raise RuntimeError(f"image shapes differ: {a.shape} vs {b.shape}")
    diff = np.abs(a - b)
    rel = diff / np.maximum(np.abs(a), 1e-2)
    out = {"scene": scene, "spp": spp, "res": res, "shape": list(a.shape),
           "mean_abs_diff": float(diff.mean()), "mean_rel_diff": float(rel.mean()),
           "pixels_rel_diff_over_1e-2": float(np.mean(rel.max(axis=-1) > 1e-2) if rel.ndim == 3 else np.mean(rel > 1e-2))}
    # Same seed and sampler in both variants: only float differences (FMA on the GPU) and the
    # paths they make diverge should remain; 1e-2 mean relative is far above that, far below a bug.
    out["pass"] = out["mean_rel_diff"] < 1e-2
    return out


def pick_scene(requested):
    if requested:
        return requested
    from bbh.data import project_scenes

    scenes = [str(p) for p in project_scenes()]
    preferred = [s for s in scenes if "bunny" in os.path.basename(s)] + scenes
    if not preferred:
        raise RuntimeError("no project scene in scenes/*.xml")
    return os.path.abspath(preferred[0])


def guarded(report, key, fn):
    try:
        report[key] = fn()
        return True
    except Exception as e:
        report[key] = {"error": f"{type(e).__name__}: {e}", "traceback": traceback.format_exc()}
        log(f"  {key} FAILED: {type(e).__name__}: {e}")
        return False


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="Checks the CUDA backend on a GPU: agreement with the CPU, "
                                "throughput against OptiX, a cuda_ad_rgb render against llvm.")
    p.add_argument("--out", default="out/gpu_check", help="folder for gpu_check.json")
    p.add_argument("--rays", type=int, default=10_000_000, help="article rays per mesh (default 10M)")
    p.add_argument("--reps", type=int, default=5, help="timed repetitions (median reported)")
    p.add_argument("--scene", default=None, help="scene to render (default: a project scene with the bunny)")
    p.add_argument("--spp", type=int, default=16)
    p.add_argument("--res", type=int, default=128)
    p.add_argument("--skip-render", action="store_true")
    args = p.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)

    ok, why = cuda.available()
    report = {"platform": platform.platform(), "python": sys.version.split()[0], "cuda_compiled": bbh._core.cuda_compiled,
              "available": ok, "device": why, "rays": args.rays, "t_rtol": T_RTOL}
    log(f"bbh.cuda.available(): {ok} ({why})")
    all_ok = ok
    if ok:
        dev = DeviceArrays()
        report["array_library"] = dev.name
        report["meshes"] = {}
        for name in MESHES:
            v, f = bbh.named_mesh(name)
            bvh = bbh.BBH(v, f)
            o, d = bbh.article_rays(v, args.rays)
            entry = report["meshes"][name] = {"triangles": int(len(f)), "nodes": bvh.node_count}
            log(f"{name}: {len(f)} triangles, {args.rays} rays")
            all_ok &= guarded(entry, "agreement", lambda: agreement(name, bvh, o, d, dev))
            if "error" not in entry["agreement"]:
                all_ok &= all(r["pass"] for r in entry["agreement"].values())
            all_ok &= guarded(entry, "throughput", lambda: throughput(name, bvh, v, f, o, d, args.reps))
            if "error" not in entry["throughput"]:
                all_ok &= entry["throughput"]["drjit_path_prim_mismatch"] == 0
            del o, d
        if not args.skip_render:
            log("render: bbh_path, cuda_ad_rgb vs llvm_ad_rgb")
            all_ok &= guarded(report, "render", lambda: render_diff(pick_scene(args.scene), args.spp, args.res))
            if "error" not in report["render"]:
                all_ok &= report["render"]["pass"]
                log(f"  mean relative difference {report['render']['mean_rel_diff']:.2e} "
                    f"-> {'ok' if report['render']['pass'] else 'FAIL'}")
    report["pass"] = bool(all_ok)
    path = os.path.join(args.out, "gpu_check.json")
    with open(path, "w") as fh:
        json.dump(report, fh, indent=2)
    log(f"wrote {path}; overall {'PASS' if all_ok else 'FAIL'}")
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
