"""What every section gets: the output folder, the sizes, the seed, and helpers for figures
and progress bars."""
from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

from .settings import Sizes

FIGURE_DIR = "figures"
FIGURE_DPI = 110


@dataclass
class Context:
    out: Path
    sizes: Sizes
    mode: str                   # "quick" or "full"
    seed: int = 0
    progress: bool = True
    gpu_json: Path | None = None

    @property
    def ray_seed(self) -> int:
        """Seed of the article's ray generator (its default, offset by --seed)."""
        from bbh.rays import DEFAULT_SEED

        return DEFAULT_SEED + self.seed

    @property
    def figure_dir(self) -> Path:
        d = self.out / FIGURE_DIR
        d.mkdir(parents=True, exist_ok=True)
        return d

    def new_figure(self, width: float, height: float):
        """A matplotlib Figure not tied to pyplot's global state (safe without a display)."""
        from matplotlib.figure import Figure

        return Figure(figsize=(width, height), layout="constrained")

    def save_figure(self, fig, name: str) -> str:
        """Writes figures/<name>.png; returns the path relative to the report folder."""
        path = self.figure_dir / f"{name}.png"
        fig.savefig(path, dpi=FIGURE_DPI, facecolor="white")
        return f"{FIGURE_DIR}/{path.name}"

    def write_figure(self, png: bytes, name: str) -> str:
        """Writes figures/<name>.png from PNG bytes; returns the path relative to the report folder."""
        path = self.figure_dir / f"{name}.png"
        path.write_bytes(png)
        return f"{FIGURE_DIR}/{path.name}"

    def copy_figure(self, src, name: str) -> str:
        path = self.figure_dir / f"{name}.png"
        shutil.copyfile(src, path)
        return f"{FIGURE_DIR}/{path.name}"

    def bar(self, total: int, desc: str):
        from tqdm import tqdm

        return tqdm(total=total, desc=desc, unit="step", leave=False, disable=not self.progress)
