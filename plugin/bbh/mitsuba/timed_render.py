"""What both routes of render_file share: the timed `mi.render` and the RenderResult it fills."""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np


@dataclass
class RenderResult:
    image: np.ndarray                 # float32 (H, W, C)
    channels: list
    seconds: float                    # mi.render, wall clock (kernels synchronised)
    rays: int | None                  # rays traced (None for Mitsuba's native integrators)
    parts: dict
    integrator: str
    variant: str = ""
    timings: dict = field(default_factory=dict)
    meshes_wrapped: int | None = None  # plugin route: meshes swapped for bbh shapes (None: integrator route)

    def to_dict(self) -> dict:
        return {"integrator": self.integrator, "variant": self.variant, "shape": list(self.image.shape),
                "channels": self.channels, "seconds": self.seconds, "rays": self.rays, "parts": self.parts,
                "timings": self.timings, "meshes_wrapped": self.meshes_wrapped}


def timed_render(mi, scene, integrator, seed, spp, name):
    """The render's image and wall-clock seconds. More than one pass only where one would not fit
    in memory (preflight.check_render_size): independent seeds, averaged by sample counts."""
    import drjit as dr

    from .preflight import check_render_size

    passes = check_render_size(scene.sensors()[0], spp, name)  # refuses spp 0 and renders that cannot fit
    dr.sync_thread()
    start = time.perf_counter()
    image = None
    for k, pass_spp in enumerate(passes):
        img = mi.render(scene, integrator=integrator, spp=int(pass_spp), seed=int(seed) + k)
        dr.eval(img)
        dr.sync_thread()
        part = np.array(img, dtype=np.float32)
        del img
        if len(passes) > 1:
            part *= np.float32(pass_spp / sum(passes))
        image = part if image is None else image + part
    seconds = time.perf_counter() - start
    return (image[..., None] if image.ndim == 2 else image), seconds


def channel_names(film, count: int) -> list:
    """The names of the image's `count` channels: the developed film's, else R, G, B, A, ch4, ..."""
    try:
        names = [f.name for f in film.bitmap().struct_()]  # the developed film's channels
    except Exception:
        names = []
    if len(names) != count:
        names = (["R", "G", "B", "A"] + [f"ch{i}" for i in range(4, count)])[:count]
    return names
