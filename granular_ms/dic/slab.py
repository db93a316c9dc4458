"""Limit analysis of a weak planar slab in a triaxial specimen (Drucker–Prager, c = 0).

A band of dip α (plane from horizontal, normal n = (sin α, 0, cos α)) flows while the blocks on
either side stay rigid, so the band's plastic strain increment has no in-plane part: it is a
simple shear along the down-dip direction plus a dilation along n. With the flow rule
Δε^p = Δλ (3s/(2q) + β δ/3), zero in-plane strain needs s_tt = −2qβ/9 for both in-plane
directions, hence s_nn = 4qβ/9, and the band's own deviator is q_b = √3 |τ| / √(1 − 4β²/9)
(τ the shear traction on the plane). On the yield surface p_b = −q_b/μ, so the normal traction
is σ_nn = −q_b (1/μ − 4β/9). Traction continuity with the homogeneous triaxial state outside
(σ_rr = −σ_c, σ_zz = −σ_c − q: σ_nn = −σ_c − q cos²α, |τ| = q sin α cos α) gives the q at which
the slab flows:

    q_slab = σ_c / ( √3 sin α cos α (1/μ − 4β/9) / √(1 − 4β²/9) − cos²α )

(infinite when the bracket is ≤ 0: the band cannot flow at that dip). The homogeneous
specimen flows at q_hom = 3μσ_c/(3 − μ). For sand-like μ the slab is the stronger of the two
for every dip: a Drucker–Prager band softens a specimen only down to q_slab(μ_cv, 0, α*), about
380 kPa against q_hom = 300 kPa for μ_cv = 1.5 at 100 kPa (α* ≈ 65°). Tension positive, Pa.
"""

from __future__ import annotations

import numpy as np


def homogeneous_q(mu, confining: float):
    """q at which a homogeneous triaxial specimen flows: 3μσ_c/(3 − μ), Pa."""
    mu = np.asarray(mu, float)
    return 3.0 * mu * confining / (3.0 - mu)


def slab_q(mu, beta, dip_degrees, confining: float):
    """q at which a planar band of friction μ, dilatancy β and dip α flows (module docstring)."""
    mu, beta = np.asarray(mu, float), np.asarray(beta, float)
    a = np.radians(dip_degrees)
    s, c = np.sin(a), np.cos(a)
    bracket = np.sqrt(3.0) * s * c * (1.0 / mu - 4.0 * beta / 9.0) / np.sqrt(1.0 - 4.0 * beta**2 / 9.0) - c * c
    with np.errstate(divide="ignore"):
        return np.where(bracket > 0, confining / np.where(bracket > 0, bracket, 1.0), np.inf)


def slab_stress(q: float, mu: float, beta: float, dip_degrees: float, confining: float) -> np.ndarray:
    """The band's stress ``(3, 3)`` when it flows at the outer deviator ``q`` (= q_slab).

    In the frame (x, y, z); the band's in-plane deviators are −2q_bβ/9, its normal one 4q_bβ/9.
    """
    a = np.radians(dip_degrees)
    n = np.array([np.sin(a), 0.0, np.cos(a)])
    m = np.array([np.cos(a), 0.0, -np.sin(a)])
    y = np.array([0.0, 1.0, 0.0])
    outer = np.diag([-confining, -confining, -confining - q])
    tau = float(n @ outer @ m)
    qb = np.sqrt(3.0) * abs(tau) / np.sqrt(1.0 - 4.0 * beta**2 / 9.0)
    pb = -qb / mu
    dev = (4 * qb * beta / 9) * np.outer(n, n) - (2 * qb * beta / 9) * (np.outer(m, m) + np.outer(y, y)) \
        + tau * (np.outer(n, m) + np.outer(m, n))
    return pb * np.eye(3) + dev
