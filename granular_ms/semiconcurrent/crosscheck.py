"""The built-in and the LAMMPS grain cell on the same packing and the same strain path.

:func:`prepared_packing` builds a packing with the built-in engine (``random_cell`` and
``compress_isotropically``, the contact law ``andrade2011`` of the paper's Table 1) and leaves
it at rest without tangential springs: that state is what LAMMPS can be given exactly
(:meth:`~granular_ms.semiconcurrent.lammps_cell.LammpsCell.from_periodic_cell` takes positions,
diameters, cell matrix, contact law, density and time step, but no contact history). Both
engines start from it.

:func:`drive_path` drives a :class:`~granular_ms.semiconcurrent.cell.GrainCell` along a
deviatoric path at servo-held mean stress (axisymmetric compression by default, the z axis
axial: ``Δe = Δε_s · diag(½, ½, −1)``), accepting every increment, and returns the record of
each: accumulated ε_s, μ at its end, and β = Δε_v/Δε_s. :func:`compare` sets the two records
side by side: μ's largest relative difference over the path and β's largest absolute
difference past the peak of μ.
"""

from __future__ import annotations

import time

import numpy as np

from granular_ms import tensors
from granular_ms.dem.packing import RadiusDistribution
from granular_ms.dem.params import andrade2011
from granular_ms.dem.periodic import PeriodicCell
from granular_ms.dem.periodic_loading import CellSettings, compress_isotropically, random_cell

#: Axisymmetric compression along z, of ε_s = 1.
TRIAXIAL = np.diag([0.5, 0.5, -1.0])


def prepared_packing(n: int, mean_stress: float, seed: int, d50: float = 1e-3,
                     settings: CellSettings = CellSettings()) -> PeriodicCell:
    """A built-in packing of ``n`` spheres compressed isotropically to ``mean_stress`` (Pa, < 0),
    then at rest and without tangential springs, its forces recomputed (see the module
    docstring)."""
    cell = random_cell(n, andrade2011(-mean_stress, d50), RadiusDistribution(d50=d50), seed=seed)
    compress_isotropically(cell, mean_stress, settings)
    cell.vel[:] = 0.0
    cell.omega[:] = 0.0
    cell.spring[:] = 0.0
    cell.set_velocity_gradient(np.zeros((3, 3)))
    cell.servo[:] = 0.0
    cell.refresh_forces()
    return cell


def drive_path(cell, mean_stress: float, increment: float, total: float,
               direction: np.ndarray = TRIAXIAL, on_step=None) -> list[dict]:
    """Drive ``cell`` (a GrainCell) by increments of ε_s = ``increment`` up to ``total`` along
    ``direction`` (a deviator of ε_s = 1) at ``mean_stress`` (Pa); every increment is accepted.
    ``on_step(k, cell)`` is called after each accept."""
    step = tensors.to_mandel(np.asarray(direction, dtype=float) * increment)
    rows, gamma = [], 0.0
    for k in range(int(round(total / increment))):
        t = time.perf_counter()
        a = cell.advance(step, mean_stress)
        if not a.converged:
            raise RuntimeError(f"increment {k + 1}: no equilibrium ({a.info})")
        cell.accept()
        gamma += a.eps_s
        rows.append({"eps_s": gamma, "mu": float(a.mu), "beta": float(a.eps_v / a.eps_s),
                     "eps_v": float(a.eps_v), "wall_s": time.perf_counter() - t,
                     "p": float(a.info.get("p", a.info.get("mean_stress", np.nan)))})
        if on_step is not None:
            on_step(k, cell)
    return rows


def smoothed(values: np.ndarray, window: int) -> np.ndarray:
    """Centred moving mean over ``window`` (odd) entries, shortened at the ends."""
    values = np.asarray(values, dtype=float)
    half = int(window) // 2
    return np.array([values[max(0, k - half):k + half + 1].mean() for k in range(len(values))])


def compare(a: list[dict], b: list[dict], window: int = 1) -> dict:
    """μ's and β's differences between two records of the same path (see the module docstring):
    ``mu_rel_max`` over the whole path, ``beta_abs_max_post_peak`` from the increment after the
    peak of μ (the later of the two peaks) on, and the peaks themselves; with ``window`` > 1,
    of the centred moving means of μ and β over that many increments."""
    mu_a, mu_b = (smoothed([r["mu"] for r in x], window) for x in (a, b))
    be_a, be_b = (smoothed([r["beta"] for r in x], window) for x in (a, b))
    eps = np.array([r["eps_s"] for r in a])
    rel = np.abs(mu_b - mu_a) / np.abs(mu_a)
    peak = int(max(np.argmax(mu_a), np.argmax(mu_b)))
    post = slice(peak + 1, None)
    return {"mu_rel_max": float(rel.max()), "mu_rel_mean": float(rel.mean()),
            "mu_rel_max_at": float(eps[int(np.argmax(rel))]),
            "peak_eps_s": [float(eps[np.argmax(mu_a)]), float(eps[np.argmax(mu_b)])],
            "peak_mu": [float(mu_a.max()), float(mu_b.max())],
            "beta_abs_max_post_peak": float(np.abs(be_b[post] - be_a[post]).max()) if peak + 1 < len(eps) else 0.0,
            "post_peak_from_eps_s": float(eps[min(peak + 1, len(eps) - 1)])}


__all__ = ["TRIAXIAL", "compare", "drive_path", "prepared_packing", "smoothed"]
