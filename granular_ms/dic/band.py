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


def outside_of(centres: np.ndarray, in_band: np.ndarray, spacing) -> np.ndarray:
    """Elements ``(n,)`` of the outside whose β is measured: not in the band, and not sharing a
    face with a band element (a centre one ``spacing`` from a band centre along an axis).

    An element beside the band may straddle its edge: it holds part of the band's jump, and
    its plastic β lies between the band's and the outside's. On the second manufactured family
    (elements of 3 mm, a 7.5 mm band) these are 81 of the 438 outside elements and pull the
    outside's median plastic β at stages 5 and 6 down to 0.147 and 0.219; without them it is
    0.169 and 0.265 (answers 0.17 and 0.26).
    """
    from scipy.spatial import cKDTree

    in_band = np.asarray(in_band, bool)
    if not in_band.any():
        return ~in_band
    scaled = np.asarray(centres, float) / np.asarray(spacing, float)
    d, _ = cKDTree(scaled[in_band]).query(scaled)
    return ~in_band & (d > 1.0 + 1e-6)


def fit_plane(centres: np.ndarray, in_band: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Mid-plane of a planar band: ``(point, unit normal, half-thickness)``, m, or None.

    The DIC measures only a cropped part of the specimen; beyond it a planar band is taken to
    go on along its own plane to the membrane and the platens. Each vertical column of
    elements (``spacing`` apart, m) that crosses the whole band holds it over an interval of z
    whose midpoint lies on the mid-plane, whatever the crop; the plane z = a + b x + c y is the
    least-squares fit through those midpoints (principal axes of the band's centres would tilt
    it: a dipping slab cut by vertical walls is a parallelogram). The half-thickness is the
    mean half-interval, half an element added (unbiased for a band whose edges fall anywhere
    between the centres), measured along the normal. None when fewer
    than 3 columns cross the band (or for a vertical band).
    """
    centres = np.asarray(centres, float)
    band = np.asarray(in_band, bool)
    h = float(spacing)
    if band.sum() < 3 or band.all() or not h > 0:
        return None
    keys = np.round(centres[:, :2] / h).astype(np.int64)
    _, column = np.unique(keys, axis=0, return_inverse=True)
    column = column.reshape(-1)
    rows = []
    for c in np.unique(column[band]):
        members = column == c
        z_all, z_band = centres[members, 2], centres[members & band, 2]
        # a column whose band interval reaches the end of the data does not cross the band
        if z_band.min() > z_all.min() and z_band.max() < z_all.max():
            x, y = centres[members & band, :2].mean(axis=0)
            rows.append((x, y, 0.5 * (z_band.min() + z_band.max()), 0.5 * (z_band.max() - z_band.min()) + 0.5 * h))
    if len(rows) < 3:
        return None
    rows = np.array(rows)
    design = np.column_stack([np.ones(len(rows)), rows[:, 0], rows[:, 1]])
    (a, b, c), *_ = np.linalg.lstsq(design, rows[:, 2], rcond=None)
    normal = np.array([-b, -c, 1.0]) / np.sqrt(1.0 + b * b + c * c)
    x0, y0 = rows[:, 0].mean(), rows[:, 1].mean()
    point = np.array([x0, y0, a + b * x0 + c * y0])
    return point, normal, float(np.mean(rows[:, 3])) * float(normal[2])
