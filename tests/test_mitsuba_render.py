"""Every project scene renders through the bbh_ integrators; accel=bbh and accel=mitsuba agree;
the integrators register, read their parameters and report what they used."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import bbh.mitsuba  # noqa: F401  (registers the integrators)
import mitsuba as mi

from bbh.mitsuba.render import render_file
from bbh.comparisons.image_stats import same_estimator_stats

SCENES_DIR = Path(__file__).resolve().parents[1] / "scenes"
SCENES = sorted(p.stem for p in SCENES_DIR.glob("*.xml"))
mi.set_log_level(mi.LogLevel.Error)  # the bunny's ASCII PLY warnings


def test_project_scenes_exist():
    assert set(SCENES) >= {"bunny", "suzanne", "icosahedron", "cbox", "point_lights", "envmap"}


@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.parametrize("integrator", ["bbh_path", "bbh_direct"])
def test_scene_renders(scene, integrator):
    r = render_file(SCENES_DIR / f"{scene}.xml", integrator=integrator, res=32, spp=4)
    assert r.image.shape == (32, 32, 3) and r.image.dtype == np.float32
    assert np.isfinite(r.image).all()
    assert r.image.mean() > 1e-3, "a lit scene renders black"
    assert r.rays >= 32 * 32 * 4 and r.timings["shadow_rays"] > 0
    assert r.parts["mesh BBH"].startswith("used")


@pytest.mark.parametrize("scene", ["cbox", "envmap"])
def test_accel_bbh_equals_accel_mitsuba(scene):
    """Same random numbers: the images differ only where the tracers disagree."""
    a = render_file(SCENES_DIR / f"{scene}.xml", integrator="bbh_path", res=64, spp=8, accel="bbh")
    b = render_file(SCENES_DIR / f"{scene}.xml", integrator="bbh_path", res=64, spp=8, accel="mitsuba")
    s = same_estimator_stats(a.image, b.image)
    assert s["mean_relative_difference"] < 1e-4 and s["differing_pixel_fraction"] < 1e-3, s
    assert a.rays > 0 and abs(a.rays - b.rays) <= 1e-3 * a.rays


def test_bbh_path_matches_native_path_sample_for_sample():
    """bbh_path draws Mitsuba path's random numbers in the same order: same seed, same image."""
    a = render_file(SCENES_DIR / "point_lights.xml", integrator="bbh_path", res=32, spp=4, seed=3)
    b = render_file(SCENES_DIR / "point_lights.xml", integrator="path", accel="mitsuba", res=32, spp=4, seed=3)
    c = render_file(SCENES_DIR / "point_lights.xml", integrator="path", accel="mitsuba", res=32, spp=4, seed=4)
    assert np.abs(a.image - b.image).max() < 1e-4
    assert np.abs(b.image - c.image).max() > 1e-2  # another seed is another image: the check can fail


def test_scene_integrator_maps_to_twin_and_parts_reported():
    # The integrator route (what cuda variants take): the scene's path becomes bbh_path.
    from bbh.mitsuba.integrator_route import render_integrator_route
    from bbh.mitsuba.render import choose_route
    from bbh.mitsuba.scene_xml import SceneFile

    scene = SceneFile(SCENES_DIR / "cbox.xml")
    assert choose_route("llvm_ad_rgb", "path", None) == "plugin"
    assert choose_route("cuda_ad_rgb", "path", None) == "integrators"
    assert choose_route("llvm_ad_rgb", "path", "bbh_path") == "integrators"
    assert scene.integrator[0] == "path"
    r = render_integrator_route(scene, None, spp=2, res=16, variant="llvm_ad_rgb", accel="bbh", traversal="wide",
                                builder="sah", robust=False, seed=0)
    assert r.integrator == "bbh_path" and r.parts["route"].startswith("integrators")
    assert "Sphere" in r.parts["analytic shapes"] and r.parts["analytic shapes"].startswith("used")
    assert r.parts["counters"].startswith("left out") and r.parts["robust mode"].startswith("off")
    r = render_file(SCENES_DIR / "suzanne.xml", res=16, spp=2, integrator="bbh_depth")
    assert r.parts["analytic shapes"].startswith("left out")  # rectangles are meshes in Mitsuba 3.9
    assert r.parts["shadow rays"].startswith("left out") and r.timings["shadow_rays"] == 0


def test_depth_matches_mitsuba_depth():
    a = render_file(SCENES_DIR / "bunny.xml", integrator="bbh_depth", res=32, spp=1)
    b = render_file(SCENES_DIR / "bunny.xml", integrator="depth", accel="mitsuba", res=32, spp=1)
    assert np.abs(a.image - b.image).max() < 1e-4 * max(1.0, float(b.image.max()))


def test_aov_and_cost_channels():
    a = render_file(SCENES_DIR / "icosahedron.xml", integrator="bbh_aov", res=16, spp=1)
    assert a.channels[3:] == ["t", "position.X", "position.Y", "position.Z", "normal.X", "normal.Y", "normal.Z",
                              "shape_index", "prim_index"]
    prim = a.image[..., a.channels.index("prim_index")]
    assert prim.max() >= 1 and prim.min() >= -1
    c = render_file(SCENES_DIR / "bunny.xml", integrator="bbh_cost", res=16, spp=1)
    assert c.channels[3:] == ["box_tests", "tri_tests"]
    box = c.image[..., c.channels.index("box_tests")]
    assert box.min() >= 1 and box.max() > box.min()  # the root is always tested; the bunny costs more
    assert c.parts["counters"].startswith("used")


def test_robust_mode_and_other_traversals_render_the_same_scene():
    base = render_file(SCENES_DIR / "suzanne.xml", integrator="bbh_direct", res=32, spp=2).image
    for kw in ({"robust": True}, {"traversal": "baseline"}, {"builder": "sah", "traversal": "ordered"}):
        img = render_file(SCENES_DIR / "suzanne.xml", integrator="bbh_direct", res=32, spp=2, **kw).image
        s = same_estimator_stats(img, base)
        assert s["differing_pixel_fraction"] < 1e-2, (kw, s)


def test_integrators_load_from_dict_with_parameters():
    for name in bbh.mitsuba.INTEGRATOR_NAMES:
        integ = mi.load_dict({"type": name, "traversal": "ordered", "builder": "sah", "robust": True})
        assert "ordered" in integ.to_string()
    with pytest.raises(Exception, match="accel"):
        mi.load_dict({"type": "bbh_path", "accel": "optix"})
    with pytest.raises(Exception, match="accel='bbh'"):
        mi.load_dict({"type": "bbh_cost", "accel": "mitsuba"})
