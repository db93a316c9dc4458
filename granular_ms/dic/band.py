"""Shear-band identification from the accumulated deviatoric strain of the elements.

An element belongs to the band when its accumulated deviatoric strain γ = Σ Δε_s (Fig. 10 of
the paper) exceeds ``threshold`` (0.15 in the paper). Two options for where to look:

- ``central=None``: every kept element of the specimen;
- ``central=f`` (0 < f ≤ 1): only the central region, the coaxial cylinder of radius f·R and
  height f·H about the specimen's mid-height, away from the platens and the membrane where the
  band meets the boundary (the paper takes its band elements in the central part).
"""

from __future__ import annotations

import numpy as np

from granular_ms.dic.errors import DicError
from granular_ms.dic.grid import Specimen

#: The paper's threshold on the accumulated deviatoric strain.
THRESHOLD = 0.15


def central_region(points: np.ndarray, specimen: Specimen, fraction: float | None) -> np.ndarray:
    """``(n,)`` true for points in the central region (all true when ``fraction`` is None)."""
    points = np.asarray(points, float)
    if fraction is None:
        return np.ones(points.shape[0], dtype=bool)
    fraction = float(fraction)
    if not 0.0 < fraction <= 1.0:
        raise DicError(f"band: the central-region fraction must lie in (0, 1], found {fraction}")
    mid = 0.5 * (specimen.z_bottom + specimen.z_top)
    return ((specimen.radial(points) <= fraction * specimen.radius)
            & (np.abs(points[:, 2] - mid) <= 0.5 * fraction * specimen.height))


def identify_band(centres: np.ndarray, gamma: np.ndarray, specimen: Specimen,
                  threshold: float = THRESHOLD, central: float | None = None) -> np.ndarray:
    """Band mask ``(n,)`` of elements with centres ``(n, 3)`` and accumulated γ ``(n,)``."""
    if not (np.isfinite(threshold) and threshold > 0):
        raise DicError(f"band: threshold must be > 0, found {threshold}")
    band = (np.asarray(gamma) > threshold) & central_region(centres, specimen, central)
    if not band.any():
        where = "in the central region" if central is not None else "in the specimen"
        raise DicError(f"band: no element {where} has an accumulated deviatoric strain above "
                       f"{threshold:g} (largest {np.nanmax(gamma):.4g}); lower the threshold or "
                       "check the data (are the fields incremental or total?)")
    return band
