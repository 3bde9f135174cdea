"""`diff_scene`: a Mitsuba XML scene through the BBH against Mitsuba (llvm: Embree inside) and
embreex: hit results of primary and random rays, and images.

Hits: primary rays (one per pixel centre) and random rays through the scene's bounding sphere
(two uniform points on a sphere of 1.1 x the bounding-box half-diagonal), ours against
`scene.ray_intersect_preliminary` on the whole scene, and our mesh BBH against embreex on the
same triangles; see bbh.comparisons.hit_agreement for the statistics and the disagreement classes.
Images: the scene's own integrator over bbh shapes vs over Mitsuba's meshes (the shape-plugin
route, same seed), bbh_path and bbh_direct with accel=bbh vs accel=mitsuba (same random numbers:
equal up to the pixels where the tracers disagree), and bbh_path vs Mitsuba's native path in
expectation (bbh.comparisons.image_stats.tile_welch_test).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from bbh.mitsuba.shape_plugin import supports_variant
from bbh.names import SCENE_BUILDER, SCENE_TRAVERSAL, SHADING_INTEGRATORS

from .hit_agreement import HitArrays, classify, disagreements, triangle_cos
from .image_stats import same_estimator_stats, tile_welch_test

AGREEMENT_MIN = 0.9999        # outside edge/grazing cases
REL_T_P999_MAX = 1e-4


def _np(x) -> np.ndarray:
    return np.array(x)


def _vec_np(v, n: int) -> np.ndarray:
    """A Dr.Jit 3-vector as (n, 3) float32 (literals broadcast)."""
    a = np.array(v, dtype=np.float32).reshape(3, -1)
    if a.shape[1] == 1 and n != 1:
        a = np.repeat(a, n, axis=1)
    return np.ascontiguousarray(a.T)


def primary_rays(mi, dr, scene):
    """One ray through each pixel centre of the scene's first sensor (film size)."""
    sensor = scene.sensors()[0]
    w, h = (int(x) for x in sensor.film().crop_size())
    idx = dr.arange(mi.UInt32, w * h)
    pos = mi.Point2f((mi.Float(idx % w) + 0.5) / w, (mi.Float(idx // w) + 0.5) / h)
    ray, _ = sensor.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5, 0.5))
    ray = mi.Ray3f(ray)
    dr.eval(ray)
    return ray, (h, w)


def sphere_rays(mi, dr, scene, n: int, seed: int):
    bbox = scene.bbox()
    lo, hi = np.array(bbox.min, dtype=np.float64).ravel(), np.array(bbox.max, dtype=np.float64).ravel()
    center, radius = 0.5 * (lo + hi), 1.1 * 0.5 * float(np.linalg.norm(hi - lo))
    rng = np.random.default_rng(seed)

    def on_sphere(k):
        p = rng.standard_normal((k, 3))
        return center + radius * p / np.linalg.norm(p, axis=1, keepdims=True)

    a, b = on_sphere(n), on_sphere(n)
    d = b - a
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-30)
    o32, d32 = a.astype(np.float32), d.astype(np.float32)
    ray = mi.Ray3f(mi.Point3f(np.ascontiguousarray(o32.T)), mi.Vector3f(np.ascontiguousarray(d32.T)))
    dr.eval(ray)
    return ray


def _pi_to_arrays(mi, dr, pi, ray, id_to_index: dict, is_mesh: np.ndarray) -> HitArrays:
    valid = _np(pi.is_valid()).astype(bool)
    n = len(valid)
    ids = _np(dr.reinterpret_array(mi.UInt32, pi.shape)).astype(np.int64)
    shape = np.array([id_to_index.get(int(i), -1) for i in ids], np.int64) if n else np.zeros(0, np.int64)
    shape = np.where(valid, shape, -1)
    prim = np.where(valid, _np(pi.prim_index).astype(np.int64), -1)
    # prim_uv is undefined where the ray missed: its lanes may hold any bits, signalling NaNs
    # included, whose widening numpy reports as an invalid cast. Only valid lanes are kept below.
    with np.errstate(invalid="ignore"):
        uv = np.array(pi.prim_uv, dtype=np.float64).reshape(2, -1)
    si = pi.compute_surface_interaction(ray, mi.RayFlags.All, pi.is_valid())
    nrm = _vec_np(si.n, n).astype(np.float64)
    d = _vec_np(ray.d, n).astype(np.float64)
    # Normalised here: a normal that overflowed or vanished (huge or tiny meshes) gives nan, not 0.
    with np.errstate(invalid="ignore", divide="ignore"):
        denom = np.linalg.norm(nrm, axis=1) * np.linalg.norm(d, axis=1)
        cos = np.abs((nrm * d).sum(1)) / denom
    cos = np.where(valid & np.isfinite(cos) & (denom > 0), cos, np.nan)
    t = np.where(valid, _np(pi.t).astype(np.float64), np.inf)
    tri = np.where(shape >= 0, is_mesh[np.maximum(shape, 0)], False)
    return HitArrays(shape, prim, t, np.where(valid, uv[0], 0), np.where(valid, uv[1], 0), cos, tri)


def _core_hits_to_arrays(hits, tri_shape, tri_local, vertices, faces, d) -> HitArrays:
    prim_g = np.asarray(hits.prim, np.int64)
    hit = prim_g >= 0
    shape = np.where(hit, tri_shape[np.maximum(prim_g, 0)], -1)
    prim = np.where(hit, tri_local[np.maximum(prim_g, 0)], -1)
    cos = triangle_cos(vertices, faces, prim_g, d)
    return HitArrays(shape, prim, np.asarray(hits.t, np.float64), np.asarray(hits.u, np.float64),
                     np.asarray(hits.v, np.float64), cos, hit)


def _public(stats: dict) -> dict:
    return {k: v for k, v in stats.items() if k != "classes"}


def _hit_passed(stats: dict) -> bool:
    return stats["agreement_outside_edge_grazing"] >= AGREEMENT_MIN and stats["rel_t_error_p999"] <= REL_T_P999_MAX


def reference_graze_cos(accel, o, d, rays: np.ndarray, tracers) -> np.ndarray:
    """|cos| of the angle between each ray in `rays` (a mask) and the surface it really hits:
    the mesh triangle of the float64 reference (bbh.brute_force(precision='float64') over the
    scene's triangles), or an analytic shape as its own tracer reports it (the float64
    reference knows triangles only), whichever is nearer. nan where nothing is hit, and for
    the rays outside the mask."""
    import bbh

    n = len(d)
    cos = np.full(n, np.nan)
    idx = np.flatnonzero(rays)
    if idx.size == 0:
        return cos
    t_ref = np.full(idx.size, np.inf)
    if accel.bvh is not None:
        ref = bbh.brute_force(accel.bvh.vertices, accel.bvh.faces, o[idx], d[idx], precision="float64")
        cos[idx] = triangle_cos(accel.bvh.vertices, accel.bvh.faces, ref.prim, d[idx])
        t_ref = np.where(ref.prim >= 0, ref.t, np.inf)
    for h in tracers:  # analytic shapes: the tracer's own (normalised) normal where it is nearer
        analytic = h.hit[idx] & ~h.is_triangle[idx] & (h.t[idx] < t_ref)
        cos[idx[analytic]] = h.cos[idx[analytic]]
    return cos


def diff_hits(mi, dr, scene, accel, ray_sets: dict) -> tuple[dict, dict]:
    """Per ray set: ours vs Mitsuba (whole scene) and our mesh BBH vs embreex (its triangles)."""
    from .peers.embreex_peer import EmbreexPeer

    shapes = scene.shapes()
    ids = _np(dr.reinterpret_array(mi.UInt32, scene.shapes_dr())).astype(np.int64)
    id_to_index = {int(i): k for k, i in enumerate(ids)}
    is_mesh = np.array([s.is_mesh() for s in shapes], bool)
    out, classes = {}, {}
    peer = None
    if accel.bvh is not None:
        peer = EmbreexPeer(accel.bvh.vertices, accel.bvh.faces)
        tri_shape, tri_local = _np(accel.tri_shape).astype(np.int64), _np(accel.tri_local).astype(np.int64)
    for name, ray in ray_sets.items():
        ours = _pi_to_arrays(mi, dr, accel.ray_intersect_preliminary(ray, True), ray, id_to_index, is_mesh)
        theirs = _pi_to_arrays(mi, dr, scene.ray_intersect_preliminary(ray, coherent=False), ray, id_to_index, is_mesh)
        n = max(dr.width(ray.o), dr.width(ray.d))
        o, d = _vec_np(ray.o, n), _vec_np(ray.d, n)
        # Grazing is judged by the float64 reference's angle, on the rays where the tracers disagree.
        graze = reference_graze_cos(accel, o, d, disagreements(theirs, ours), (theirs, ours))
        s = classify(theirs, ours, graze_cos=graze)
        classes[name] = s["classes"]
        s = _public(s)
        s["passed"] = _hit_passed(s)
        out[f"{name}/mitsuba-llvm"] = s
        if peer is not None:
            ours_t = _core_hits_to_arrays(accel.bvh.trace(o, d, traversal=accel.traversal, robust=accel.robust),
                                          tri_shape, tri_local, accel.bvh.vertices, accel.bvh.faces, d)
            emb = _core_hits_to_arrays(peer.trace(o, d), tri_shape, tri_local, accel.bvh.vertices,
                                       accel.bvh.faces, d)
            graze = reference_graze_cos(accel, o, d, disagreements(emb, ours_t), ())
            s = _public(classify(emb, ours_t, graze_cos=graze))
            s["passed"] = _hit_passed(s)
            out[f"{name}/embreex"] = s
    return out, classes


def compare_tracers(bbh_image, native_image, render, seed: int, replicates: int) -> dict:
    """The scene's own integrator over bbh shapes (bbh_image) against the same integrator over
    Mitsuba's own meshes (native_image), both at `seed`: the tracers are the only difference.
    Images agree sample for sample unless the swap changes an emitter's sampling order (an
    emitting mesh is sampled through the bbh shape), so when they do not, the Welch test decides
    in expectation over `replicates` renders per side; render(accel, seed) -> image renders them.
    Returns {comparison: statistics}; every entry has 'passed'."""
    stats = same_estimator_stats(bbh_image, native_image)
    stats["compared"] = "the scene's own integrator on both sides; only the tracer differs"
    out = {"same seed": stats}
    if not stats["passed"]:
        stats["passed"] = True  # not sample-identical: judged by the test in expectation below
        stats["note"] = "not sample-identical; see the test in expectation"
        ours = [bbh_image] + [render("bbh", seed + k) for k in range(1, replicates)]
        theirs = [render("mitsuba", seed + 1000 + k) for k in range(replicates)]
        test = tile_welch_test(np.stack(ours), np.stack(theirs))
        test.pop("p_map")
        out["in expectation"] = test
    return out


def diff_plugin_route(path, seed, replicates, common) -> dict:
    """compare_tracers on a scene file (render_file's plugin route with `common` settings)."""
    from bbh.mitsuba.render import render_file

    a = render_file(path, accel="bbh", seed=seed, **common)
    b = render_file(path, accel="mitsuba", seed=seed, **common)
    key = f"{a.integrator} over bbh shapes vs over Mitsuba's meshes"
    render = lambda accel, s: render_file(path, accel=accel, seed=s, **common).image
    out = compare_tracers(a.image, b.image, render, seed, replicates)
    out["same seed"]["compared"] = f"Mitsuba's '{a.integrator}' integrator on both sides; only the tracer differs"
    return {f"{key} ({k})": v for k, v in out.items()}


def diff_images(path, res, spp, seed, replicates, variant, traversal, builder, robust, defines=None,
                twins=True):
    """path: a scene file or a bbh.mitsuba.scene_xml.SceneFile (read once for all the renders).
    twins: the scene's integrator has a bbh_ twin, so bbh_path/bbh_direct are compared too."""
    from bbh.mitsuba.render import render_file
    from bbh.mitsuba.scene_xml import SceneFile

    path = SceneFile.of(path, defines)
    common = dict(res=res, spp=spp, variant=variant, traversal=traversal, builder=builder, robust=robust)
    out, images = {}, {}
    if supports_variant(variant):
        out.update(diff_plugin_route(path, seed, replicates, common))
    if not twins:
        return out, images, None
    for integ in SHADING_INTEGRATORS:
        a = render_file(path, integrator=integ, accel="bbh", seed=seed, **common).image
        b = render_file(path, integrator=integ, accel="mitsuba", seed=seed, **common).image
        out[f"{integ}: accel=bbh vs accel=mitsuba"] = same_estimator_stats(a, b)
        images[integ] = (a, b)
    # Same seed: bbh_path draws Mitsuba's path's random numbers in its order, so the two images
    # agree sample for sample, up to the paths where the tracers disagree.
    native0 = render_file(path, integrator="path", accel="mitsuba", seed=seed, **common).image
    out["bbh_path vs Mitsuba path (same seed)"] = same_estimator_stats(images["bbh_path"][0], native0)
    ours = [images["bbh_path"][0]] + [render_file(path, integrator="bbh_path", seed=seed + k, **common).image
                                      for k in range(1, replicates)]
    native = [render_file(path, integrator="path", accel="mitsuba", seed=seed + 1000 + k, **common).image for k in range(replicates)]
    test = tile_welch_test(np.stack(ours), np.stack(native))
    p_map = test.pop("p_map")
    out["bbh_path vs Mitsuba path (in expectation)"] = test
    return out, images, p_map


def diff_scene(path, out_dir, *, res=64, spp=16, seed=0, replicates=4, random_rays=16384,
               variant="llvm_ad_rgb", traversal=SCENE_TRAVERSAL, builder=SCENE_BUILDER, robust=False, defines=None,
               progress=None) -> dict:
    """Diffs one scene; writes heatmap PNGs into out_dir; returns a JSON-serialisable summary."""
    import drjit as dr

    from bbh.mitsuba.accel import BBHSceneAccel
    from bbh.mitsuba.loading import load_scene
    from bbh.mitsuba.scene_xml import SceneFile
    from bbh.names import INTEGRATORS as BBH_INTEGRATORS, TWINS

    from .diff_figures import accel_diff_figure, hit_class_figure, p_value_figure

    scene_file = SceneFile.of(path, defines)  # read once, by every render of the diff
    path, out_dir = scene_file.path, Path(out_dir)
    scene_file.check_exists()
    own_type = scene_file.integrator[0]
    twins = own_type is None or own_type in TWINS or own_type in BBH_INTEGRATORS
    if not twins and not supports_variant(variant):
        raise ValueError(f"{path}: the scene's integrator '{own_type}' has no bbh_ twin (twins exist for "
                         f"{', '.join(TWINS)}) and the {variant} variant cannot use the bbh shape plugin: "
                         "bbh diff would not test what this scene renders with")
    mi, scene, _ = load_scene(scene_file, variant, None, res)
    if not scene.shapes():
        raise ValueError(f"{path}: the scene has no shapes: bbh diff has nothing to trace")
    accel = BBHSceneAccel(scene, mi, builder=builder, traversal=traversal, robust=robust)
    if accel.triangle_count == 0:
        names = ", ".join(s.class_name() for _, s in accel.pieces.analytic)
        raise ValueError(f"{path}: the scene has no triangle meshes (only {names}): the BBH would trace nothing, "
                         "so bbh diff cannot test it (analytic shapes are Mitsuba's own routines on both sides)")
    step = progress.update if progress is not None else (lambda k=1: None)
    prim_ray, (h, w) = primary_rays(mi, dr, scene)
    rays = {"primary": prim_ray, "random": sphere_rays(mi, dr, scene, random_rays, seed)}
    hits, classes = diff_hits(mi, dr, scene, accel, rays)
    step(1)
    images, imgs, p_map = diff_images(scene_file, res, spp, seed, replicates, variant, traversal, builder, robust,
                                      twins=twins)
    step(1)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = path.stem
    figures = []
    if twins:
        figures = [
            str(accel_diff_figure(imgs["bbh_path"], out_dir / f"{stem}_bbh_path_accel_diff.png",
                                  f"{stem}: |bbh_path accel=bbh - accel=mitsuba|")),
            str(accel_diff_figure(imgs["bbh_direct"], out_dir / f"{stem}_bbh_direct_accel_diff.png",
                                  f"{stem}: |bbh_direct accel=bbh - accel=mitsuba|")),
            str(p_value_figure(p_map, out_dir / f"{stem}_path_vs_native_pvalues.png",
                               f"{stem}: bbh_path vs path, -log10 p per tile")),
        ]
    figures.append(str(hit_class_figure(classes["primary"].reshape(h, w),
                                        out_dir / f"{stem}_primary_hit_disagreements.png",
                                        f"{stem}: primary-ray disagreements vs Mitsuba")))
    step(1)
    passed = all(s["passed"] for s in hits.values()) and all(s["passed"] for s in images.values())
    images_compared = []
    if supports_variant(variant):
        images_compared.append(f"{own_type or 'path'} over bbh shapes vs over Mitsuba's meshes")
    if twins:
        images_compared.append("bbh_path and bbh_direct (accel=bbh vs accel=mitsuba), bbh_path vs Mitsuba's path")
    else:
        images_compared.append(f"no bbh_ twin of {own_type}: the bbh_* integrator comparisons are left out")
    compared = f"the scene's integrator {own_type or 'none (path assumed)'}; images: " + "; ".join(images_compared)
    return {"scene": str(path), "res": res, "spp": spp, "seed": seed, "replicates": replicates,
            "compared": compared,
            "accel": {"triangles": accel.triangle_count, "builder": builder, "traversal": traversal,
                      "robust": bool(robust), "analytic_shapes": [s.class_name() for _, s in accel.pieces.analytic]},
            "thresholds": {"agreement_outside_edge_grazing_min": AGREEMENT_MIN, "rel_t_error_p999_max": REL_T_P999_MAX},
            "passed": bool(passed), "hits": hits, "images": images, "figures": figures}
