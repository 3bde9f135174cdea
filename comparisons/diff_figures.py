"""Heatmap PNGs for `bbh diff`: image differences, per-tile p-values, hit disagreement classes."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    _plt().close(fig)
    return path


def accel_diff_figure(pair, path: Path, title: str) -> Path:
    a, b = (np.asarray(x, np.float64)[..., :3] for x in pair)
    diff = np.abs(a - b).sum(-1)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.5, 4))
    im = ax.imshow(diff, cmap="magma", vmin=0, vmax=max(float(diff.max()), 1e-12))
    ax.set_title(f"{title}\nmax {diff.max():.3g}, pixels differing {(diff > 0).sum()}", fontsize=8)
    ax.axis("off")
    fig.colorbar(im, ax=ax, fraction=0.046)
    return _save(fig, Path(path))


def p_value_figure(p_map: np.ndarray, path: Path, title: str) -> Path:
    score = -np.log10(np.maximum(p_map.min(axis=-1), 1e-300))
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.5, 4))
    im = ax.imshow(score, cmap="viridis", vmin=0, vmax=max(4.0, float(score.max())))
    ax.set_title(title + "\n(min over channels; Bonferroni line ~ -log10(alpha/tests))", fontsize=8)
    ax.axis("off")
    fig.colorbar(im, ax=ax, fraction=0.046)
    return _save(fig, Path(path))


def hit_class_figure(classes: np.ndarray, path: Path, title: str) -> Path:
    from matplotlib.colors import ListedColormap

    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.5, 4))
    cmap = ListedColormap(["#202020", "#f0c020", "#20a0f0", "#a040f0", "#ff2020"])
    ax.imshow(classes, cmap=cmap, vmin=0, vmax=4, interpolation="nearest")
    counts = [(classes == k).sum() for k in range(5)]
    ax.set_title(f"{title}\nagree {counts[0]}, edge {counts[1]} (yellow), grazing {counts[2]} (blue), "
                 f"coincident {counts[3]} (violet), neither {counts[4]} (red)", fontsize=8)
    ax.axis("off")
    return _save(fig, Path(path))
