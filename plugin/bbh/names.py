"""The names other modules and tools rely on, in one place: traversals, builders, scene
defaults, accelerators, and the Mitsuba integrators (ours and the native ones they twin).

Plain data (no imports of Mitsuba): the CLI builds its choices from here. The traversal names
are the core's own table (kTraversalNames in cuda_core/include/bbh/traversal.h, as
bbh._core.traversal_names).
"""
from __future__ import annotations

from . import _core

# Traversal name -> the core's id (its Traversal value, which bindings.cpp dispatches on).
TRAVERSALS = {name: i for i, name in enumerate(_core.traversal_names)}
BUILDERS = ("median", "sah", "sbvh")
# What scenes (the Mitsuba integration, its CLI and experiments) use unless told otherwise: the
# fastest configuration measured by `bbh bench --throughput`, not the article's.
SCENE_BUILDER = "sah"
SCENE_TRAVERSAL = "wide8"

# Who traces a bbh_* integrator's rays: the BBH, or Mitsuba's own scene.ray_intersect (Embree).
ACCELS = ("bbh", "mitsuba")
# The bbh_* integrators (registered by `import bbh.mitsuba`).
INTEGRATORS = ("bbh_path", "bbh_direct", "bbh_depth", "bbh_aov", "bbh_cost")
# A scene's native integrator -> its bbh_ twin (render_file swaps one for the other).
TWINS = {"path": "bbh_path", "direct": "bbh_direct", "depth": "bbh_depth", "aov": "bbh_aov"}
# Mitsuba's native integrators that can be asked for by name for comparisons (aov needs its
# own `aovs` parameter, so it is reached only through a scene that declares it).
NATIVE_INTEGRATORS = ("path", "direct", "depth")
# The integrators that trace shading rays (paths with bounces, light sampling).
SHADING_INTEGRATORS = ("bbh_path", "bbh_direct")


def traversal_id(name: str) -> int:
    try:
        return TRAVERSALS[name]
    except KeyError:
        raise ValueError(f"unknown traversal '{name}' (expected one of {', '.join(TRAVERSALS)})") from None


def check_name(kind: str, value, allowed, prefix: str = "") -> None:
    """ValueError "unknown <kind> '<value>' (expected one of ...)" unless value is allowed."""
    if value not in allowed:
        raise ValueError(f"{prefix}unknown {kind} '{value}' (expected one of {', '.join(allowed)})")
