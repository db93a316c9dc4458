"""The six rigid frictionless walls: naming, control modes and the stress they measure.

Walls ``k = 0..5`` are x−, x+, y−, y+, z−, z+; wall ``k`` is normal to axis ``k // 2`` and is the
lower (``k`` even) or upper (``k`` odd) face of the box ``(xmin, xmax, ymin, ymax, zmin, zmax)``.
A wall either moves at a prescribed velocity or is servo-controlled to a target normal stress
(see :func:`granular_ms.dem.kernels.servo`).
"""

from __future__ import annotations

import numpy as np

from granular_ms.dem.kernels import WALL_SERVO, WALL_VELOCITY
from granular_ms.micro.snapshot import WALL_NAMES


def outward_sign(k: int) -> float:
    """+1 for an upper wall, −1 for a lower one."""
    return 1.0 if k % 2 else -1.0


def box_lengths(box: np.ndarray) -> np.ndarray:
    """Edge lengths ``(L_x, L_y, L_z)`` of a box ``(6,)``."""
    box = np.asarray(box, float)
    return box[1::2] - box[0::2]


def wall_areas(box: np.ndarray) -> np.ndarray:
    """Area of each of the six walls (m²), shape ``(6,)``."""
    lx, ly, lz = box_lengths(box)
    a = np.array([ly * lz, lx * lz, lx * ly])
    return np.repeat(a, 2)


def wall_pushes(box: np.ndarray, wall_forces: np.ndarray) -> np.ndarray:
    """Outward normal force on each wall (N, > 0 when the sample pushes it), shape ``(6,)``."""
    wall_forces = np.asarray(wall_forces, float)
    return np.array([outward_sign(k) * wall_forces[k, k // 2] for k in range(6)])


def wall_stress(box: np.ndarray, wall_forces: np.ndarray) -> np.ndarray:
    """Stress the walls measure, ``(3, 3)`` Pa, tension positive.

    ``σ_aa = -(P_a- + P_a+) / (2 A_a)`` from the outward pushes ``P`` of the two walls normal to
    axis ``a``; off-diagonal terms are zero (frictionless walls).
    """
    push = wall_pushes(box, wall_forces)
    area = wall_areas(box)
    s = -(push / area).reshape(3, 2).mean(axis=1)
    return np.diag(s)


__all__ = [
    "WALL_NAMES",
    "WALL_SERVO",
    "WALL_VELOCITY",
    "box_lengths",
    "outward_sign",
    "wall_areas",
    "wall_pushes",
    "wall_stress",
]
