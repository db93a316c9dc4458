"""A band that forms before the peak: its plane's friction as it hardens, by its own γ.

Where the DIC's band forms before the load's peak (the localisation stage k_s ≤ the peak
stage k_p), band and outside both flow over the increments k_s − 1 → k_p while the load still
rises: the outside hardens diffusely on the cone of its μ, and the band slips at the same load.
Two mechanisms that flow at one load share the platen's travel in a way a model whose PIVs are
frozen within each step (perfect plasticity) leaves open; and the friction of the band's plane
from its μ, β as a pure slip (:func:`granular_ms.continuum.plane_slip.slip_friction`) is above
the load's traction ratio there, since the measured band flows in a mixed mode, the outside's
diffuse strain plus its slip. This module gives that band what decides the share in an
elastic–plastic solid: its hardening, as the friction of its plane against its own γ.

The friction at stage k is :func:`flow_friction` of the band's μ_k and its measured plastic
increment k − 1 → k: the traction ratio on the band's plane of the Drucker–Prager stress that
flows in the band's measured mode. The knots run from stage k_s − 1, the band still
homogeneous, to the peak, at the band's accumulated γ = Σ Δε_s of its mean increments (the same
measure as a quadrature point's γ). A band point whose γ lies between two knots slips until
its plane's friction at its γ reaches the traction the load puts on it.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from granular_ms import tensors
from granular_ms.dic import plastic as plastic_mod

log = logging.getLogger(__name__)


def flow_friction(mu: float, plastic_increment: np.ndarray, normal: np.ndarray) -> float:
    """Traction ratio |τ|/(−σ_n) on the plane of unit normal ``normal`` of the Drucker–Prager
    stress of friction ``mu`` (−q/p) that flows in the direction of ``plastic_increment``
    (3 × 3, tension positive): its deviator is parallel to the increment's (the potential
    q + β p), so the ratio does not depend on the stress's magnitude.

    For a slip increment sym(s ⊗ n) + δ n ⊗ n on that plane (s ⊥ n) it equals the slip
    plane's friction μ_p(μ, β) of the increment's β; for a diffuse increment it is the
    traction that the cone's stress puts on the plane. Raises ValueError where the increment
    has no shear or the stress is not compressive on the plane.
    """
    inc = np.asarray(plastic_increment, float)
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    shear = float(tensors.deviatoric_strain(inc))
    if not shear > 0.0 or not mu > 0.0:
        raise ValueError(f"flow friction: needs mu > 0 and a plastic increment with shear, found "
                         f"mu = {mu!r}, eps_s = {shear:.3g}")
    # the stress of q = 1: p = −1/μ, s = (2/3) dev Δε^p / Δε_s^p (then √(3/2)|s| = 1)
    sigma = -np.eye(3) / mu + (2.0 / 3.0) * tensors.deviator(inc) / shear
    t = sigma @ n
    sn = float(t @ n)
    if not sn < 0.0:
        raise ValueError(f"flow friction: the stress of mu = {mu:.4g} in that mode is not "
                         f"compressive on the plane (sigma_n/q = {sn:.3g})")
    return float(np.linalg.norm(t - sn * n) / -sn)


@dataclass(frozen=True)
class HardeningBand:
    """The friction of the band's plane against the band's own accumulated γ.

    Attributes:
        stages: the DIC stages of the knots, k_s − 1 .. k_p.
        gamma: the band's accumulated γ at those stages (increasing).
        friction: the plane's friction |τ|/(−σ_n) at those stages (:func:`flow_friction`).
    """

    stages: np.ndarray
    gamma: np.ndarray
    friction: np.ndarray

    @property
    def first_stage(self) -> int:
        """The first stage whose load steps the hardening governs (the localisation stage)."""
        return int(self.stages[0]) + 1

    @property
    def last_stage(self) -> int:
        """The last such stage (the peak)."""
        return int(self.stages[-1])

    def friction_at(self, gamma: np.ndarray) -> np.ndarray:
        """The plane's friction at accumulated γ ``gamma``: linear between the knots, held
        beyond them."""
        return np.interp(np.asarray(gamma, float), self.gamma, self.friction)

    def to_dict(self) -> dict:
        return {"stages": [int(k) for k in self.stages], "gamma": [float(g) for g in self.gamma],
                "friction": [float(f) for f in self.friction]}


def hardening_band(a, normal: np.ndarray) -> HardeningBand | None:
    """The :class:`HardeningBand` of a :class:`~granular_ms.dic.analysis.DicAnalysis` on the
    band's fitted plane of unit normal ``normal``, or None where the band forms after the
    peak (it then softens from its formation, and a look-up by the travel decides its slip),
    or where the knots are not usable (logged: a stage without shear, a γ that does not grow).

    μ_k is the provider's: μ_cv plus the band's β from the localisation stage on, the
    homogeneous β before it. The plastic increment is the band's mean increment less the
    elastic part of the load curve's stress increment (:func:`granular_ms.dic.plastic.plastic_part`).
    """
    split, peak = int(a.split_stage), int(a.peak_stage)
    if split > peak or split < 1:
        return None
    history = a.histories["band"]
    strain = np.asarray(history.strain, float)
    if not np.all(np.isfinite(strain)):
        return None
    c = a.calibration
    dq, dp = plastic_mod.stage_stress_increments(a.curve, a.stages)
    stages = np.arange(split - 1, peak + 1)
    gamma = np.asarray(history.gamma, float)[stages]
    friction = []
    for k in stages:
        if k < 1:
            log.info("band hardening: the band forms at stage 1; none (no stage before it)")
            return None
        increment = strain[k] - strain[k - 1]
        plastic = plastic_mod.plastic_part(increment, dq[k - 1], dp[k - 1], c.shear_modulus,
                                                c.bulk_modulus)
        beta = a.beta_band[k] if k >= split else a.beta_all[k]
        try:
            friction.append(flow_friction(float(a.mu_cv + beta), plastic, normal))
        except ValueError as exc:
            log.warning("band hardening: stage %d: %s; the band's plane keeps its slip friction", k, exc)
            return None
    if np.any(np.diff(gamma) <= 0):
        log.warning("band hardening: the band's gamma does not grow over stages %d..%d (%s); the "
                    "band's plane keeps its slip friction", stages[0], stages[-1], np.round(gamma, 5))
        return None
    return HardeningBand(stages, gamma, np.asarray(friction, float))


__all__ = ["HardeningBand", "flow_friction", "hardening_band"]
