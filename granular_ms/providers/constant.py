"""The ``constant`` provider: the same μ and β at every point and stage (perfect plasticity)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granular_ms.providers.base import Drive, PointQuery


@dataclass(frozen=True)
class ConstantField:
    """Uniform PIVs. ``mu`` ≥ 0 (friction, −q/p at yield), ``beta`` (dilatancy, > 0 dilative)."""

    mu: float
    beta: float
    drive: Drive = "global"

    def __post_init__(self):
        if not np.isfinite(self.mu) or self.mu < 0:
            raise ValueError(f"provider 'constant': mu must be a finite number >= 0, found {self.mu!r}")
        if not np.isfinite(self.beta):
            raise ValueError(f"provider 'constant': beta must be finite, found {self.beta!r}")

    def __call__(self, query: PointQuery) -> tuple[np.ndarray, np.ndarray]:
        n = len(query.points)
        return np.full(n, float(self.mu)), np.full(n, float(self.beta))
