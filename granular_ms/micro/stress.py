"""Average stress of a particle assembly (Eq. 2.12 of Andrade et al. 2011), Pa, tension positive.

Love–Weber / Christoffersen average over a region of volume ``V``::

    σ̄ = sym[(1/V) Σ_c f^c ⊗ d^c]                 (contact form, whole sample)
      = sym[(1/V) Σ_{p∈V} Σ_{c∈p} f^c_p ⊗ (x^c − x^p)]   (per-particle form, any region)

``f^c`` is the force on the first body, ``d^c`` the branch vector (second − first centre,
periodic image shifted; contact point − centre for a wall contact), ``x^c`` the contact point.
The two forms agree for the whole sample, wall contacts included, because the contributions of
the two bodies of a particle contact add up to ``f ⊗ d``. A region (unit cell) collects the
per-particle terms of its particles, so the volume-weighted cell stresses sum to the sample
stress whatever the partition. Repulsive contacts give negative (compressive) stress.
"""

from __future__ import annotations

import numpy as np

from granular_ms.micro.cells import UnitCells
from granular_ms.micro.snapshot import Snapshot, minimum_image


def _sym(t: np.ndarray) -> np.ndarray:
    return 0.5 * (t + np.swapaxes(t, -1, -2))


def contact_arms(snap: Snapshot) -> tuple[np.ndarray, np.ndarray]:
    """Vectors from the centre of each body to the contact point, m.

    Returns ``(arm_first, arm_second)``, each ``(m, 3)``; ``arm_first`` is the minimum image of
    ``contact_point − x_first`` (the branch vector for a wall contact), ``arm_second`` is
    ``arm_first − d`` for particle contacts (the second centre taken at its shifted image) and
    zero for wall contacts.
    """
    wall = snap.contact_is_wall
    first = snap.rows_of(snap.contact_ids[:, 0], "contact")
    arm1 = minimum_image(snap.contact_points - snap.positions[first], snap)
    arm1[wall] = snap.branch_vectors[wall]
    arm2 = arm1 - snap.branch_vectors
    arm2[wall] = 0.0
    return arm1, arm2


def particle_moments(snap: Snapshot) -> np.ndarray:
    """Per-particle stress moment ``Σ_{c∈p} f^c_p ⊗ (x^c − x^p)``, ``(n, 3, 3)`` N·m, by row.

    Not symmetrised (a particle out of moment equilibrium gives a skew part).
    """
    moments = np.zeros((snap.num_particles, 3, 3))
    if snap.num_contacts == 0:
        return moments
    arm1, arm2 = contact_arms(snap)
    f = snap.contact_forces
    inner = ~snap.contact_is_wall
    first = snap.rows_of(snap.contact_ids[:, 0], "contact")
    second = snap.rows_of(snap.contact_ids[inner, 1], "contact")
    np.add.at(moments, first, f[:, :, None] * arm1[:, None, :])
    np.add.at(moments, second, -f[inner, :, None] * arm2[inner, None, :])
    return moments


def average_stress(snap: Snapshot, volume: float | None = None) -> np.ndarray:
    """Average stress of the whole sample, ``(3, 3)`` Pa: ``sym[(1/V) Σ_c f ⊗ d]``.

    ``volume`` defaults to the box volume of the snapshot (inside the walls / the periodic cell).
    """
    volume = snap.volume if volume is None else float(volume)
    m = np.einsum("ci,cj->ij", snap.contact_forces, snap.branch_vectors)
    return _sym(m) / volume


def cell_stresses(snap: Snapshot, cells: UnitCells) -> np.ndarray:
    """Average stress of each unit cell, ``(k, 3, 3)`` Pa (per-particle form).

    Cell ``k`` has volume ``cells.fractions[k] × snap.volume``; its particles are those assigned
    at the reference stage, looked up by id (a missing id is an error naming it).
    """
    rows = snap.rows_of(cells.ids, "cell member")
    moments = particle_moments(snap)[rows]
    k = len(cells)
    per_cell = np.zeros((k, 3, 3))
    np.add.at(per_cell, cells.labels, moments)
    volumes = cells.fractions * snap.volume
    return _sym(per_cell) / volumes[:, None, None]


def wall_normal_stress(snap: Snapshot) -> np.ndarray:
    """Normal stresses ``(σ_xx, σ_yy, σ_zz)`` from the wall forces, Pa: ``(F_j− − F_j+)·e_j / (2 A_j)``.

    ``A_j`` is the current area of the walls normal to ``j``; ``F`` the force of the particles on
    the wall (``snap.wall_forces``), so compression is negative. Periodic directions give NaN.
    Exact against :func:`average_stress` for frictionless walls and particles in equilibrium.
    """
    if snap.wall_forces is None:
        raise ValueError(f"{snap.where}: no wall_forces recorded")
    lengths = snap.lengths
    areas = np.prod(lengths) / lengths
    f = snap.wall_forces
    out = np.array([(f[2 * j, j] - f[2 * j + 1, j]) / (2.0 * areas[j]) for j in range(3)])
    out[snap.periodic] = np.nan
    return out
