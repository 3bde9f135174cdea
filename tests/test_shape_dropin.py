"""The bbh shape as a drop-in for the mesh it wraps: the same mi.traverse keys, edits traced as
the mesh's are (moved, new faces, dropped faces, a moved area light), refits that give a rebuilt
tree's hits, bad edits refused naming the key, geometry gradients that match the mesh's at the
same seed (forward and reverse, RayFlags included), and every integrator the wheel ships."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import bbh
import bbh.mitsuba  # noqa: F401  (makes the plugin loadable)
import drjit as dr
import mitsuba as mi

from bbh.comparisons.dropin_benchmark import translate, translation_gradient
from bbh.mitsuba.scene_load import GROUP_ID

SCENES_DIR = Path(__file__).resolve().parents[1] / "scenes"
SUZANNE = str(SCENES_DIR / "meshes" / "suzanne.obj")
SKY = str(SCENES_DIR / "assets" / "sky.exr")
MEAN_REL_MAX = 1e-4  # same seed, same scene: the tracer is the only difference
mi.set_log_level(mi.LogLevel.Error)
T = mi.ScalarTransform4f


pytestmark = pytest.mark.usefixtures("llvm_variant")


def _scene(kind: str, integrator=None, res=16, spp=8, textured_light=False, **bbh_params):
    """Suzanne under a rectangular area light and a point light, as meshes ('mesh'), as bbh
    shapes ('bbh') or as bbh shapes traced through one group BBH ('group', as `bbh render`
    loads scenes). The point light comes first: Mitsuba's loader moves meshes behind the other
    children, and with this order all three list their emitters alike (same seed, same samples)."""
    def shape(mesh, **extra):
        if kind == "mesh":
            return dict(mesh, **extra)
        return {"type": "bbh", "mesh": mesh, **bbh_params, **extra, **({"group_member": True} if kind == "group" else {})}

    radiance = {"type": "bitmap", "filename": SKY} if textured_light else {"type": "rgb", "value": 4.0}
    return mi.load_dict({
        "type": "scene",
        "integrator": integrator or {"type": "path"},
        "point": {"type": "point", "position": [2, 2, 3], "intensity": 5},
        "sensor": {"type": "perspective", "fov": 40,
                   "to_world": T().look_at(origin=[0, 0.5, 4], target=[0, 0, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": res, "height": res, "rfilter": {"type": "box"},
                            "sample_border": True},
                   "sampler": {"type": "independent", "sample_count": spp}},
        "obj": shape({"type": "obj", "filename": SUZANNE},
                     bsdf={"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.7, 0.4, 0.3]}}),
        "light": shape({"type": "rectangle", "to_world": T().translate([0, 2.5, 0]).rotate([1, 0, 0], 90).scale(0.8)},
                       emitter={"type": "area", "radiance": radiance}),
        **({GROUP_ID: {"type": "bbh", **bbh_params, "a": {"type": "ref", "id": "obj"}, "b": {"type": "ref", "id": "light"}}}
           if kind == "group" else {}),
    })


def _mean_rel(a, b) -> float:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.abs(a - b).sum() / max(np.abs(b).sum(), 1e-30))


def _render(scene, seed=3, **kw):
    return np.array(mi.render(scene, seed=seed, **kw))


def _bbh_shape(scene, sid="obj"):
    return next(s for s in scene.shapes() if s.id() == sid)


# ---------------------------------------------------------------------------------- keys

@pytest.mark.parametrize("kind", ["bbh", "group"])
@pytest.mark.parametrize("variant", ["llvm_ad_rgb", "scalar_rgb"])
def test_traverse_lists_the_meshes_keys_with_their_flags(variant, kind):
    mi.set_variant(variant)
    ours, theirs = mi.traverse(_scene(kind)), mi.traverse(_scene("mesh"))
    assert sorted(ours.keys()) == sorted(theirs.keys())
    for key in ("obj.vertex_positions", "obj.faces", "obj.vertex_normals", "obj.vertex_texcoords", "light.to_world"):
        assert key in ours.keys()
    for key in theirs.keys():
        assert ours.flags(key) == theirs.flags(key), key
        assert type(ours[key]) is type(theirs[key]), key
    assert np.array_equal(np.array(ours["obj.vertex_positions"]), np.array(theirs["obj.vertex_positions"]))


def test_mesh_attributes_are_listed_and_edited():
    mesh = mi.load_dict({"type": "obj", "filename": SUZANNE})
    n = mesh.vertex_count()
    mesh.add_attribute("vertex_color", 3, np.linspace(0, 1, 3 * n, dtype=np.float32).tolist())
    shape = mi.load_dict({"type": "bbh", "m": mesh})
    params = mi.traverse(shape)
    assert "vertex_color" in params.keys()
    params["vertex_color"] = mi.Float(np.full(3 * n, 0.25, np.float32))
    params.update()
    si = dr.zeros(mi.SurfaceInteraction3f, 4)
    si.prim_index, si.uv, si.shape = mi.UInt32([0, 1, 2, 3]), mi.Point2f(0.2, 0.3), mi.ShapePtr(shape)
    assert np.allclose(np.array(shape.eval_attribute_3("vertex_color", si)), 0.25)
    assert bool(dr.all(shape.has_attribute("vertex_color")))


# ---------------------------------------------------------------------------------- edits

def _edit_move(params):
    p = dr.unravel(mi.Point3f, params["obj.vertex_positions"])
    params["obj.vertex_positions"] = dr.ravel(p * 0.8 + mi.Vector3f(0.3, -0.1, 0.2))


def _edit_light(params):  # the rectangle's own parameter moves its vertices and its area
    params["light.to_world"] = T().translate([0.5, 2.0, 0.3]).rotate([1, 0, 0], 80).scale(1.6)


def _faces(params) -> np.ndarray:
    return np.array(params["obj.faces"]).reshape(-1, 3)


def _edit_flip_half(params):
    """New faces of the same count (half of them wound the other way), with the vertices moved
    too: Mitsuba's own mesh hands Embree new faces only with new positions (a faces-only edit
    keeps tracing the old ones there, while the bbh shape traces the new ones)."""
    f = _faces(params)
    f[::2] = f[::2, ::-1]
    params["obj.faces"] = mi.UInt32(f.ravel())
    _edit_move(params)


def _edit_drop(params):  # fewer faces
    params["obj.faces"] = mi.UInt32(_faces(params)[: len(_faces(params)) // 3].ravel())


@pytest.mark.parametrize("kind", ["bbh", "group"])
@pytest.mark.parametrize("edit, update", [(_edit_move, "refitted"), (_edit_light, "refitted"),
                                          (_edit_flip_half, "rebuilt"), (_edit_drop, "rebuilt")])
def test_edits_are_traced_as_on_the_mesh(edit, update, kind):
    scenes = {k: _scene(k, res=24) for k in (kind, "mesh")}
    before = _render(scenes[kind])
    for scene in scenes.values():
        params = mi.traverse(scene)
        edit(params)
        params.update()
    ours, theirs = _render(scenes[kind]), _render(scenes["mesh"])
    assert _mean_rel(ours, theirs) <= MEAN_REL_MAX
    assert _mean_rel(before, theirs) > 100 * MEAN_REL_MAX  # the edit shows
    if kind == "bbh":
        sid = "light" if edit is _edit_light else "obj"
        assert f"last update = {update}" in str(_bbh_shape(scenes[kind], sid))
    else:  # the members' own trees are never built: the group's follows
        assert f"group's last update = {update}" in str(_bbh_shape(scenes[kind]))
        assert "own BBH = not built" in str(_bbh_shape(scenes[kind]))
    assert np.allclose(np.array(scenes[kind].bbox().min), np.array(scenes["mesh"].bbox().min))
    assert np.allclose(np.array(scenes[kind].bbox().max), np.array(scenes["mesh"].bbox().max))


def test_area_light_follows_its_edit():
    """The emitter samples the moved surface: its area and the light it sends change as the mesh's."""
    scenes = {kind: _scene(kind, {"type": "direct"}) for kind in ("bbh", "mesh")}
    areas = []
    for scene in scenes.values():
        params = mi.traverse(scene)
        _edit_light(params)
        params.update()
        areas.append(float(dr.slice(_bbh_shape(scene, "light").surface_area())))
    assert areas[0] == pytest.approx(areas[1]) and areas[0] == pytest.approx(4 * 0.8**2 * 1.6**2 / 0.8**2, rel=1e-5)
    assert _mean_rel(_render(scenes["bbh"]), _render(scenes["mesh"])) <= MEAN_REL_MAX


def test_rebuild_threshold_decides_between_refit_and_rebuild():
    def moved(threshold):
        scene = _scene("bbh", rebuild_threshold=threshold)
        params = mi.traverse(scene)
        p = np.array(params["obj.vertex_positions"]).reshape(-1, 3)
        noisy = p + np.random.default_rng(4).normal(0, 0.05, p.shape).astype(np.float32)  # boxes grow
        params["obj.vertex_positions"] = mi.Float(noisy.ravel())
        params.update()
        return str(_bbh_shape(scene))
    assert "last update = rebuilt" in moved(1.0)
    assert "last update = refitted" in moved(1e6)


@pytest.mark.parametrize("key, value, message", [
    ("obj.vertex_positions", lambda p: np.where(np.arange(p.size) == 10, np.nan, p), r"obj\.vertex_positions: vertex 3 is not finite"),
    ("obj.vertex_positions", lambda p: p[:-1], r"obj\.vertex_positions: \d+ values, not a multiple of 3"),
    ("obj.faces", lambda f: np.where(np.arange(f.size) == 7, 10**6, f), r"obj\.faces: face 2 refers to vertex 1000000"),
    ("obj.faces", lambda f: f[:-2], r"obj\.faces: \d+ values, not a multiple of 3"),
    ("obj.vertex_normals", lambda n: n[:-3], r"obj\.vertex_normals: \d+ values, expected \d+ \(3 per vertex"),
    ("obj.vertex_texcoords", lambda t: t[:-2], r"obj\.vertex_texcoords: \d+ values, expected \d+ \(2 per vertex"),
])
def test_bad_edits_name_the_key_and_a_good_edit_recovers(key, value, message):
    scene = _scene("bbh")
    params = mi.traverse(scene)
    original = np.array(params[key])
    array_type = type(params[key])
    params[key] = array_type(value(original))
    with pytest.raises(RuntimeError, match=message):
        params.update()
    params = mi.traverse(scene)
    params[key] = array_type(original)
    params.update()
    assert np.isfinite(_render(scene)).all()


# ---------------------------------------------------------------------------------- refit (core)

def test_refit_gives_the_hits_of_a_tree_built_for_the_new_positions():
    v, f = bbh.named_mesh("bunny")
    o, d = bbh.article_rays(v, 60_000, seed=2)
    rng = np.random.default_rng(5)
    moved = (v * np.float32(1.7) + rng.normal(0, 0.002, v.shape).astype(np.float32) + np.float32(3.0)).astype(np.float32)
    o_moved = (o * np.float32(1.7) + np.float32(3.0)).astype(np.float32)
    refs = {robust: bbh.brute_force(moved, f, o_moved[:400], d[:400], robust=robust) for robust in (False, True)}
    for traversal in ("wide8", "wide", "dirheur", "baseline"):
        for robust in (False, True):
            refitted = bbh.BBH(v, f, builder="sah")
            refitted.trace(o[:8], d[:8], traversal=traversal)  # builds the wide layout before the refit
            built_cost = refitted.sah_cost(traversal)
            refitted.refit(moved)
            assert refitted.sah_cost(traversal) > built_cost  # the noise grew the boxes
            fresh = bbh.BBH(moved, f, builder="sah")
            a = refitted.trace(o_moved, d, traversal=traversal, robust=robust)
            b = fresh.trace(o_moved, d, traversal=traversal, robust=robust)
            if traversal == "wide8":  # ties go to the lower triangle: the tree's shape cannot show
                assert np.array_equal(a.prim, b.prim) and np.array_equal(a.t, b.t)
                assert np.array_equal(a.u, b.u) and np.array_equal(a.v, b.v)
            else:
                assert np.mean((a.prim == b.prim) & (a.t == b.t)) > 0.9999, (traversal, robust)
            assert np.mean(a.prim[:400] == refs[robust].prim) >= 0.995, (traversal, robust)
            # Back to the positions it was built for: the very tree that was built.
            refitted.refit(v)
            assert refitted.sah_cost(traversal) == pytest.approx(built_cost, rel=1e-6)


def test_refit_checks_its_input():
    v, f = bbh.icosahedron()
    bvh = bbh.BBH(v, f)
    with pytest.raises(ValueError, match="same vertex count"):
        bvh.refit(v[:-1])
    bad = v.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="vertex 3 is not finite"):
        bvh.refit(bad)


# ---------------------------------------------------------------------------------- gradients

def _translated(kind, integrator, mode, seed=0):
    """d(image)/d(theta) (forward) or d(mean)/d(theta) (reverse) for Suzanne moved along x.
    Without guiding: the octree's projections cost minutes here, and the same for both shapes."""
    scene = _scene(kind, {"type": integrator, "guiding": "none"}, res=16, spp=8)
    return translation_gradient(mi, dr, scene, "obj.vertex_positions", seed, mode)


def _agreement(a, b):
    return np.corrcoef(a, b)[0, 1], np.linalg.norm(a - b) / np.linalg.norm(b)


@pytest.mark.parametrize("integrator, kind", [("direct_projective", "bbh"), ("prb_projective", "bbh"),
                                              ("direct_projective", "group")])
def test_geometry_gradients_match_the_mesh(integrator, kind):
    ours, theirs = _translated(kind, integrator, "forward"), _translated("mesh", integrator, "forward")
    assert np.abs(theirs).max() > 0
    corr, rel_l2 = _agreement(ours, theirs)
    assert corr >= 0.98 and rel_l2 <= 0.1
    g_ours, g_theirs = _translated(kind, integrator, "reverse"), _translated("mesh", integrator, "reverse")
    assert abs(g_theirs) > 0 and abs(g_ours - g_theirs) <= 0.1 * abs(g_theirs)


@pytest.mark.parametrize("integrator", ["prb", "prbvolpath"])
def test_interior_gradients_match_the_mesh(integrator):
    """Reverse mode, per vertex: d(mean image)/d(vertex_positions). Moving vertices turns the
    normals and moves the shading points, the interior terms prb and prbvolpath differentiate."""
    def grad(kind):
        scene = _scene(kind, {"type": integrator}, res=16, spp=8)
        params = mi.traverse(scene)
        dr.enable_grad(params["obj.vertex_positions"])
        params.update()
        image = mi.render(scene, params, seed=1)
        dr.backward(dr.mean(image, axis=None))
        return np.array(dr.grad(params["obj.vertex_positions"])).ravel()
    ours, theirs = grad("bbh"), grad("mesh")
    assert np.abs(theirs).max() > 0
    corr, rel_l2 = _agreement(ours, theirs)
    assert corr >= 0.98 and rel_l2 <= 0.1


@pytest.mark.parametrize("kind", ["bbh", "group"])
@pytest.mark.parametrize("flags", [mi.RayFlags.All, mi.RayFlags.All | mi.RayFlags.FollowShape,
                                   mi.RayFlags.All | mi.RayFlags.DetachShape])
def test_ray_flags_act_as_on_the_mesh(flags, kind):
    """d t, d p and d uv of rays hitting Suzanne as it moves: the same for the mesh and the bbh shape."""
    out = []
    for kind in (kind, "mesh"):
        scene = _scene(kind)
        _, theta = translate(mi, dr, scene, "obj.vertex_positions", (0.3, 0, 1))
        x, y = np.meshgrid(np.linspace(-0.4, 0.4, 6), np.linspace(-0.4, 0.4, 6))
        ray = mi.Ray3f(mi.Point3f(mi.Float(x.ravel()), mi.Float(y.ravel()), 3.0), mi.Vector3f(0, 0, -1))
        si = scene.ray_intersect(ray, flags, False)
        dr.set_grad(theta, 1.0)
        grads = dr.forward_to(si.t, si.p, si.uv, flags=dr.ADFlag.Default | dr.ADFlag.AllowNoGrad)
        out.append([np.array(g) for g in grads] + [np.array(si.is_valid())])
    assert out[1][3].sum() > 10 and np.array_equal(out[0][3], out[1][3])
    for ours, theirs in zip(out[0][:3], out[1][:3]):
        assert np.allclose(ours, theirs, atol=1e-4)
    moving = np.abs(out[1][1]).max()  # the point follows the shape unless it is detached
    assert moving == 0 if flags & mi.RayFlags.DetachShape else moving > 0.5


def test_raw_preliminary_hits_carry_the_triangle_and_both_forms_give_one_interaction():
    scene, mesh_scene = _scene("bbh"), _scene("mesh")
    ray = mi.Ray3f(mi.Point3f(0.05, 0.1, 3.0), mi.Vector3f(0, 0, -1))
    pi = scene.ray_intersect_preliminary(ray)
    assert bool(dr.all(pi.is_valid())) and float(dr.slice(pi.prim_uv.y)) == -1.0
    si = pi.compute_surface_interaction(ray)
    # Mitsuba's form, as the projective integrators build it: the triangle and its barycentrics
    # (here Embree's, from the same mesh as a plain mesh).
    theirs = mesh_scene.ray_intersect_preliminary(ray)
    mitsuba_form = mi.PreliminaryIntersection3f(pi)
    mitsuba_form.prim_index, mitsuba_form.prim_uv = theirs.prim_index, theirs.prim_uv
    si2 = mitsuba_form.compute_surface_interaction(ray)
    assert int(dr.slice(pi.prim_uv.x)) == int(dr.slice(si.prim_index)) == int(dr.slice(si2.prim_index))
    assert np.allclose(np.array(si.p), np.array(si2.p), atol=1e-5)
    assert bool(dr.all(si.shape == mi.ShapePtr(_bbh_shape(scene)))) and bool(dr.all(si2.shape == si.shape))


# ---------------------------------------------------------------------------------- integrators

# Every integrator the 3.9.1 wheel ships (C++ plugins and Python AD integrators), with the
# nested integrators or settings it needs.
INTEGRATORS = [
    ("path", {}), ("volpath", {}), ("volpathmis", {}), ("direct", {}), ("ptracer", {}), ("depth", {}),
    ("aov", {"aovs": "dd:depth,nn:sh_normal"}), ("moment", {"nested": {"type": "path"}}),
    ("prb", {}), ("prb_basic", {}), ("prbvolpath", {}), ("direct_projective", {}), ("prb_projective", {}),
    ("volprim_rf_basic", {}),
]


@pytest.mark.parametrize("name, params", INTEGRATORS, ids=[n for n, _ in INTEGRATORS])
def test_every_integrator_renders_bbh_shapes_as_meshes(name, params):
    integrator = {"type": name, **params}
    textured = name in ("path", "ptracer")  # a spatially varying area light: eval_parameterization
    ours = _render(_scene("bbh", integrator, res=8, spp=4, textured_light=textured))
    theirs = _render(_scene("mesh", integrator, res=8, spp=4, textured_light=textured))
    assert ours.shape == theirs.shape and np.isfinite(ours).all()
    assert _mean_rel(ours, theirs) <= MEAN_REL_MAX


@pytest.mark.parametrize("name, params", [i for i in INTEGRATORS if i[0] in ("path", "volpath", "ptracer", "prb",
                                                                             "direct_projective", "aov")],
                         ids=lambda x: x if isinstance(x, str) else "")
def test_integrators_render_grouped_bbh_shapes_as_meshes(name, params):
    integrator = {"type": name, **params}
    textured = name in ("path", "ptracer")
    ours = _render(_scene("group", integrator, res=8, spp=4, textured_light=textured))
    theirs = _render(_scene("mesh", integrator, res=8, spp=4, textured_light=textured))
    assert _mean_rel(ours, theirs) <= MEAN_REL_MAX


@pytest.mark.parametrize("variant", ["llvm_ad_rgb", "scalar_rgb"])
def test_a_group_is_what_embree_sees_and_its_members_what_the_integrators_see(variant):
    mi.set_variant(variant)
    scene = _scene("group")
    by_class = {}
    for s in scene.shapes():
        by_class.setdefault(s.class_name(), []).append(s)
    assert len(by_class["BBHGroup"]) == 1 and len(by_class["BBHShape"]) == 2
    assert [s.primitive_count() for s in by_class["BBHShape"]] == [0, 0] and by_class["BBHGroup"][0].primitive_count() == 1
    ray = mi.Ray3f(mi.Point3f(0.05, 0.1, 3.0), mi.Vector3f(0, 0, -1))
    pi = scene.ray_intersect_preliminary(ray)
    si = scene.ray_intersect(ray)
    if variant.startswith("llvm"):
        # the group is the scene's only traced shape: on the scene route its hits name the member
        assert "scene route = taken" in str(by_class["BBHGroup"][0])
        assert bool(dr.all(pi.shape == mi.ShapePtr(_bbh_shape(scene, "obj"))))
        assert bool(dr.all(si.shape == mi.ShapePtr(_bbh_shape(scene, "obj"))))
        through_embree = _scene("group", scene_route=False)  # Embree calls the group back
        group = next(s for s in through_embree.shapes() if s.class_name() == "BBHGroup")
        assert "scene route = not taken" in str(group)
        assert bool(dr.all(through_embree.ray_intersect_preliminary(ray).shape == mi.ShapePtr(group)))
        assert bool(dr.all(through_embree.ray_intersect(ray).shape == mi.ShapePtr(_bbh_shape(through_embree, "obj"))))
    else:
        assert pi.shape.class_name() == "BBHGroup" and si.shape.id() == "obj"
    assert "group = yes" in str(_bbh_shape(scene))


def test_bbh_render_groups_the_scenes_meshes_with_the_same_image():
    from bbh.mitsuba.loading import load_scene

    path = SCENES_DIR / "cbox.xml"
    images = {}
    for group in (True, False):
        _, scene, edits = load_scene(path, "llvm_ad_rgb", res=24, spp=8, bbh_shapes={}, for_integrators=False,
                                     group_meshes=group)
        assert edits.grouped == (len(edits.wrapped) if group else 0) and len(edits.wrapped) >= 5
        assert any(s.class_name() == "BBHGroup" for s in scene.shapes()) == group
        images[group] = _render(scene)
    assert _mean_rel(images[True], images[False]) <= MEAN_REL_MAX


def _two_cubes(grouping: str, gap: float):
    """Two unit cubes whose centres lie `gap` apart, bbh shapes in one group. Lines crossing
    the group's box cross 12 / (4 gap + 6) of the cubes' boxes on average (Cauchy's formula:
    surface areas), more than one below gap 1.5."""
    def cube(x):
        return {"type": "bbh", "group_member": True, "bsdf": {"type": "diffuse"},
                "mesh": {"type": "cube", "to_world": T().translate([x, 0.1 * x, 0]).scale(0.5)}}
    return mi.load_dict({"type": "scene", "a": cube(-gap / 2), "b": cube(gap / 2),
                         GROUP_ID: {"type": "bbh", "grouping": grouping,
                                    "m1": {"type": "ref", "id": "a"}, "m2": {"type": "ref", "id": "b"}}})


@pytest.mark.parametrize("gap, together", [(0.5, True), (1.2, True), (2.0, False), (6.0, False)])
def test_auto_grouping_groups_only_meshes_whose_boxes_rays_cross_together(gap, together):
    scenes = {g: _two_cubes(g, gap) for g in ("always", "auto")}
    counts = {g: sorted(int(s.primitive_count()) for s in sc.shapes()) for g, sc in scenes.items()}
    assert counts["always"] == [0, 0, 1]  # the members report nothing: the group traces them
    assert counts["auto"] == ([0, 0, 1] if together else [0, 1, 1])
    group = next(s for s in scenes["auto"].shapes() if s.id() == GROUP_ID)
    assert ("each traced on its own" in str(group)) == (not together)
    # the same hits either way: every ray through both cubes' region, from both sides
    rng = np.random.default_rng(5)
    n = 4096
    x = rng.choice([-gap / 2, gap / 2], n) + rng.uniform(-0.7, 0.7, n)  # at either cube, and past its edges
    o = np.stack([x, 0.1 * x + rng.uniform(-0.7, 0.7, n), np.full(n, 3.0)], 1)
    d = np.stack([rng.uniform(-0.1, 0.1, n), rng.uniform(-0.1, 0.1, n), -np.ones(n)], 1)
    ray = mi.Ray3f(mi.Point3f(*(mi.Float(c.astype(np.float32)) for c in o.T)),
                   mi.Vector3f(*(mi.Float(c.astype(np.float32)) for c in d.T)))
    hits = {}
    for g, sc in scenes.items():
        si = sc.ray_intersect(ray)
        hits[g] = (np.asarray(si.t), np.asarray(si.p), np.asarray(si.prim_index), np.asarray(si.is_valid()))
    assert hits["always"][3].mean() > 0.3  # most rays hit a cube
    for a, b in zip(hits["always"], hits["auto"]):  # bitwise: the same triangles, the same refined t
        assert np.array_equal(a, b)


def test_bbh_render_leaves_apart_the_meshes_whose_boxes_overlap_little():
    from bbh.mitsuba.loading import load_scene
    from bbh.mitsuba.plugin_route import plugin_parts_report

    # the icosahedron above a wide floor under a small light: a ray crossing their box crosses
    # 0.61 of the three boxes. Through Embree (scene_route false, or the scalar variants) the
    # group leaves them apart; on the scene route (the scene holds nothing else) it traces them.
    for variant, params in (("llvm_ad_rgb", {"scene_route": False}), ("scalar_rgb", {})):
        mi.set_variant(variant)
        _, scene, edits = load_scene(SCENES_DIR / "icosahedron.xml", variant, res=8, spp=2, bbh_shapes=params,
                                     for_integrators=False)
        assert edits.grouped == 0 and edits.apart == len(edits.wrapped) == 3
        assert sorted(int(s.primitive_count()) for s in scene.shapes()) == [0, 1, 1, 1]
        report = plugin_parts_report(scene, edits, "path", "bbh", "wide8", "sah", False)
        assert "each traced on its own" in report["mesh BBH"] and report["scene route"].startswith("left out")
    mi.set_variant("llvm_ad_rgb")
    _, scene, edits = load_scene(SCENES_DIR / "icosahedron.xml", "llvm_ad_rgb", res=8, spp=2, bbh_shapes={},
                                 for_integrators=False)
    assert edits.grouped == len(edits.wrapped) == 3 and edits.apart == 0
    assert sorted(int(s.primitive_count()) for s in scene.shapes()) == [0, 0, 0, 1]
    assert "scene route = taken" in str(next(s for s in scene.shapes() if s.primitive_count()))
    assert plugin_parts_report(scene, edits, "path", "bbh", "wide8", "sah", False)["scene route"].startswith("taken")


def _instanced_scene(kind: str) -> dict:
    """A shapegroup of a cube, a rectangle and an analytic sphere, instanced twice (as Mitsuba's
    instancing render test has it); kind "group": the two meshes as bbh shapes of one group
    inside the shapegroup."""
    T = mi.ScalarTransform4f
    meshes = {"cube": {"type": "cube", "to_world": T().translate([-0.8, 0, 0]).scale(0.4),
                       "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.2, 0.5, 0.3]}}},
              "rect": {"type": "rectangle", "to_world": T().translate([0.8, 0, 0]).rotate([1, 0, 0], 80),
                       "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.9, 0.5, 0.9]}}}}
    if kind == "group":
        meshes = {k: {"type": "bbh", "id": k, "group_member": True, "bsdf": m.pop("bsdf"), "mesh": m}
                  for k, m in meshes.items()}
        meshes[GROUP_ID] = {"type": "bbh", **{f"_member_{k}": {"type": "ref", "id": k} for k in ("cube", "rect")}}
    parts = {"type": "shapegroup", **meshes,
             "sphere": {"type": "sphere", "radius": 0.3, "center": [0, 0, 0.8], "bsdf": {"type": "diffuse"}}}
    return {"type": "scene", "integrator": {"type": "path", "max_depth": 3},
            "sensor": {"type": "perspective", "to_world": T().look_at(origin=[0, -6, 1], target=[0, 0, 0], up=[0, 0, 1]),
                       "film": {"type": "hdrfilm", "width": 24, "height": 24},
                       "sampler": {"type": "independent", "sample_count": 8}},
            "light": {"type": "point", "position": [-3, -5, 2], "intensity": {"type": "rgb", "value": 80}},
            "parts": parts,
            "i1": {"type": "instance", "shapegroup": {"type": "ref", "id": "parts"}},
            "i2": {"type": "instance", "shapegroup": {"type": "ref", "id": "parts"},
                   "to_world": T().translate([0.4, 0, -1.2]).rotate([0, 0, 1], 30)}}


@pytest.mark.parametrize("variant", ["llvm_ad_rgb", "scalar_rgb"])
def test_a_group_inside_a_shapegroup_renders_the_meshes_images(variant):
    """A group of bbh shapes inside a shapegroup: the instanced hits make the members' surface
    interactions (in llvm variants the group's call is the third nested one, which Dr.Jit's
    symbolic calls once left empty: every instanced mesh came out black)."""
    mi.set_variant(variant)
    ours, theirs = (_render(mi.load_dict(_instanced_scene(k))) for k in ("group", "mesh"))
    assert theirs.mean() > 0.01  # the meshes are lit and in view
    assert _mean_rel(ours, theirs) <= MEAN_REL_MAX


def test_stokes_renders_bbh_shapes_in_a_polarized_variant():
    mi.set_variant("llvm_ad_mono_polarized")
    integrator = {"type": "stokes", "nested": {"type": "path"}}
    ours, theirs = (_render(_scene(k, integrator, res=8, spp=4)) for k in ("bbh", "mesh"))
    assert ours.shape[-1] > 4 and _mean_rel(ours, theirs) <= MEAN_REL_MAX


def test_the_readme_optimisation_loop_converges_as_over_the_mesh():
    """README's pose optimisation (bbh.comparisons.dropin_benchmark.PoseOptimisation): the bbh
    shape follows the mesh's trajectory, and both approach the true position."""
    from bbh.comparisons.dropin_benchmark import PoseOptimisation

    runs = {kind: PoseOptimisation(mi, dr, kind, lr=0.03, spp=4) for kind in ("mesh", "bbh")}
    for it in range(6):
        for run in runs.values():
            run.step(it)
    errors = {kind: run.error() for kind, run in runs.items()}
    start = float(np.hypot(0.12, -0.08))
    assert errors["mesh"] < 0.6 * start
    assert errors["bbh"] == pytest.approx(errors["mesh"], abs=1e-3)
    assert np.allclose(runs["bbh"].losses, runs["mesh"].losses, rtol=1e-2)
