"""Curve comparisons: relative L2 differences of two curves on a common abscissa.

A multiscale prediction and its reference (the direct simulation or the experiment) are
sampled at different abscissae (load steps versus recorded stages). Both are interpolated
linearly onto one uniform axis over the range they share, and the difference is the discrete
L2 norm of that uniform sampling, the approximation of

    ‖y − y_ref‖ / ‖y_ref‖ = sqrt(∫ (y − y_ref)² dx / ∫ y_ref² dx)

over [x_lo, x_hi]. Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Points of the common axis.
SAMPLES = 401


@dataclass(frozen=True)
class CurveDifference:
    """Relative L2 difference of ``y`` from ``y_ref`` on ``[x_lo, x_hi]`` (``samples`` points)."""

    relative_l2: float
    x_lo: float
    x_hi: float
    samples: int

    def as_dict(self) -> dict:
        return {"relative_l2": self.relative_l2, "x_range": [self.x_lo, self.x_hi],
                "samples": self.samples}


def _monotone(x: np.ndarray, y: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Sorted by x, finite values only, repeated abscissae averaged away (np.interp needs it)."""
    x, y = np.asarray(x, float).reshape(-1), np.asarray(y, float).reshape(-1)
    if x.shape != y.shape:
        raise ValueError(f"compare: {name}: x and y differ in length ({x.size} vs {y.size})")
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if x.size < 2:
        raise ValueError(f"compare: {name}: fewer than two finite points")
    order = np.argsort(x, kind="stable")
    x, y = x[order], y[order]
    ux, inv = np.unique(x, return_inverse=True)
    uy = np.bincount(inv, weights=y) / np.bincount(inv)
    return ux, uy


def common_axis(x_ref, x, samples: int = SAMPLES, x_lo: float | None = None,
                x_hi: float | None = None) -> np.ndarray:
    """Uniform axis over the range both abscissae cover (optionally narrowed)."""
    lo = max(float(np.nanmin(x_ref)), float(np.nanmin(x)))
    hi = min(float(np.nanmax(x_ref)), float(np.nanmax(x)))
    if x_lo is not None:
        lo = max(lo, float(x_lo))
    if x_hi is not None:
        hi = min(hi, float(x_hi))
    if not hi > lo:
        raise ValueError(f"compare: the curves share no abscissa range ([{lo:g}, {hi:g}])")
    return np.linspace(lo, hi, int(samples))


def relative_l2(x_ref, y_ref, x, y, *, samples: int = SAMPLES, x_lo: float | None = None,
                x_hi: float | None = None) -> CurveDifference:
    """‖y − y_ref‖₂ / ‖y_ref‖₂ on a common uniform axis (see the module docstring).

    Args:
        x_ref, y_ref: the reference curve ``(m,)`` each.
        x, y: the compared curve ``(n,)`` each.
        samples: points of the common axis.
        x_lo, x_hi: optional narrower range.
    """
    xr, yr = _monotone(x_ref, y_ref, "reference")
    xc, yc = _monotone(x, y, "compared curve")
    grid = common_axis(xr, xc, samples, x_lo, x_hi)
    a, b = np.interp(grid, xr, yr), np.interp(grid, xc, yc)
    norm = float(np.sqrt(np.mean(a * a)))
    if norm == 0.0:
        raise ValueError("compare: the reference curve is zero on the common range")
    return CurveDifference(float(np.sqrt(np.mean((b - a) ** 2)) / norm), float(grid[0]),
                           float(grid[-1]), int(samples))


__all__ = ["CurveDifference", "SAMPLES", "common_axis", "relative_l2"]
