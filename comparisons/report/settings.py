"""Experiment sizes of the two report modes, and where the project's scenes are (bbh.data).

full: what is committed under report/ (about 15-20 minutes on 2 cores);
quick: the same experiments, small (a few minutes on 2 cores), for tests and CI.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

from bbh.data import project_scenes, source_root


def default_gpu_json() -> Path | None:
    """report/gpu/gpu_check.json of the source checkout (None outside one)."""
    root = source_root()
    return None if root is None else root / "report" / "gpu" / "gpu_check.json"


@dataclass(frozen=True)
class Sizes:
    article_rays: int             # rays per (mesh, builder, traversal) cell of the article's tables
    throughput_rays: int          # rays per mesh, traced by every tracer
    throughput_repeats: int       # timing repeats (median)
    accuracy_rays: dict           # mesh -> rays per ray set compared with the float64 reference
    accuracy_timing_rays: int     # article rays timed per intersection variant
    convergence_res: int          # image width = height
    convergence_spps: tuple       # the spp sweep
    convergence_ref_spp: int      # reference (Mitsuba's path)
    cost_res: int
    cost_spp: int
    diff_res: int
    diff_spp: int
    stability_rays: int           # rays per stability case

    def to_dict(self) -> dict:
        return asdict(self)


FULL = Sizes(article_rays=2_000_000, throughput_rays=1_000_000, throughput_repeats=3,
             accuracy_rays={"bunny": 10_000, "suzanne": 100_000}, accuracy_timing_rays=1_000_000,
             convergence_res=128, convergence_spps=(1, 2, 4, 8, 16, 32, 64, 128, 256), convergence_ref_spp=4096,
             cost_res=128, cost_spp=4, diff_res=64, diff_spp=16, stability_rays=100_000)

QUICK = Sizes(article_rays=20_000, throughput_rays=20_000, throughput_repeats=1,
              accuracy_rays={"bunny": 300, "suzanne": 2_000}, accuracy_timing_rays=20_000,
              convergence_res=32, convergence_spps=(1, 4, 16), convergence_ref_spp=128,
              cost_res=32, cost_spp=1, diff_res=32, diff_spp=4, stability_rays=2_000)


def find_scene(kind: str, folder: Path | None = None) -> Path | None:
    """The Cornell box ('cornell') or the bunny-alone scene ('bunny') by file name."""
    scenes = project_scenes() if folder is None else sorted(Path(folder).glob("*.xml"))
    if kind == "cornell":
        hits = [p for p in scenes if _is_cornell(p)]
    elif kind == "bunny":
        hits = [p for p in scenes if "bunny" in p.stem.lower() and not _is_cornell(p)]
    else:
        raise ValueError(f"unknown scene kind '{kind}' (expected 'cornell' or 'bunny')")
    return hits[0] if hits else None


def _is_cornell(path: Path) -> bool:
    name = path.stem.lower()
    return "cornell" in name or "cbox" in name
