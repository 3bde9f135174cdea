"""The compiled `bbh` Mitsuba shape plugin (plugin/mitsuba_cpp/): where it is installed and how
Mitsuba finds it.

Mitsuba's plugin manager resolves `plugins/<name>.so` through its global file resolver, so
registering means appending the folder that holds `plugins/bbh.so` (installed beside the core
module, `bbh/plugins/`) to that resolver. Once registered, `<shape type="bbh">` works from XML
and from `mi.load_dict` in every scalar_* and llvm_* variant, traced by Mitsuba's own integrators.
"""
from __future__ import annotations

from pathlib import Path

PLUGIN_NAME = "bbh"
# Variants whose Embree accelerator calls a custom shape back; cuda variants use OptiX, which
# cannot (the plugin answers them with an error pointing at the bbh_* integrators).
CPU_VARIANT_PREFIXES = ("scalar_", "llvm_")


def plugin_root() -> Path:
    """The folder holding plugins/bbh.so (the installed package folder of bbh._core)."""
    from .. import _core

    return Path(_core.__file__).resolve().parent


def plugin_file() -> Path:
    return plugin_root() / "plugins" / f"{PLUGIN_NAME}.so"


def available() -> tuple[bool, str]:
    """(True, path) when the plugin was built and installed; else (False, why)."""
    path = plugin_file()
    if path.is_file():
        return True, str(path)
    return False, (f"the bbh shape plugin is not installed ({path} is missing): the package was built with "
                   "-DBBH_MITSUBA_PLUGIN=OFF or without tsl/robin_map.h; reinstall with robin-map-dev present")


def supports_variant(variant: str) -> bool:
    return variant.startswith(CPU_VARIANT_PREFIXES)


def register(mi) -> bool:
    """Makes `<shape type="bbh">` loadable; False when the plugin is not installed."""
    ok, _ = available()
    if not ok:
        return False
    root = str(plugin_root())
    resolver = mi.file_resolver()
    if root not in [str(p) for p in resolver]:
        resolver.append(root)
    return True
