#!/usr/bin/env python3
"""Writes the small assets the project's scenes use and the project generates itself:
scenes/assets/icosahedron.ply (bbh.icosahedron(), 20 triangles) and scenes/assets/sky.exr (a
procedural 128x64 latitude-longitude sky: horizon-to-zenith gradient, warm ground, a sun disc).

    python scripts/make_scene_assets.py [--out scenes/assets]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

ASSETS = Path(__file__).resolve().parents[1] / "scenes" / "assets"


def icosahedron_ply() -> str:
    import bbh

    v, f = bbh.icosahedron(radius=1.0)
    lines = ["ply", "format ascii 1.0", "comment regular icosahedron, circumradius 1 (bbh.icosahedron)",
             f"element vertex {len(v)}", "property float x", "property float y", "property float z",
             f"element face {len(f)}", "property list uchar int vertex_indices", "end_header"]
    lines += [f"{x:.9g} {y:.9g} {z:.9g}" for x, y, z in v]
    lines += [f"3 {a} {b} {c}" for a, b, c in f]
    return "\n".join(lines) + "\n"


def sky_pixels(width: int = 128, height: int = 64) -> np.ndarray:
    """RGB radiance (height, width, 3) float32 in Mitsuba's envmap layout (row 0: zenith, +Y up)."""
    theta = (np.arange(height) + 0.5) / height * np.pi          # 0 at the zenith
    phi = (np.arange(width) + 0.5) / width * 2 * np.pi
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    up = np.cos(th)
    horizon = np.array([0.9, 0.95, 1.0])
    zenith = np.array([0.25, 0.45, 0.9])
    ground = np.array([0.35, 0.3, 0.25])
    t = np.clip(up, 0, 1)[..., None]
    sky = np.where(up[..., None] >= 0, (1 - t) * horizon + t * zenith, ground)
    # sun at 35 degrees elevation
    sun_dir = np.array([np.cos(np.radians(35)) * np.cos(1.0), np.sin(np.radians(35)), np.cos(np.radians(35)) * np.sin(1.0)])
    d = np.stack([np.sin(th) * np.cos(ph), np.cos(th), np.sin(th) * np.sin(ph)], axis=-1)
    cos_sun = d @ sun_dir
    sky = sky + (cos_sun > np.cos(np.radians(4)))[..., None] * np.array([40.0, 36.0, 30.0])
    return sky.astype(np.float32)


def write_assets(out: Path = ASSETS) -> list[Path]:
    import bbh  # noqa: F401  (configures Dr.Jit's libLLVM before mitsuba loads)
    import mitsuba as mi

    if mi.variant() is None:
        mi.set_variant("llvm_ad_rgb")  # the project default; Bitmap works in any
    out.mkdir(parents=True, exist_ok=True)
    ply = out / "icosahedron.ply"
    ply.write_text(icosahedron_ply())
    exr = out / "sky.exr"
    mi.Bitmap(sky_pixels()).write(str(exr))
    return [ply, exr]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=ASSETS, help="folder to write into")
    args = p.parse_args()
    for path in write_assets(args.out):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
