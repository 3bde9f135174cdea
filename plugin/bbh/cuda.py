"""GPU path of bvh.trace: CUDA arrays in, the same BBH_HD traversal in CUDA kernels.

Not built yet: the kernels compile (cuda_core/src/device_kernels.cu) but have no launcher.
"""
from __future__ import annotations

from . import _core


def available() -> tuple[bool, str]:
    """(usable, reason): whether a CUDA device can run the kernels, and if not, why."""
    if not _core.cuda_compiled:
        return False, "this build of mitsuba-bbh was compiled without CUDA (nvcc was not found)"
    return False, "the CUDA launcher is not part of this build yet"


def trace(bvh, origins, directions, tmin=None, tmax=None, **kwargs):
    ok, why = available()
    if not ok:
        raise ValueError(f"the rays are CUDA arrays but the GPU path cannot run: {why}")
    raise NotImplementedError
