"""The provider → continuum seam: one batched call on arrays.

The continuum asks a :class:`PIVField` for the friction μ and dilatancy β at its quadrature
points, once per load step (the values are then frozen within the step). Everything a provider
knows — unit cells, shear-band masks, curves — stays behind this call; a provider never sees
dolfinx, and the continuum never knows where the PIVs come from.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

import numpy as np

#: What drives the look-up: the accumulated deviatoric strain γ at each point, or the sample's.
Drive = Literal["local", "global"]


@dataclass(frozen=True)
class PointQuery:
    """State of the continuum's quadrature points at the start of a load step.

    Attributes:
        points: quadrature-point coordinates, shape ``(n, 3)``, m (reference configuration).
        cell_centres: centre of the element holding each point, shape ``(n, 3)``, m.
        gamma: accumulated deviatoric strain γ = Σ Δε_s at each point, shape ``(n,)``.
        global_gamma: accumulated deviatoric strain of the whole sample (volume average).
        stage: index of the load step about to be solved (1 for the first).
        bounds: bounding box of the whole FE domain ``[[xmin, ymin, zmin], [xmax, ymax, zmax]]``, m.
    """

    points: np.ndarray
    cell_centres: np.ndarray
    gamma: np.ndarray
    global_gamma: float
    stage: int
    bounds: np.ndarray


@runtime_checkable
class PIVField(Protocol):
    """μ and β at quadrature points. ``drive`` says whether local or global γ is used."""

    drive: Drive

    def __call__(self, query: PointQuery) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(mu, beta)``, each of shape ``(n,)``: μ ≥ 0, β > 0 dilative."""
        ...


def driving_gamma(field: PIVField, query: PointQuery) -> np.ndarray:
    """The γ a field looks its values up with: per point, or the global value broadcast."""
    if field.drive == "global":
        return np.full(len(query.gamma), float(query.global_gamma))
    if field.drive == "local":
        return np.asarray(query.gamma, dtype=float)
    raise ValueError(f"PIV field {type(field).__name__}: drive must be 'local' or 'global', found {field.drive!r}")
