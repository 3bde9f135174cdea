"""Mitsuba's own render-regression statistic, as mitsuba3 v3.9.1's src/render/tests/test_renders.py
applies it to its test scenes (written here from that description, not copied):

- a scene `<group>/<name>_<integrator>.xml` has its reference `<group>/refs/<name>_ref_<mode>.exr`
  and the reference's per-pixel variance `<name>_ref_<mode>_var.exr` (mode: the colour mode of the
  variant, 'rgb' for llvm_ad_rgb);
- it is rendered with `spp = 2e6 // pixel count` samples per pixel, seed 0, `integrator=<integrator>`
  (and `spp`) as scene parameters;
- per pixel and channel, in CIE XYZ: Z = |image - reference| * sqrt(spp / max(variance, 1e-4)),
  p = 2 (1 - Phi(Z)) with Phi the standard normal CDF, evaluated in float32 as Mitsuba's test does
  (so p-values in the far tail round the same way);
- a channel passes when p > alpha, alpha = 1 - 0.99^(1 / pixel count) (Sidak: a 1 % false alarm
  rate over the whole image); the image passes when (passing channels) / 3 >= 99.75 % of the pixels.

The rendered image the statistic reads is the mean of the `moment` integrator that wraps each test
scene's integrator (its first AOV group, already in XYZ), or, for a scene without one, the RGB
image converted to XYZ.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SAMPLE_BUDGET = 2_000_000      # samples per image
SIGNIFICANCE = 0.01            # before the Sidak correction over the pixels
PASS_FRACTION = 0.9975         # of the pixels
VARIANCE_FLOOR = 1e-4          # the reference variance is clamped below at this
# Mitsuba's colour modes, in the order its test matches them against the variant's name.
COLOR_MODES = ("mono", "rgb", "spectral_polarized", "spectral")
REFS_FOLDER = "refs"
# Linear sRGB (Rec. 709 primaries, D65) to CIE XYZ: the matrix of Mitsuba's srgb_to_xyz, which its
# Bitmap.convert(XYZ) applies to linear RGB data.
SRGB_TO_XYZ = np.array([[0.412453, 0.357580, 0.180423],
                        [0.212671, 0.715160, 0.072169],
                        [0.019334, 0.119193, 0.950227]])


@dataclass(frozen=True)
class RenderTestCase:
    """A scene in Mitsuba's render-test layout."""
    scene: Path
    name: str            # <name> of <name>_<integrator>.xml
    integrator: str      # the file name's suffix
    reference: Path
    variance: Path


def color_mode(variant: str) -> str | None:
    """The colour mode whose references a variant is tested against (None: no known mode)."""
    return next((m for m in COLOR_MODES if m in variant), None)


def split_scene_name(scene: Path) -> tuple[str, str] | None:
    """(<name>, <integrator>) of a file named <name>_<integrator>.xml, else None."""
    name, sep, integrator = Path(scene).stem.rpartition("_")
    return (name, integrator) if sep and name and integrator else None


def render_test_case(scene, variant: str = "llvm_ad_rgb") -> RenderTestCase | None:
    """The scene's render-test case when it is in Mitsuba's layout and both of its reference
    images for the variant's colour mode exist; None otherwise."""
    scene = Path(scene)
    parts = split_scene_name(scene)
    mode = color_mode(variant)
    if parts is None or mode is None:
        return None
    ref = scene.parent / REFS_FOLDER / f"{parts[0]}_ref_{mode}.exr"
    var = ref.with_name(f"{parts[0]}_ref_{mode}_var.exr")
    if not (ref.is_file() and var.is_file()):
        return None
    return RenderTestCase(scene, parts[0], parts[1], ref, var)


def spp_for(pixels: int, budget: int = SAMPLE_BUDGET) -> int:
    """Samples per pixel of a budget spread over the image (at least 1)."""
    return max(1, int(budget) // int(pixels))


def sidak_alpha(pixels: int, significance: float = SIGNIFICANCE) -> float:
    return 1.0 - (1.0 - significance) ** (1.0 / pixels)


def rgb_to_xyz(rgb: np.ndarray) -> np.ndarray:
    """(..., 3) linear RGB to XYZ, float32 (as Mitsuba's Bitmap conversion gives)."""
    rgb = np.asarray(rgb, np.float64)
    if rgb.shape[-1] != 3:
        raise ValueError(f"expected 3 RGB channels, got {rgb.shape[-1]}")
    return (rgb @ SRGB_TO_XYZ.T).astype(np.float32)


def xyz_to_rgb(xyz: np.ndarray) -> np.ndarray:
    return (np.asarray(xyz, np.float64) @ np.linalg.inv(SRGB_TO_XYZ).T).astype(np.float32)


def _normal_cdf_f32(x: np.ndarray) -> np.ndarray:
    """Phi(x) = (1 - erf(-x / sqrt 2)) / 2, every step rounded to float32."""
    from scipy.special import erf

    x = np.asarray(x, np.float32)
    e = erf(-x / np.float32(math.sqrt(2.0))).astype(np.float32)
    return ((np.float32(1.0) - e) * np.float32(0.5)).astype(np.float32)


def z_test_pvalues(mean: np.ndarray, spp: int, reference: np.ndarray, reference_var: np.ndarray) -> np.ndarray:
    """Two-sided p-values of the Z-test per pixel and channel (float32 arrays of one shape)."""
    mean, reference = np.asarray(mean, np.float32), np.asarray(reference, np.float32)
    reference_var = np.maximum(np.asarray(reference_var, np.float32), np.float32(VARIANCE_FLOOR))
    if not (mean.shape == reference.shape == reference_var.shape):
        raise ValueError(f"image {mean.shape}, reference {reference.shape} and variance {reference_var.shape} "
                         "differ in shape")
    z = np.abs(mean - reference) * np.sqrt(np.float32(spp) / reference_var)
    # A NaN pixel in the render fails (Mitsuba's comparison p > alpha is false for NaN too).
    return (np.float32(2.0) * (np.float32(1.0) - _normal_cdf_f32(z))).astype(np.float32)


def render_test(mean_xyz: np.ndarray, spp: int, reference_xyz: np.ndarray, reference_var_xyz: np.ndarray,
                significance: float = SIGNIFICANCE, pass_fraction: float = PASS_FRACTION) -> dict:
    """Mitsuba's verdict on one render (all arrays (H, W, C) in XYZ). 'success' is the (H, W, C)
    mask of passing channels (for the error image); the rest is JSON."""
    p = z_test_pvalues(mean_xyz, spp, reference_xyz, reference_var_xyz)
    h, w = p.shape[:2]
    pixels = h * w
    alpha = sidak_alpha(pixels, significance)
    success = p > alpha
    passing = float(np.count_nonzero(success)) / 3.0  # Mitsuba divides by 3 whatever the channel count
    finite = p[np.isfinite(p)]
    return {"test": "Mitsuba render test: Z-test against the reference (variance clamped at "
                    f"{VARIANCE_FLOOR:g}), Sidak alpha over {pixels} pixels, pass at {100 * pass_fraction:g} % "
                    "of pixels",
            "passed": bool(passing >= pass_fraction * pixels), "pixels": int(pixels), "spp": int(spp),
            "passing_pixels": passing, "required_pixels": pass_fraction * pixels,
            "passing_fraction": passing / pixels, "alpha": alpha,
            "p_min": float(finite.min()) if finite.size else None, "success": success}


def error_image(rgb: np.ndarray, success: np.ndarray) -> np.ndarray:
    """Mitsuba's error picture: the render at 2 % brightness, failing channels set to 1."""
    out = 0.02 * np.asarray(rgb, np.float32)
    out[~success] = 1.0
    return out


def moment_mean_xyz(image: np.ndarray, channels: list[str]) -> np.ndarray:
    """The image the statistic reads: the first AOV group (a `moment` integrator's mean, in XYZ)
    where the film has AOVs, else its RGB channels (alpha dropped) converted to XYZ."""
    groups: dict[str, list[int]] = {}
    for k, name in enumerate(channels):
        groups.setdefault(name.rpartition(".")[0], []).append(k)
    aovs = [g for g in groups if g]
    if aovs:
        return np.asarray(image[..., groups[aovs[0]]], np.float32)
    rgb = [channels.index(c) for c in ("R", "G", "B") if c in channels]
    if len(rgb) != 3:
        raise ValueError(f"the render has no RGB channels and no AOVs (channels {', '.join(channels)})")
    return rgb_to_xyz(image[..., rgb])


def rgb_channels(image: np.ndarray, channels: list[str]) -> np.ndarray:
    """The render's RGB (for pictures); a 1-channel image as grey."""
    if all(c in channels for c in ("R", "G", "B")):
        return np.asarray(image[..., [channels.index(c) for c in ("R", "G", "B")]], np.float32)
    return np.repeat(np.asarray(image[..., :1], np.float32), 3, axis=-1)


def read_exr(path) -> np.ndarray:
    """An EXR as a float32 (H, W, C) array (Mitsuba's reader; a variant must be set)."""
    import mitsuba as mi

    a = np.array(mi.Bitmap(str(path)), dtype=np.float32)
    return a[..., None] if a.ndim == 2 else a


def read_reference_xyz(case: RenderTestCase) -> tuple[np.ndarray, np.ndarray]:
    """The reference and its variance in XYZ (from the RGB files, as Mitsuba's test converts them)."""
    ref, var = read_exr(case.reference), read_exr(case.variance)
    return rgb_to_xyz(ref[..., :3]), rgb_to_xyz(var[..., :3])
