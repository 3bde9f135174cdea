"""The report header: when, on what machine, with which package versions and source revision."""
from __future__ import annotations

import datetime
import os
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

from bbh.data import source_root

PACKAGES = ("mitsuba-bbh", "mitsuba", "drjit", "numpy", "embreex", "warp-lang", "trimesh", "matplotlib",
            "karellen-llvm-core", "tqdm")


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def memory_gib() -> float | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return int(line.split()[1]) / 2**20
    except (OSError, ValueError):
        pass
    return None


def package_versions() -> dict:
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None  # not installed
    return out


def git_revision() -> dict | None:
    """Commit of the source checkout and whether it had uncommitted changes (read-only git
    calls); None outside a checkout (an installed wheel) or where git cannot tell."""
    root = source_root()
    if root is None:
        return None
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                                capture_output=True, text=True, timeout=10, check=True).stdout.strip()
        # report/ itself is excluded: rewriting the committed report must not mark it dirty
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no",
                                "--", ".", ":(exclude)report"],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "uncommitted_changes": bool(dirty)}


def machine_info() -> dict:
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    mem = memory_gib()
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "cores_usable": usable,
            "memory_gib": round(mem, 1) if mem else None,
            "os": platform.platform()}


def header(argv: list[str] | None = None) -> dict:
    return {"date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "machine": machine_info(), "packages": package_versions(), "git": git_revision(),
            "command": "bbh " + " ".join(argv if argv is not None else sys.argv[1:])}
