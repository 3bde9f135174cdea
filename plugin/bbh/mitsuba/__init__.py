"""Mitsuba 3 integration: `import bbh.mitsuba` makes the C++ `bbh` shape plugin loadable
(`<shape type="bbh">`, traced by any Mitsuba integrator in scalar_* and llvm_* variants) and
registers the bbh_* integrators (bbh_path, bbh_direct, bbh_depth, bbh_aov, bbh_cost) for the
current variant, and again whenever the variant changes. With no variant set yet it selects
llvm_ad_rgb, the project's default."""
from __future__ import annotations

from .._llvm import configure_llvm

configure_llvm()

import mitsuba as _mi  # noqa: E402

from . import shape_plugin  # noqa: E402
from .integrators import INTEGRATOR_NAMES, register as _register  # noqa: E402
from .variants import DEFAULT_VARIANT, use_variant  # noqa: E402


def register() -> bool:
    """Makes the bbh shape plugin loadable and (re-)registers the integrators with the current
    variant; False for scalar variants (the integrators need batches of rays)."""
    shape_plugin.register(_mi)
    return _register(_mi)


def _on_variant_change(old, new):
    if new is not None:
        _register(_mi)


if _mi.variant() is None:
    _mi.set_variant(DEFAULT_VARIANT)
register()
_mi.detail.add_variant_callback(_on_variant_change)

__all__ = ["INTEGRATOR_NAMES", "register", "DEFAULT_VARIANT", "use_variant", "shape_plugin"]
