"""The plastic part of DIC strain increments, and the stage where the deformation localises.

The model's β is a *plastic* dilatancy (Δε_v^p = β Δλ, Δε_s^p = Δλ), but a DIC increment holds
elastic strain too: −G/K ≈ −0.46 of volume change per unit shear for ν = 0.3 on loading, +G/K
on unloading. Taking β from the total increment therefore makes an elastic stage look
contractive and an elastically unloading block look dilative. Here the elastic part is removed
with the load curve's stress increment and the calibrated K, G (isotropic elasticity, the
specimen's mean stress state):

    Δσ = Δp δ + Δs,  Δs = −Δq dev(e_z ⊗ e_z) = Δq diag(1/3, 1/3, −2/3),
    Δε^e = Δs/(2G) + Δp δ/(3K),  Δε^p = Δε − Δε^e

(tension positive, z axial: q rising makes σ_zz more compressive). Δp is the load curve's
``mean_stress`` increment, or −Δq/3 at constant confining pressure.

The localisation stage is the first plastic stage whose plastic increment concentrates in the
band: the median plastic Δε_s of the band elements exceeds ``LOCALISATION_RATIO`` (2) times the
median of the others. A homogeneous increment gives a ratio near 1 and a localised one of order
ten or more; the plastic part is used because the elastic strain, the same everywhere, would
dilute the ratio of a band that forms while the rest still hardens.
"""

from __future__ import annotations

import numpy as np

#: Band/outside ratio of median Δε_s from which an increment counts as localised.
LOCALISATION_RATIO = 2.0


def stress_increments(q: np.ndarray, p: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """``(Δq, Δp)`` of the increments between consecutive stage values (Pa, ``(N,)``).

    ``p`` None (or NaN): constant confining pressure, Δp = −Δq/3.
    """
    dq = np.diff(np.asarray(q, float))
    if p is None or not np.all(np.isfinite(p)):
        return dq, -dq / 3.0
    return dq, np.diff(np.asarray(p, float))


def stage_stress_increments(curve, stages) -> tuple[np.ndarray, np.ndarray]:
    """``(Δq, Δp)`` (Pa, ``(N,)``) of a load curve's increments between the DIC stages
    ``stages`` (0..N), with Δp = −Δq/3 where the curve has no mean stress."""
    rows = [curve.row_of(int(s)) for s in stages]
    return stress_increments(curve.q[rows], curve.p[rows])


def elastic_increment(dq: float, dp: float, shear: float, bulk: float) -> np.ndarray:
    """Δε^e ``(3, 3)`` of a triaxial stress increment (Δq, Δp), Pa; module docstring."""
    ds = dq * np.diag([1.0 / 3.0, 1.0 / 3.0, -2.0 / 3.0])
    return ds / (2.0 * shear) + dp / (3.0 * bulk) * np.eye(3)


def plastic_part(d_eps: np.ndarray, dq: float, dp: float, shear: float, bulk: float) -> np.ndarray:
    """Δε^p = Δε − Δε^e for strain increments ``(..., 3, 3)``."""
    return np.asarray(d_eps, float) - elastic_increment(dq, dp, shear, bulk)


def localisation_ratios(eps_s: np.ndarray, in_band: np.ndarray) -> np.ndarray:
    """``(N,)`` median Δε_s of the band over the median of the others, per increment."""
    eps_s = np.asarray(eps_s, float)
    out = np.full(eps_s.shape[0], np.nan)
    if not in_band.any() or in_band.all():
        return out
    with np.errstate(divide="ignore", invalid="ignore"):
        band = np.nanmedian(eps_s[:, in_band], axis=1)
        rest = np.nanmedian(eps_s[:, ~in_band], axis=1)
        out = np.where(rest > 0, band / rest, np.inf)
    return out


def localisation_stage(ratios: np.ndarray, after: int, ratio: float = LOCALISATION_RATIO) -> int | None:
    """First stage k > ``after`` whose ratio reaches ``ratio`` (None when none does)."""
    for k in range(int(after) + 1, len(ratios) + 1):
        if ratios[k - 1] >= ratio:
            return k
    return None
