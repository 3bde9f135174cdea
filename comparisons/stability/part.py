"""What a stability case is made of: Parts (a mesh, a ray batch and what the rays must do) and the
Case that builds them with its criterion (cases.py lists them)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

INF = float("inf")


@dataclass
class Part:
    name: str
    vertices: np.ndarray
    faces: np.ndarray
    origins: np.ndarray
    directions: np.ndarray
    expect: object = "reference"
    tmin: object = 0.0
    tmax: object = INF
    scored: bool = True            # False: reported, but not part of the pass/fail criterion
    source_prim: np.ndarray | None = None   # case 8: the triangle each ray starts on
    self_hit_t: float = 0.0        # case 8: hits nearer than this (or on source_prim) are self-hits
    builders: tuple = (("median", {}),)     # case 7 adds SAH builds; ours runs every one
    all_traversals: bool = False   # case 7: ours checks every traversal against brute force
    error_ok: bool = False         # case 9: a clear ValueError (bad vertices) is an accepted answer
    info: dict = field(default_factory=dict)

    @property
    def rays(self) -> int:
        return len(self.origins)


@dataclass
class Case:
    name: str
    title: str
    criterion: str
    build: object                  # (rays, rng) -> list[Part]
    # metric names (see metrics.py) that must be zero for a pass; "t_p999<=x" bounds error
    must_be_zero: tuple = ("leaks",)
    t_p999_max: float | None = None


def split(n: int, k: int) -> list[int]:
    """n rays over k parts, as evenly as possible (at least one each)."""
    base = [n // k] * k
    for i in range(n % k):
        base[i] += 1
    return [max(b, 1) for b in base]
