"""The C++ `bbh` shape plugin: loads from XML and dicts in the CPU variants, and Mitsuba's own
integrators render it as they render the same mesh (same seed: the tracer is the only
difference), including media, instancing, area emitters and the projective integrators; bad
input gets Mitsuba's clear errors."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import bbh.mitsuba  # noqa: F401  (makes the plugin loadable)
import mitsuba as mi

from bbh.mitsuba.render import render_file
from bbh.names import BUILDERS
from bbh.mitsuba.scene_load import load_scene_edited
from bbh.mitsuba.shape_plugin import available

SCENES_DIR = Path(__file__).resolve().parents[1] / "scenes"
SUZANNE = str(SCENES_DIR / "meshes" / "suzanne.obj")
MEAN_REL_MAX = 1e-4
mi.set_log_level(mi.LogLevel.Error)

def test_plugin_is_installed_with_the_package():
    ok, where = available()
    assert ok, where  # the build must ship it: without it every scene falls back to nothing


@pytest.fixture(params=["llvm_ad_rgb", "scalar_rgb"])
def variant(request):
    mi.set_variant(request.param)
    yield request.param
    mi.set_variant("llvm_ad_rgb")


def _scene(shapes: dict, integrator: dict, res=24, spp=8):
    T = mi.ScalarTransform4f
    d = {"type": "scene", "integrator": integrator,
         "sensor": {"type": "perspective",
                    "to_world": T().look_at(origin=[0, 0.5, 4.5], target=[0, 0, 0], up=[0, 1, 0]),
                    "film": {"type": "hdrfilm", "width": res, "height": res, "rfilter": {"type": "box"}},
                    "sampler": {"type": "independent", "sample_count": spp}},
         "light": {"type": "constant", "radiance": 0.5},
         "floor": {"type": "rectangle", "to_world": T().translate([0, -1.2, 0]).rotate([1, 0, 0], -90).scale(4)}}
    d.update(shapes)
    return mi.load_dict(d)


def _wrapped(mesh: dict, **params) -> dict:
    """The same mesh as a bbh shape: BSDF, emitter and media move onto the bbh shape."""
    mesh = dict(mesh)
    moved = {k: mesh.pop(k) for k in list(mesh) if k in ("bsdf", "emitter", "interior", "exterior")}
    return {"type": "bbh", "mesh": mesh, **moved, **params}


def _mean_rel(a, b) -> float:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.abs(a - b).sum() / max(np.abs(b).sum(), 1e-30))


def _same_render(shapes_native: dict, shapes_bbh: dict, integrator: dict, **kw):
    a = np.array(mi.render(_scene(shapes_bbh, integrator, **kw), seed=5))
    b = np.array(mi.render(_scene(shapes_native, integrator, **kw), seed=5))
    assert np.isfinite(a).all() and b.mean() > 0
    return _mean_rel(a, b)


SUZ = {"type": "obj", "filename": SUZANNE,
       "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.7, 0.3, 0.2]}}}


def test_loads_from_dict_with_nested_mesh_and_filename(variant):
    nested = mi.load_dict({"type": "bbh", "m": {"type": "obj", "filename": SUZANNE}})
    by_file = mi.load_dict({"type": "bbh", "filename": SUZANNE, "traversal": "dirheur", "builder": "median"})
    native = mi.load_dict({"type": "obj", "filename": SUZANNE})
    for s in (nested, by_file):
        assert s.class_name() == "BBHShape"
        assert np.allclose(np.array(s.bbox().min), np.array(native.bbox().min))
        assert s.effective_primitive_count() == native.face_count() == 968


def test_loads_from_xml(tmp_path):
    xml = tmp_path / "s.xml"
    xml.write_text(f"""<scene version="3.0.0">
        <shape type="bbh" id="monkey">
            <string name="filename" value="{SUZANNE}"/>
            <string name="traversal" value="wide"/>
            <boolean name="robust" value="true"/>
            <transform name="to_world"><translate x="10"/></transform>
            <bsdf type="conductor"/>
        </shape></scene>""")
    scene = mi.load_file(str(xml))
    (shape,) = scene.shapes()
    assert shape.class_name() == "BBHShape" and shape.id() == "monkey"
    assert shape.bsdf().class_name() == "SmoothConductor"
    assert shape.bbox().min[0] > 8  # to_world reached the loaded mesh


@pytest.mark.parametrize("integrator", [{"type": "path"}, {"type": "direct"},
                                        {"type": "aov", "aovs": "dd.y:depth,nn:sh_normal,gn:geo_normal,uv:uv,"
                                                                "dpdu:dp_du,pi:prim_index"}],
                         ids=["path", "direct", "aov"])
def test_native_integrators_match_the_mesh(variant, integrator):
    assert _same_render({"s": SUZ}, {"s": _wrapped(SUZ)}, integrator) <= MEAN_REL_MAX


@pytest.mark.parametrize("integrator", ["direct_projective", "prb"])
def test_python_integrators_match_the_mesh(integrator):
    mi.set_variant("llvm_ad_rgb")
    assert _same_render({"s": SUZ}, {"s": _wrapped(SUZ)}, {"type": integrator}) <= MEAN_REL_MAX


@pytest.mark.parametrize("traversal", ["baseline", "dirheur", "wide"])
def test_every_traversal_and_robust_mode_match(traversal):
    mi.set_variant("llvm_ad_rgb")
    for robust in (False, True):
        err = _same_render({"s": SUZ}, {"s": _wrapped(SUZ, traversal=traversal, robust=robust)}, {"type": "path"})
        assert err <= MEAN_REL_MAX, (traversal, robust, err)


@pytest.mark.parametrize("builder", BUILDERS)
def test_every_builder_matches(builder):
    mi.set_variant("llvm_ad_rgb")
    err = _same_render({"s": SUZ}, {"s": _wrapped(SUZ, builder=builder)}, {"type": "path"})
    assert err <= MEAN_REL_MAX, (builder, err)


def test_medium_boundary_volpath(variant):
    inside = {"type": "obj", "filename": SUZANNE, "bsdf": {"type": "dielectric"},
              "interior": {"type": "homogeneous", "sigma_t": 2.0, "albedo": 0.8}}
    err = _same_render({"s": inside}, {"s": _wrapped(inside)}, {"type": "volpath", "max_depth": 8})
    assert err <= MEAN_REL_MAX


def test_emitting_bbh_mesh_samples_and_weighs_like_the_mesh(variant):
    emitting = {"type": "obj", "filename": SUZANNE, "emitter": {"type": "area", "radiance": 3.0}}
    # Emitter sampling alone, BSDF sampling alone and both (MIS): each must agree.
    for integ in ({"type": "direct", "emitter_samples": 1, "bsdf_samples": 0},
                  {"type": "direct", "emitter_samples": 0, "bsdf_samples": 1}, {"type": "path"}):
        assert _same_render({"s": emitting}, {"s": _wrapped(emitting)}, integ) <= MEAN_REL_MAX, integ


def test_inside_shapegroup_instances(variant):
    T = mi.ScalarTransform4f

    def instanced(shape):
        ref = {"type": "ref", "id": "g"}
        return {"g": {"type": "shapegroup", "s": shape},
                "i1": {"type": "instance", "shapegroup": ref, "to_world": T().translate([-0.8, 0, 0]).scale(0.5)},
                "i2": {"type": "instance", "shapegroup": ref, "to_world": T().translate([0.8, 0, 0]).scale(0.5)}}

    assert _same_render(instanced(SUZ), instanced(_wrapped(SUZ)), {"type": "path"}) <= MEAN_REL_MAX


def test_several_nested_meshes_are_merged():
    mi.set_variant("llvm_ad_rgb")
    T = mi.ScalarTransform4f
    grey = {"type": "ref", "id": "grey"}
    a = {"type": "rectangle", "to_world": T().translate([-1, 0, 0]).scale(0.5), "bsdf": grey}
    b = {"type": "cube", "to_world": T().translate([1, 0, 0]).scale(0.4), "bsdf": grey}
    shared = {"grey": {"type": "diffuse", "id": "grey"}}
    err = _same_render({**shared, "a": a, "b": b}, {**shared, "ab": {"type": "bbh", "a": a, "b": b}}, {"type": "path"})
    assert err <= MEAN_REL_MAX
    scene = _scene({**shared, "ab": {"type": "bbh", "a": a, "b": b}}, {"type": "path"})
    assert sorted(s.effective_primitive_count() for s in scene.shapes()) == [2, 2 + 12]
    with pytest.raises(RuntimeError, match="must share one BSDF"):
        mi.load_dict({"type": "bbh", "a": {"type": "rectangle"}, "b": {"type": "cube"}})


@pytest.mark.parametrize("props, message", [
    ({}, "needs a nested mesh"),
    ({"filename": "/no/such/mesh.ply"}, "file not found"),
    ({"filename": SUZANNE, "traversal": "sideways"}, "traversal must be one of"),
    ({"filename": SUZANNE, "builder": "octree"}, "unknown builder 'octree'"),
    ({"filename": SUZANNE, "leaf_size": 0}, "leaf_size must be between"),
    ({"filename": SUZANNE, "leaf": 4}, "leaf"),                      # unknown parameter
    ({"filename": SUZANNE[:-3] + "txt"}, "must name a .ply, .obj or .serialized"),
    ({"filename": SUZANNE, "m": {"type": "obj", "filename": SUZANNE}}, "not both"),
    ({"m": {"type": "obj", "filename": SUZANNE, "emitter": {"type": "area"}}}, "declare the area emitter"),
    ({"m": {"type": "obj", "filename": SUZANNE}, "to_world": mi.ScalarTransform4f()}, "belongs on the nested mesh"),
])
def test_bad_input_gives_a_clear_error(props, message):
    mi.set_variant("llvm_ad_rgb")
    with pytest.raises(RuntimeError, match=message):
        mi.load_dict({"type": "bbh", **props})


def test_scene_rewrite_wraps_every_mesh_and_keeps_the_image():
    """bbh render's route: the project's Cornell box, its meshes swapped for bbh shapes."""
    mi.set_variant("llvm_ad_rgb")
    path = SCENES_DIR / "cbox.xml"
    native, _ = load_scene_edited(mi, path, "llvm_ad_rgb", res=32, spp=8)
    ours, edits = load_scene_edited(mi, path, "llvm_ad_rgb", res=32, spp=8, bbh_shapes={"traversal": "wide"})
    names = sorted(s.class_name() for s in ours.shapes())
    assert names.count("BBHShape") == len(edits.wrapped) >= 5 and "Sphere" in names
    assert "BBHShape" not in [s.class_name() for s in native.shapes()]
    assert edits.mesh_count == 8 and edits.film == (32, 32) and edits.spp == 8
    a, b = np.array(mi.render(ours, seed=2)), np.array(mi.render(native, seed=2))
    assert _mean_rel(a, b) <= MEAN_REL_MAX


def test_render_file_takes_the_plugin_route_and_reports_it():
    r = render_file(SCENES_DIR / "cbox.xml", res=16, spp=2)
    assert r.integrator == "path" and r.timings["route"] == "plugin"
    assert r.parts["mesh BBH"].startswith("used:") and "sphere" in r.parts["analytic shapes"]
    native = render_file(SCENES_DIR / "cbox.xml", res=16, spp=2, accel="mitsuba")
    assert native.parts["mesh BBH"].startswith("left out")
    assert _mean_rel(r.image, native.image) <= MEAN_REL_MAX


def test_res_and_spp_work_on_any_film(tmp_path):
    """A film not sized by $res: width set, height keeps the aspect ratio."""
    text = (SCENES_DIR / "suzanne.xml").read_text()
    xml = tmp_path / "wide.xml"
    text = text.replace('value="$res"/>\n            <integer name="height" value="$res"/>',
                        'value="80"/>\n            <integer name="height" value="40"/>')
    xml.write_text(text.replace('"meshes/suzanne.obj"', f'"{SUZANNE}"'))
    assert "$res" not in xml.read_text().split("<film")[1].split("</film>")[0]
    r = render_file(xml, res=32, spp=1)
    assert r.image.shape[:2] == (16, 32)


@pytest.mark.parametrize("scene", sorted(p.stem for p in SCENES_DIR.glob("*.xml")))
def test_project_scenes_same_seed_same_image(scene):
    """Each project scene with its own integrator, over bbh shapes and over Mitsuba's meshes."""
    a = render_file(SCENES_DIR / f"{scene}.xml", res=24, spp=4, seed=1)
    b = render_file(SCENES_DIR / f"{scene}.xml", res=24, spp=4, seed=1, accel="mitsuba")
    assert a.parts["mesh BBH"].startswith("used") and b.parts["mesh BBH"].startswith("left out")
    assert _mean_rel(a.image, b.image) <= MEAN_REL_MAX


def test_direct_calls_on_the_shape_in_llvm():
    """Outside Embree (a Python call on the shape itself) the shape traces a whole wavefront."""
    mi.set_variant("llvm_ad_rgb")
    ours = mi.load_dict({"type": "bbh", "filename": SUZANNE})
    scene = mi.load_dict({"type": "scene", "m": {"type": "obj", "filename": SUZANNE}})
    rng = np.random.default_rng(0)
    d = rng.normal(size=(3, 2000)).astype(np.float32) * 0.15
    d[2] = -1
    ray = mi.Ray3f(mi.Point3f(0.1, 0.2, 5.0), mi.Vector3f(d))
    pa, pb = ours.ray_intersect_preliminary(ray), scene.ray_intersect_preliminary(ray)
    ta, tb = np.array(pa.t), np.array(pb.t)
    assert np.isfinite(tb).sum() > 500 and np.array_equal(np.isfinite(ta), np.isfinite(tb))
    assert np.allclose(ta[np.isfinite(tb)], tb[np.isfinite(tb)], rtol=1e-5)
    assert np.array_equal(np.array(ours.ray_test(ray)), np.array(scene.ray_test(ray)))


def test_native_builtins_leaves_rectangles_and_cubes_to_mitsuba():
    r = render_file(SCENES_DIR / "cbox.xml", res=16, spp=2, native_builtins=True)
    native = render_file(SCENES_DIR / "cbox.xml", res=16, spp=2, accel="mitsuba")
    assert "1 bbh shapes wrapping 1 meshes" in r.parts["mesh BBH"]  # the bunny only
    assert "cube, rectangle" in r.parts["built-in meshes"]
    assert _mean_rel(r.image, native.image) <= MEAN_REL_MAX


def test_a_wide_shape_keeps_only_the_layout_it_reads():
    """With a wide traversal the binary tree is dropped after the collapse: the bunny's bbh shape
    holds at most Embree's ~65 bytes per triangle."""
    mi.set_variant("llvm_ad_rgb")
    bunny = str(SCENES_DIR / "meshes" / "bunny.ply")
    sizes = {}
    for traversal in ("wide8", "dirheur"):
        text = str(mi.load_dict({"type": "bbh", "filename": bunny, "traversal": traversal}))
        sizes[traversal] = int(text.split("memory = ")[1].split(" bytes")[0]) / 69451
    assert sizes["wide8"] <= 65 and sizes["dirheur"] > 50
