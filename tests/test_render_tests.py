"""Mitsuba's render-test statistic (bbh.comparisons.render_tests) on synthetic images: the
p-values, the Sidak threshold, the 99.75 % rule at its boundary, the variance floor, the colour
conversion, and which files make a render-test case."""
from __future__ import annotations

import numpy as np
import pytest

import bbh  # noqa: F401  (sets Dr.Jit's libLLVM before mitsuba is imported)
import drjit as dr
import mitsuba as mi

from bbh.comparisons import render_tests as rt


def _mitsuba_style_p(mean, spp, ref, var):
    """The p-value as Mitsuba's test computes it, with Dr.Jit's float32 erf: an independent
    evaluation of the same formula to check ours against."""
    var = np.maximum(var, 1e-4)
    z = np.abs(mean - ref) * np.sqrt(spp / var)
    cdf = (1.0 - dr.erf(-dr.scalar.ArrayXf(z.flatten()) / dr.sqrt(2.0))) * 0.5
    return 2.0 * (1.0 - np.array(cdf).reshape(z.shape))


def test_p_values_match_mitsubas_formula():
    rng = np.random.default_rng(1)
    ref = rng.uniform(0, 2, (16, 16, 3)).astype(np.float32)
    var = rng.uniform(0, 0.5, (16, 16, 3)).astype(np.float32)
    mean = (ref + rng.normal(0, 0.05, ref.shape)).astype(np.float32)
    ours = rt.z_test_pvalues(mean, 64, ref, var)
    theirs = _mitsuba_style_p(mean, 64, ref, var)
    assert ours.dtype == np.float32
    np.testing.assert_allclose(ours, theirs, rtol=1e-5, atol=2e-7)
    assert ours.min() < 0.01 and ours.max() > 0.5  # the sample spans the range


def test_sidak_alpha_and_budget():
    assert rt.sidak_alpha(48 * 48) == pytest.approx(1 - 0.99 ** (1 / 2304))
    assert rt.sidak_alpha(48 * 48) == pytest.approx(4.362e-6, rel=1e-3)
    assert rt.spp_for(48 * 48) == 868 and rt.spp_for(480 * 480) == 8 and rt.spp_for(10**7) == 1


def _noisy(rng, ref, var, spp):
    return (ref + rng.normal(0, 1, ref.shape) * np.sqrt(var / spp)).astype(np.float32)


def test_unbiased_noise_passes_and_a_bias_fails():
    rng = np.random.default_rng(2)
    ref = rng.uniform(0.1, 1, (48, 48, 3)).astype(np.float32)
    var = rng.uniform(0.05, 0.3, ref.shape).astype(np.float32)
    spp = 100
    good = _noisy(rng, ref, var, spp)
    t = rt.render_test(good, spp, ref, var)
    assert t["passed"] and t["passing_fraction"] > 0.999 and t["success"].shape == ref.shape
    bad = good.copy()
    bad[:4, :, :] += 8 * np.sqrt(var[:4] / spp)  # 8 sigma off in 4 of 48 rows: 8 % of the pixels
    t = rt.render_test(bad, spp, ref, var)
    assert not t["passed"] and 0.9 < t["passing_fraction"] < 0.93
    assert not t["success"][:4].any() and t["success"][4:].mean() > 0.999
    scaled = rt.render_test(good * np.float32(2.0), spp, ref, var)  # twice as bright
    assert not scaled["passed"]


def test_the_pass_rule_at_its_boundary():
    """20x20 pixels: 99.75 % is 399 passing pixels; channels count a third of a pixel each."""
    ref = np.full((20, 20, 3), 0.5, np.float32)
    var = np.full_like(ref, 0.01)
    img = ref.copy()
    img[0, 0, :] += 10.0  # one pixel wrong in all channels: 399 of 400 pass
    assert rt.render_test(img, 16, ref, var)["passed"]
    img[0, 1, 0] += 10.0  # a third of a pixel more: 398.67 < 399
    t = rt.render_test(img, 16, ref, var)
    assert not t["passed"] and t["passing_pixels"] == pytest.approx(400 - 4 / 3)
    assert t["required_pixels"] == pytest.approx(399.0)


def test_variance_is_floored_and_nan_fails():
    ref = np.zeros((10, 10, 3), np.float32)
    var = np.zeros_like(ref)          # a noise-free reference: the floor 1e-4 applies
    img = np.full_like(ref, 0.002)    # Z = 0.002 * sqrt(1 / 1e-4) = 0.2
    p = rt.z_test_pvalues(img, 1, ref, var)
    assert np.allclose(p, 0.8415, atol=1e-3)
    img[0, 0, 0] = np.nan
    t = rt.render_test(img, 1, ref, var)
    assert not t["success"][0, 0, 0] and t["success"].sum() == 299


def test_shapes_must_agree():
    with pytest.raises(ValueError, match="differ in shape"):
        rt.z_test_pvalues(np.zeros((4, 4, 3)), 1, np.zeros((4, 5, 3)), np.zeros((4, 5, 3)))


def test_rgb_to_xyz_is_mitsubas_conversion():
    mi.set_variant("scalar_rgb")
    rng = np.random.default_rng(3)
    rgb = rng.uniform(0, 3, (8, 8, 3)).astype(np.float32)
    theirs = np.array(mi.Bitmap(rgb, mi.Bitmap.PixelFormat.RGB).convert(
        mi.Bitmap.PixelFormat.XYZ, mi.Struct.Type.Float32, False))
    np.testing.assert_allclose(rt.rgb_to_xyz(rgb), theirs, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(rt.xyz_to_rgb(rt.rgb_to_xyz(rgb)), rgb, rtol=1e-4, atol=1e-5)


def test_moment_mean_is_the_first_aov_group():
    img = np.arange(2 * 2 * 9, dtype=np.float32).reshape(2, 2, 9)
    names = ["R", "G", "B", "_arg_0.X", "_arg_0.Y", "_arg_0.Z", "m2__arg_0.X", "m2__arg_0.Y", "m2__arg_0.Z"]
    np.testing.assert_array_equal(rt.moment_mean_xyz(img, names), img[..., 3:6])
    np.testing.assert_allclose(rt.moment_mean_xyz(img[..., :4], ["R", "G", "B", "A"]), rt.rgb_to_xyz(img[..., :3]))
    with pytest.raises(ValueError, match="no RGB"):
        rt.moment_mean_xyz(img[..., :1], ["Y"])


def test_render_test_layout(tmp_path):
    group = tmp_path / "group"
    (group / "refs").mkdir(parents=True)
    scene = group / "my_scene_path.xml"
    scene.write_text("<scene version='3.0.0'/>")
    assert rt.render_test_case(scene) is None  # no references yet
    (group / "refs" / "my_scene_ref_rgb.exr").write_bytes(b"")
    assert rt.render_test_case(scene) is None  # the variance is missing
    (group / "refs" / "my_scene_ref_rgb_var.exr").write_bytes(b"")
    case = rt.render_test_case(scene)
    assert case is not None and (case.name, case.integrator) == ("my_scene", "path")
    assert rt.render_test_case(scene, "scalar_mono") is None       # mono references are not there
    assert rt.render_test_case(scene, "cuda_ad_spectral") is None
    assert rt.split_scene_name(group / "noprefix.xml") is None
