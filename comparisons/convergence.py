"""Image error against wall-clock time: an spp sweep per renderer against a high-spp reference.

Renderers: Mitsuba's native C++ `path` over bbh shapes (the shape-plugin route: Embree calls
the BBH back for every mesh), `bbh_path` with accel=bbh (our integrator and BBH, the cuda route),
`bbh_path` with accel=mitsuba (the same Python integrator on Mitsuba's own ray tracing) and
Mitsuba's native C++ `path` over its own meshes. The reference is
Mitsuba's native `path` at `ref_spp` with another seed, so its noise is independent of every
curve; the curves flatten where they reach the reference's own noise.

Errors over all pixels and the RGB channels:
  RMSE   = sqrt(mean((x - r)^2))
  relMSE = mean((x - r)^2 / (r^2 + REL_MSE_EPS))   (the epsilon keeps black pixels finite)
Time is `RenderResult.seconds` as `render_file` reports it (the render's wall clock, which for
bbh_path accel=bbh includes building the BBH, reported apart as `build_seconds`; the plugin route
builds its BBHs when the scene loads, outside that time, as Mitsuba builds its Embree scene), after one discarded
warm-up render per renderer (so kernel compilation is not counted; Dr.Jit caches compiled kernels).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

REL_MSE_EPS = 1e-2
REFERENCE_SEED_OFFSET = 1000

# label -> render_file keyword arguments
PLUGIN_ROUTE = "path over bbh shapes (plugin)"
NATIVE = "Mitsuba path (native C++)"
RENDERERS = {
    PLUGIN_ROUTE: {"integrator": "path", "accel": "bbh"},
    "bbh_path accel=bbh": {"integrator": "bbh_path", "accel": "bbh"},
    "bbh_path accel=mitsuba": {"integrator": "bbh_path", "accel": "mitsuba"},
    NATIVE: {"integrator": "path", "accel": "mitsuba"},
}


@dataclass
class ConvergencePoint:
    scene: str
    renderer: str
    spp: int
    res: int
    seconds: float
    build_seconds: float | None     # of `seconds`, building the BBH (inside the render; None: not reported)
    rmse: float
    rel_mse: float

    def to_dict(self) -> dict:
        return asdict(self)


def _rgb(image) -> np.ndarray:
    a = np.asarray(image, dtype=np.float64)
    if a.ndim == 2:
        a = a[..., None]
    return a[..., :3]


def image_errors(image, reference) -> tuple[float, float]:
    """(RMSE, relMSE) of an image against a reference of the same shape."""
    x, r = _rgb(image), _rgb(reference)
    if x.shape != r.shape:
        raise ValueError(f"image shape {x.shape} differs from the reference's {r.shape}")
    diff2 = (x - r) ** 2
    return float(np.sqrt(diff2.mean())), float((diff2 / (r * r + REL_MSE_EPS)).mean())


def convergence(scene_path, spps, res: int, ref_spp: int, seed: int = 0, renderers=None,
                progress=None) -> dict:
    """Points of every renderer's spp sweep on one scene, plus the reference's settings."""
    from bbh.mitsuba.render import render_file

    spps = sorted({int(s) for s in spps})
    if not spps or spps[0] < 1:
        raise ValueError("spps must be positive integers")
    if ref_spp <= spps[-1]:
        raise ValueError(f"ref_spp ({ref_spp}) must exceed the largest swept spp ({spps[-1]})")
    renderers = renderers or RENDERERS
    scene = str(scene_path)
    ref = render_file(scene, integrator="path", accel="mitsuba", spp=ref_spp, res=res, seed=seed + REFERENCE_SEED_OFFSET)
    if progress is not None:
        progress.update(1)
    points = []
    for label, kwargs in renderers.items():
        render_file(scene, spp=spps[0], res=res, seed=seed, **kwargs)  # warm-up: compile kernels
        for spp in spps:
            r = render_file(scene, spp=spp, res=res, seed=seed, **kwargs)
            rmse, rel = image_errors(r.image, ref.image)
            build = (getattr(r, "timings", None) or {}).get("build_seconds")
            points.append(ConvergencePoint(_name(scene), label, spp, res, float(r.seconds),
                                           float(build) if build is not None else None, rmse, rel))
            if progress is not None:
                progress.update(1)
    return {"scene": _name(scene), "path": scene, "res": res, "ref_spp": ref_spp,
            "ref_seconds": float(ref.seconds), "points": [p.to_dict() for p in points]}


def render_count(spps, renderers=None) -> int:
    """Renders `convergence` performs, for progress bars (reference + warm-ups not counted twice)."""
    return 1 + len(renderers or RENDERERS) * len(set(spps))


def _name(path: str) -> str:
    from pathlib import Path

    return Path(path).stem
