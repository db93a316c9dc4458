"""A test-only grain cell with a closed-form answer: friction rising from μ_0 to a peak and
back to μ_cv with the accumulated deviatoric strain γ, dilatancy β = μ − μ_cv (Rowe-like), and
a peak friction drawn from the element's seed. It fails to reach "equilibrium" on increments of
ε_s above ``max_step``, so the farm's retries can be checked."""

from __future__ import annotations

import numpy as np

from granular_ms.semiconcurrent.cell import CellAnswer
from granular_ms.tensors import deviatoric_strain, trace

MU_CV, MU_0, GAMMA_PEAK = 1.2, 0.6, 0.02


def peak(element_id: int) -> float:
    return 1.5 + 0.2 * np.random.default_rng(element_id).random()


def friction(gamma: float, mu_peak: float) -> float:
    """μ(γ): up to the peak at GAMMA_PEAK, then down to μ_cv."""
    if gamma <= GAMMA_PEAK:
        return MU_0 + (mu_peak - MU_0) * gamma / GAMMA_PEAK
    return MU_CV + (mu_peak - MU_CV) * np.exp(-(gamma - GAMMA_PEAK) / 0.05)


class AnalyticCell:
    def __init__(self, element_id: int, max_step: float = np.inf, cost: float = 1.0):
        self.id, self.mu_peak, self.max_step, self.cost = element_id, peak(element_id), max_step, cost
        self.gamma = self.accepted = 0.0
        self.drives = []  # (increment, mean stress) of every advance

    def advance(self, increment, mean_stress):
        increment = np.asarray(increment, dtype=float)
        assert abs(float(trace(increment))) < 1e-12 * max(1.0, float(np.abs(increment).max()))  # deviatoric
        self.drives.append((increment.copy(), mean_stress))
        d = float(deviatoric_strain(increment))
        if d > self.max_step:
            return CellAnswer(0.0, 0.0, d, converged=False, info={"eps_s": d})
        mid = friction(self.gamma + 0.5 * d, self.mu_peak)  # β of the increment at its midpoint
        self.gamma += d
        return CellAnswer(friction(self.gamma, self.mu_peak), (mid - MU_CV) * d, d, info={"gamma": self.gamma})

    def accept(self):
        self.accepted = self.gamma

    def revert(self):
        self.gamma = self.accepted
