"""Writing a render's image: the EXR (all channels, float32) and the tonemapped sRGB PNG beside
it, both carrying bbh's mark (bbh.image_marks reads it back), and the tonemap itself."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..image_marks import MARK_KEY, MARK_VALUE


def write_outputs(result, exr_path, png_path=None):
    """The image of `result` (a RenderResult: image, channels) as EXR (all channels, float32)
    and, tonemapped (sRGB, clipped), as PNG; both carry bbh's mark (bbh.image_marks), which
    tells a later `bbh render` it may replace them."""
    import mitsuba as mi

    exr_path = Path(exr_path)
    exr_path.parent.mkdir(parents=True, exist_ok=True)
    bmp = mi.Bitmap(result.image, mi.Bitmap.PixelFormat.MultiChannel, result.channels)
    bmp.metadata()[MARK_KEY] = MARK_VALUE
    bmp.write(str(exr_path))
    png_path = Path(png_path) if png_path else exr_path.with_suffix(".png")
    image = result.image
    if image.shape[-1] < 3:  # mono variants (and mono + alpha): grey in all three channels
        image = np.repeat(image[..., :1], 3, axis=-1)
    write_png(image[..., :3], png_path)
    return exr_path, png_path


def tonemap_srgb(rgb: np.ndarray) -> np.ndarray:
    """Linear RGB to display sRGB in [0, 1] (clipped; NaN black, inf white)."""
    x = np.clip(np.nan_to_num(np.asarray(rgb, np.float64), nan=0.0, posinf=1.0), 0.0, None)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return np.clip(srgb, 0, 1)


def write_png(rgb: np.ndarray, path) -> Path:
    """Linear RGB as a tonemapped sRGB PNG with bbh's mark."""
    import matplotlib.image as mpimg

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mpimg.imsave(str(path), tonemap_srgb(rgb), metadata={MARK_KEY: MARK_VALUE})
    return path
