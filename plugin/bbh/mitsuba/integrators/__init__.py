"""The bbh_* integrators, defined and registered per Mitsuba variant (Mitsuba's own Python
integrators are per-variant classes too, so ours are re-defined whenever the variant changes)."""
from __future__ import annotations

from ...names import INTEGRATORS
from . import aov, base, cost, depth, direct, path

MODULES = dict(zip(INTEGRATORS, (path, direct, depth, aov, cost)))
INTEGRATOR_NAMES = INTEGRATORS

_classes: dict[str, dict] = {}  # variant -> {name: class}


def classes_for_current_variant(mi) -> dict:
    variant = mi.variant()
    if variant not in _classes:
        Base = base.define(mi)
        _classes[variant] = {name: module.define(mi, Base) for name, module in MODULES.items()}
    return _classes[variant]


def register(mi) -> bool:
    """Registers the integrators with the current variant; False for none or a scalar variant
    (the batch tracer needs arrays of rays: use an llvm_* or cuda_* variant)."""
    variant = mi.variant()
    if variant is None or variant.startswith("scalar"):
        return False
    for name, cls in classes_for_current_variant(mi).items():
        mi.register_integrator(name, lambda props, cls=cls: cls(props))
    return True
