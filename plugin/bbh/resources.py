"""What a run may ask of this machine, checked before any work starts: the memory still
available (MemAvailable, capped by a cgroup v2 limit), and ray counts that fit in it and in a
run of reasonable length. A count past either is refused with the numbers, instead of a run
that is killed for memory or goes on for days."""
from __future__ import annotations

import os
from pathlib import Path

# Rays one run of a command may trace (the article's benchmark uses 10 million; 100 times that
# is already many minutes on a laptop, and 10^12 was days without a word of output).
MAX_RAYS_PER_RUN = 10**9
# Refuse when an estimate exceeds this fraction of the memory available.
MEMORY_HEADROOM = 0.8


def available_memory() -> int | None:
    """Bytes this process may still allocate: MemAvailable, capped by a cgroup v2 limit."""
    avail = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                avail = int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit != "max":
            used = int(Path("/sys/fs/cgroup/memory.current").read_text())
            room = int(limit) - used
            avail = room if avail is None else min(avail, room)
    except (OSError, ValueError):
        pass
    if avail is None and hasattr(os, "sysconf"):
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError):
            pass
    return avail


def gib(x: float) -> str:
    return f"{x / 2**30:.1f} GiB"


def check_ray_count(n: int, what: str, bytes_per_ray: float = 0.0, max_rays: int = MAX_RAYS_PER_RUN,
                    available: int | None = None) -> int:
    """n itself when it fits: at most max_rays, and n x bytes_per_ray within the memory available
    (available: bytes, default available_memory()). ValueError naming `what` otherwise."""
    if n > max_rays:
        raise ValueError(f"{what} {n:,}: more than the {max_rays:,} rays one run may trace; trace fewer rays, "
                         "or several runs with other seeds")
    if bytes_per_ray > 0:
        if available is None:
            available = available_memory()
        need = n * bytes_per_ray
        if available is not None and need > MEMORY_HEADROOM * available:
            raise ValueError(f"{what} {n:,}: needs about {gib(need)} ({bytes_per_ray:.0f} bytes per ray) but only "
                             f"{gib(available)} of memory is available; trace fewer rays")
    return n
