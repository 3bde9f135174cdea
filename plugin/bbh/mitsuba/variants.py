"""Selecting a Mitsuba variant for the BBH: one home for every caller (render_file, the Mitsuba
peer of the experiments, the stability suite)."""
from __future__ import annotations

from .._llvm import configure_llvm
from .integrators import register

DEFAULT_VARIANT = "llvm_ad_rgb"


def use_variant(variant: str = DEFAULT_VARIANT, batch: bool = True):
    """Points Dr.Jit at a working libLLVM, imports Mitsuba, selects `variant` (if not already
    selected) and registers the bbh_* integrators for it; returns the mitsuba module.

    batch=True (the BBH's own uses) refuses scalar variants, which trace one ray at a time."""
    configure_llvm()
    import mitsuba as mi

    if batch and variant.startswith("scalar"):
        raise ValueError(f"variant '{variant}': the BBH traces batches of rays; a scalar variant traces one ray "
                         "at a time and cannot call it. Use llvm_ad_rgb (or another llvm_/cuda_ variant)")
    if variant not in mi.variants():
        raise ValueError(f"unknown Mitsuba variant '{variant}' (available: {', '.join(mi.variants())})")
    if mi.variant() != variant:
        try:
            mi.set_variant(variant)
        except (ImportError, RuntimeError) as e:  # e.g. a cuda_* variant without a GPU
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise ValueError(f"variant '{variant}' cannot be used on this machine ({first})") from e
    register(mi)
    return mi
