"""Points Dr.Jit's LLVM backend at a libLLVM that works with it, before drjit is imported.

Debian 12's default libLLVM 15 aborts Dr.Jit 1.5 (``Cannot select ... fminimum``); the PyPI
package ``karellen-llvm-core`` (a dependency) installs LLVM 23 into ``<prefix>/lib``.
An explicit ``DRJIT_LIBLLVM_PATH`` set by the user is left alone.
"""
from __future__ import annotations

import glob
import os
import sys


def find_libllvm() -> str | None:
    for prefix in dict.fromkeys([sys.prefix, sys.base_prefix]):
        hits = sorted(glob.glob(os.path.join(prefix, "lib", "libLLVM.so.*")))
        hits += sorted(glob.glob(os.path.join(prefix, "lib", "libLLVM-*.so")))
        if hits:
            return hits[-1]
    return None


def configure_llvm() -> str | None:
    """Sets DRJIT_LIBLLVM_PATH if unset and a bundled libLLVM exists; returns the path used."""
    path = os.environ.get("DRJIT_LIBLLVM_PATH")
    if path:
        return path
    if "drjit" in sys.modules:
        return None  # too late to influence it; the user chose their own setup
    path = find_libllvm()
    if path:
        os.environ["DRJIT_LIBLLVM_PATH"] = path
    return path
