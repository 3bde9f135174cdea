"""Image comparisons: the same estimator with two tracers (equal up to disagreeing pixels) and
two estimators in expectation (equal within noise, by a documented statistical test).

Equality in expectation (`tile_welch_test`): each image is rendered R times with independent
seeds (R replicates of spp samples). The image is cut into tiles (default 8x8 pixels); for each
tile and colour channel the R replicate means of either renderer form two samples, compared by
Welch's unequal-variance t-test. Under the null hypothesis (same expectation) the p-values are
uniform. One more Welch test compares the whole-image means. The test fails when the smallest
of all these p-values is below alpha / (number of tests) (Bonferroni: a false alarm rate of at
most alpha for the whole image). Tiles where both renderers are exactly constant (e.g. black
background) count as agreeing when their values are equal.
"""
from __future__ import annotations

import numpy as np

# accel=bbh vs accel=mitsuba thresholds (the same estimator, two tracers)
MEAN_REL_DIFF_MAX = 1e-4
DIFFERING_PIXELS_MAX = 1e-3       # fraction of pixels
PIXEL_REL_TOL = 1e-3              # a pixel "differs" when a channel differs by more (relative, floor 1e-3 abs)
WELCH_ALPHA = 0.01


def same_estimator_stats(a: np.ndarray, b: np.ndarray) -> dict:
    """a, b (H, W, C) rendered with the same random numbers by two tracers."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    diff = np.abs(a - b)
    scale = np.maximum(np.abs(b), 1e-3)
    differs = (diff > PIXEL_REL_TOL * scale).any(axis=-1)
    mean_rel = float(diff.sum() / max(np.abs(b).sum(), 1e-30))
    frac = float(differs.mean())
    return {"mean_relative_difference": mean_rel, "differing_pixels": int(differs.sum()),
            "differing_pixel_fraction": frac, "max_abs_difference": float(diff.max()),
            "passed": bool(mean_rel < MEAN_REL_DIFF_MAX and frac < DIFFERING_PIXELS_MAX),
            "thresholds": {"mean_relative_difference": MEAN_REL_DIFF_MAX,
                           "differing_pixel_fraction": DIFFERING_PIXELS_MAX}}


def _welch_p(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Two-sided Welch p-values along axis 0 (replicates) for every remaining index."""
    from scipy import stats

    mx, my = x.mean(0), y.mean(0)
    vx, vy = x.var(0, ddof=1), y.var(0, ddof=1)
    nx, ny = x.shape[0], y.shape[0]
    se2 = vx / nx + vy / ny
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (mx - my) / np.sqrt(se2)
        dof = se2 ** 2 / ((vx / nx) ** 2 / (nx - 1) + (vy / ny) ** 2 / (ny - 1))
        p = 2 * stats.t.sf(np.abs(t), dof)
    constant = se2 == 0
    p = np.where(constant, np.where(mx == my, 1.0, 0.0), p)
    return np.nan_to_num(p, nan=1.0)


def tile_welch_test(reps_a: np.ndarray, reps_b: np.ndarray, tile: int = 8, alpha: float = WELCH_ALPHA) -> dict:
    """reps_a, reps_b: (R, H, W, C) replicates of two renderers (independent seeds)."""
    try:
        import scipy  # noqa: F401
    except ImportError:
        raise ValueError("the image test needs scipy (pip install 'mitsuba-bbh[test]')") from None
    ra = np.asarray(reps_a, np.float64)
    rb = np.asarray(reps_b, np.float64)
    if ra.shape[0] < 2 or rb.shape[0] < 2:
        raise ValueError("the Welch test needs at least 2 replicates per renderer")
    r, h, w, c = ra.shape
    th, tw = h // tile, w // tile
    crop = lambda x: x[:, :th * tile, :tw * tile].reshape(x.shape[0], th, tile, tw, tile, c).mean(axis=(2, 4))
    ta, tb = crop(ra), crop(rb)
    p = _welch_p(ta, tb)                      # (th, tw, c)
    n_tests = p.size
    p_global = float(_welch_p(ra.mean(axis=(1, 2)), rb.mean(axis=(1, 2))).min())
    p_min = float(p.min())
    mean_a, mean_b = float(ra.mean()), float(rb.mean())
    return {"test": f"Welch t per {tile}x{tile} tile and channel over {ra.shape[0]} vs {rb.shape[0]} "
                    f"independent replicates, Bonferroni alpha={alpha}",
            "tiles": int(th * tw), "tests": int(n_tests + 1), "p_min": p_min,
            "p_min_threshold": alpha / (n_tests + 1), "p_global_mean": p_global,
            "mean_a": mean_a, "mean_b": mean_b,
            "relative_mean_difference": abs(mean_a - mean_b) / max(abs(mean_b), 1e-30),
            "fraction_p_below_0.01": float((p < 0.01).mean()),
            "passed": bool(min(p_min, p_global) >= alpha / (n_tests + 1)),
            "p_map": p}
