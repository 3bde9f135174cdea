"""The scene route (plugin/mitsuba_cpp/scene_route.h): a scene whose only traced geometry is one
bbh shape (a group of all its meshes, or a lone shape) is traced past Embree's top level, and
only such a scene. Its hits are those of the same scene through Embree (scene_route = false),
bit for bit: surface interactions, shadow tests and images, on rays that graze the shape's box,
start far away, inside it or carry NaN, after edits through mi.traverse, and for gradients."""
from __future__ import annotations

import numpy as np
import pytest

import bbh.mitsuba  # noqa: F401  (makes the plugin loadable)
import drjit as dr
import mitsuba as mi

from bbh.mitsuba.scene_load import GROUP_ID, takes_scene_route

mi.set_log_level(mi.LogLevel.Error)
T = mi.ScalarTransform4f


pytestmark = pytest.mark.usefixtures("llvm_variant")


def _scene(route: bool, group: bool = True, extra: dict | None = None, spp: int = 4):
    """Two cubes and a floor as bbh shapes, grouped (the group the only traced shape) or one
    cube alone; `extra`: more scene objects (a Mitsuba shape takes the route away)."""
    def shape(mesh, **more):
        return {"type": "bbh", "mesh": mesh, "scene_route": route, **({"group_member": True} if group else {}), **more}

    d = {"type": "scene", "integrator": {"type": "direct"},
         "light": {"type": "point", "position": [1.5, 3, 2], "intensity": 20},
         "sensor": {"type": "perspective", "fov": 45,
                    "to_world": T().look_at(origin=[0.5, 1.5, 4], target=[0, 0, 0], up=[0, 1, 0]),
                    "film": {"type": "hdrfilm", "width": 24, "height": 24, "rfilter": {"type": "box"}},
                    "sampler": {"type": "independent", "sample_count": spp}},
         "a": shape({"type": "cube", "to_world": T().translate([-0.6, 0, 0]).rotate([0, 1, 0], 30).scale(0.4)})}
    if group:
        d["b"] = shape({"type": "cube", "to_world": T().translate([0.7, 0.2, -0.3]).scale([0.3, 0.6, 0.3])})
        d["floor"] = shape({"type": "rectangle", "to_world": T().translate([0, -0.5, 0]).rotate([1, 0, 0], -90).scale(3)})
        d[GROUP_ID] = {"type": "bbh", "scene_route": route,
                       **{f"m_{k}": {"type": "ref", "id": k} for k in ("a", "b", "floor")}}
    d.update(extra or {})
    return mi.load_dict(d)


def _routed(scene) -> bool:
    return takes_scene_route(scene)


def _rays(n: int = 4096, seed: int = 3):
    """Rays of every kind the route's box test meets: from all around and from inside the
    shapes' box, grazing its faces and edges, from far away, axis-parallel, short, and NaN."""
    rng = np.random.default_rng(seed)
    o = rng.uniform(-4, 4, (n, 3))
    d = rng.normal(size=(n, 3))
    q = n // 8
    o[:q] = rng.uniform(-0.8, 0.8, (q, 3))                             # inside the box
    o[q:2 * q] = rng.normal(size=(q, 3)) * 1e5                          # far away, aimed at it
    d[q:2 * q] = rng.uniform(-0.5, 0.5, (q, 3)) - o[q:2 * q]
    d[2 * q:3 * q] = 0.0                                                 # axis-parallel
    d[2 * q:3 * q, 0] = np.where(rng.random(q) < 0.5, -1.0, 1.0)
    o[3 * q:4 * q, 1] = np.float32(-0.5)                                 # in the floor's plane
    d[3 * q:4 * q, 1] = 0.0
    o[4 * q:4 * q + 8] = np.nan                                          # NaN
    d[4 * q + 8:4 * q + 16, 2] = np.nan
    tmax = np.full(n, np.inf, np.float32)
    tmax[5 * q:6 * q] = rng.uniform(0, 2, q)                            # short
    ray = mi.Ray3f(mi.Point3f(*o.T.astype(np.float32)), mi.Vector3f(*d.T.astype(np.float32)))
    ray.maxt = mi.Float(tmax)
    return ray


def _hits(scene, ray):
    si = scene.ray_intersect(ray)
    ids = dr.reinterpret_array(mi.UInt32, si.shape)
    return {"t": np.array(si.t), "p": np.array(si.p), "n": np.array(si.n), "uv": np.array(si.uv),
            "sh_n": np.array(si.sh_frame.n), "prim": np.array(si.prim_index), "shape": np.array(ids),
            "occluded": np.array(scene.ray_test(ray))}


def _shape_names(scene, shape_ids):
    names = {0: ""}
    for s in scene.shapes():
        names[int(np.array(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s)))[0])] = s.id()
    return [names[int(i)] for i in shape_ids]


def _assert_same_hits(ours, embree, routed_scene, embree_scene):
    for key in ("t", "p", "n", "uv", "sh_n", "prim", "occluded"):
        np.testing.assert_array_equal(ours[key], embree[key], err_msg=key)
    assert _shape_names(routed_scene, ours["shape"]) == _shape_names(embree_scene, embree["shape"])


def test_the_route_is_taken_only_where_one_bbh_shape_is_the_scene_s_geometry():
    assert _routed(_scene(True))
    assert _routed(_scene(True, group=False))
    assert not _routed(_scene(False))  # scene_route = false
    assert not _routed(_scene(True, extra={"ball": {"type": "sphere", "radius": 0.2}}))  # Embree joins the sphere
    two = _scene(True, group=False, extra={"c": {"type": "bbh", "mesh": {"type": "cube"}}})
    assert not _routed(two)  # two traced shapes
    mi.set_variant("scalar_rgb")
    assert not _routed(_scene(True))  # llvm variants only


@pytest.mark.parametrize("group", [True, False], ids=["group", "lone shape"])
def test_hits_and_shadow_tests_are_embree_s_bit_for_bit(group):
    routed, embree = _scene(True, group), _scene(False, group)
    assert _routed(routed) and not _routed(embree)
    ray = _rays()
    ours, theirs = _hits(routed, ray), _hits(embree, ray)
    assert 200 < np.isfinite(ours["t"]).sum() < 3500 and ours["occluded"].sum() > 200  # the rays hit and miss
    _assert_same_hits(ours, theirs, routed, embree)


def test_a_group_s_hit_names_the_member_and_its_triangle():
    scene = _scene(True)
    ray = mi.Ray3f(mi.Point3f(0.7, 0.2, 3), mi.Vector3f(0, 0, -1))  # into cube b's front face
    pi = scene.ray_intersect_preliminary(ray)
    assert _shape_names(scene, np.array(dr.reinterpret_array(mi.UInt32, pi.shape))) == ["b"]
    si = scene.ray_intersect(ray)
    assert int(np.array(si.prim_index)[0]) == int(np.array(pi.prim_index)[0])
    assert float(np.array(pi.prim_uv.y)[0]) == -1.0  # the bbh shape's form: the triangle in prim_uv.x
    assert float(np.array(pi.prim_uv.x)[0]) == float(np.array(pi.prim_index)[0])


def test_images_are_embree_s_bit_for_bit():
    routed, embree = _scene(True, spp=16), _scene(False, spp=16)
    np.testing.assert_array_equal(np.array(mi.render(routed, seed=5)), np.array(mi.render(embree, seed=5)))


def test_edits_through_mi_traverse_are_followed():
    routed, embree = _scene(True), _scene(False)
    ray = _rays(2048, seed=9)
    for scene in (routed, embree):
        params = mi.traverse(scene)
        v = np.array(params["b.vertex_positions"]).reshape(-1, 3)
        params["b.vertex_positions"] = mi.Float((v + [0.0, 0.5, 0.4]).ravel())
        params.update()
    assert _routed(routed)
    ours, theirs = _hits(routed, ray), _hits(embree, ray)
    _assert_same_hits(ours, theirs, routed, embree)
    # the edit is traced: a ray at the moved cube's new place hits it
    moved = _hits(routed, mi.Ray3f(mi.Point3f(0.7, 0.7, 3), mi.Vector3f(0, 0, -1)))
    assert _shape_names(routed, moved["shape"]) == ["b"] and abs(moved["t"][0] - (3 - 0.1 - 0.3)) < 1e-5


def test_geometry_gradients_are_embree_s():
    grads = []
    for route in (True, False):
        scene = _scene(route)
        params = mi.traverse(scene)
        key = "a.vertex_positions"
        dr.enable_grad(params[key])
        params.update()
        si = scene.ray_intersect(_rays(1024, seed=4))
        loss = dr.sum(dr.select(si.is_valid(), si.p.x + si.p.y, 0.0))
        dr.backward(loss)
        grads.append(np.array(dr.grad(params[key])))
    assert np.abs(grads[0]).sum() > 0
    # the same hits and interactions; the reverse pass scatter-adds the lanes' gradients into
    # each vertex in whatever order the threads reach them (a few ulps between any two runs)
    np.testing.assert_allclose(grads[0], grads[1], rtol=1e-6, atol=1e-6)


WIDTH_CHECK = """
import ctypes, os, sys
import numpy as np
import bbh.mitsuba
import drjit as dr, mitsuba as mi
core = ctypes.CDLL(os.path.join(os.path.dirname(dr.__file__), "libdrjit-core.so"))
set_target = core._Z19jit_llvm_set_targetPKcS0_j  # drjit-core's C++ jit_llvm_set_target (drjit 1.5.0)
set_target.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_uint32]
width = core._Z21jit_llvm_vector_widthv
width.restype = ctypes.c_uint32
mi.set_variant("llvm_ad_rgb")
set_target(b"haswell", b"+avx,+avx2,+fma,+f16c,+bmi,+bmi2,+sse4.2", int(sys.argv[1]))
assert width() == int(sys.argv[1])
sys.path.insert(0, sys.argv[2])
import test_scene_route as t
for group in (True, False):
    routed, embree = t._scene(True, group), t._scene(False, group)
    assert t._routed(routed) and not t._routed(embree)
    ray = t._rays()
    t._assert_same_hits(t._hits(routed, ray), t._hits(embree, ray), routed, embree)
routed, embree = t._scene(True, spp=16), t._scene(False, spp=16)
assert np.array_equal(np.array(mi.render(routed, seed=5)), np.array(mi.render(embree, seed=5)))
print("ok")
"""


@pytest.mark.parametrize("width", [4, 16])
def test_other_dr_jit_widths_take_the_route_with_embree_s_hits(width):
    """Dr.Jit's llvm width decides which Embree entry points a scene holds (16 lanes on AVX-512
    machines): the route's 4- and 16-lane entry points, checked here by setting the width (in a
    process of its own: the width is global)."""
    import subprocess
    import sys
    from pathlib import Path

    run = subprocess.run([sys.executable, "-c", WIDTH_CHECK, str(width), str(Path(__file__).parent)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0 and run.stdout.strip().endswith("ok"), run.stderr[-2000:]
