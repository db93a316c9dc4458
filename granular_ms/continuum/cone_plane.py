"""A Drucker–Prager cone and a slip plane at one point: the two-surface return (pure numpy).

A point of a shear band may flow diffusely, as a Drucker–Prager continuum does, and slip on
the band's mid-plane: two mechanisms side by side, **tension positive**,

    f_c = q + μ_c p ≤ 0,    Δε^p_c = Δλ_c r_c,  r_c = √(3/2) ŝ + (β_c/3) δ     (cone)
    f_p = |τ| + μ_p σ_n ≤ η Δλ_p,  Δε^p_p = Δλ_p r_p,  r_p = sym(s⊗n) + δ_p n⊗n   (plane)

with ŝ = dev σ / |dev σ| and the plane's traction t = σ n, σ_n = n·t, τ = t − σ_n n,
s = τ/|τ| (:mod:`granular_ms.continuum.plane_slip`; μ_p and the dilation ratio δ_p come from
the band's μ, β there, η is the plane's overstress modulus). μ_c, β_c, μ_p and δ_p are
frozen over the step.

**Which mechanisms act** is decided per point from the single returns, whose closed forms are
those of :func:`granular_ms.continuum.drucker_prager.return_map` and
:func:`granular_ms.continuum.plane_slip.return_map`: the cone's return is kept where the
plane admits its stress, else the plane's where the cone admits its stress; where neither
does, both act.

**Both at once** (closest-point projection). The unknowns σ, Δλ_c, Δλ_p solve

    σ − σ^tr + D^e (Δλ_c r_c(σ) + Δλ_p r_p(σ)) = 0,   f_c(σ) = 0,   f_p(σ) − η Δλ_p = 0,

by Newton's method from the trial state, with ∂r_c/∂σ = √(3/2) (I_dev − ŝ⊗ŝ)/|dev σ| and
∂r_p/∂σ = W⊗W/|τ|, W = sym(w⊗n), w = n × s (the turn of s within the plane). The
consistent tangent is the stress block of J⁻¹ [D^e; 0] with J that Newton matrix at the
solution. A point where this does not converge, or ends with a negative multiplier, keeps
the plane's return (the band's own mechanism); the count is logged.

Tangent index convention ``D[k, i, j] = ∂σ_i/∂ε_j`` (Mandel), as everywhere.
"""

from __future__ import annotations

import logging

import numpy as np

from granular_ms.continuum.drucker_prager import elastic_stiffness, yield_function
from granular_ms.continuum.drucker_prager import return_map as cone_return_map
from granular_ms.continuum.plane_slip import plane_traction, sym_dyad
from granular_ms.continuum.plane_slip import return_map as plane_return_map
from granular_ms.tensors import IDENTITY_MANDEL

logger = logging.getLogger(__name__)

#: Branch codes of :func:`return_map`.
ELASTIC, CONE, PLANE, BOTH = 0, 1, 2, 3

_SQRT3_2 = np.sqrt(1.5)
_IDEV = np.eye(6) - np.outer(IDENTITY_MANDEL, IDENTITY_MANDEL) / 3.0
#: Newton iterations of the two-surface return, and its tolerance relative to the trial stress.
MAX_ITERATIONS, TOLERANCE = 40, 1e-11


def _plane_yield(sigma, nrm, mu_p):
    """f_p = |τ| + μ_p σ_n of the stresses on their planes."""
    sn, _, size = plane_traction(sigma, nrm)
    return size + mu_p * sn


def _elastic_compliance(K, G, x):
    """(D^e)⁻¹ x = dev x / 2G + tr x δ / 9K for Mandel ``x`` ``(n, 6)``."""
    tr = x[:, :3].sum(axis=1)
    dev = x - (tr / 3.0)[:, None] * IDENTITY_MANDEL
    return dev / (2.0 * G[:, None]) + (tr / (9.0 * K))[:, None] * IDENTITY_MANDEL


def _both(sigma_tr, nrm, mu_c, beta_c, mu_p, delta, K, G, eta):
    """Closest-point projection on both surfaces at m points: ``(stress, λ_c, λ_p, J, ok)``."""
    m = sigma_tr.shape[0]
    De = elastic_stiffness(K, G)
    N = sym_dyad(nrm, nrm)
    sigma, lam = sigma_tr.copy(), np.zeros((m, 2))
    scale = np.linalg.norm(sigma_tr, axis=1) + G * 1e-12
    J = np.zeros((m, 8, 8))
    converged = np.zeros(m, bool)
    for _ in range(MAX_ITERATIONS):
        tr = sigma[:, :3].sum(axis=1)
        dev = sigma - (tr / 3.0)[:, None] * IDENTITY_MANDEL
        size_s = np.linalg.norm(dev, axis=1)
        shat = dev / np.where(size_s > 0.0, size_s, 1.0)[:, None]
        sn, tau, size_t = plane_traction(sigma, nrm)
        s = tau / np.where(size_t > 0.0, size_t, 1.0)[:, None]  # zero where τ = 0
        S = sym_dyad(s, nrm)
        W = sym_dyad(np.cross(nrm, s), nrm)
        r_c = _SQRT3_2 * shat + (beta_c / 3.0)[:, None] * IDENTITY_MANDEL
        a_c = _SQRT3_2 * shat + (mu_c / 3.0)[:, None] * IDENTITY_MANDEL
        r_p = S + delta[:, None] * N
        a_p = S + mu_p[:, None] * N
        Dr_c = np.einsum("kij,kj->ki", De, r_c)
        Dr_p = np.einsum("kij,kj->ki", De, r_p)
        residual = np.concatenate([
            sigma - sigma_tr + lam[:, :1] * Dr_c + lam[:, 1:] * Dr_p,
            (_SQRT3_2 * size_s + mu_c * tr / 3.0)[:, None],
            (size_t + mu_p * sn - eta * lam[:, 1])[:, None]], axis=1)
        converged = np.linalg.norm(residual, axis=1) <= TOLERANCE * scale
        turn_c = _SQRT3_2 / np.where(size_s > 0, size_s, 1.0)
        dr_c = turn_c[:, None, None] * (_IDEV - np.einsum("ki,kj->kij", shat, shat))
        dr_p = np.einsum("ki,kj->kij", W, W) / np.where(size_t > 0, size_t, 1.0)[:, None, None]
        J[:, :6, :6] = np.eye(6) + np.einsum("kij,kjl->kil", De, lam[:, 0, None, None] * dr_c
                                             + lam[:, 1, None, None] * dr_p)
        J[:, :6, 6], J[:, :6, 7] = Dr_c, Dr_p
        J[:, 6, :6], J[:, 7, :6] = a_c, a_p
        J[:, 7, 7] = -eta
        if converged.all():
            break
        step = np.linalg.solve(J, -residual[:, :, None])[:, :, 0]
        step[converged] = 0.0
        sigma = sigma + step[:, :6]
        lam = lam + step[:, 6:]
    ok = converged & np.all(lam >= 0.0, axis=1) & np.all(np.isfinite(sigma), axis=1)
    return sigma, lam[:, 0], lam[:, 1], J, ok


def return_map(sigma_old, deps, normal, mu_c, beta_c, mu_p, delta, K, G, viscosity=0.0,
               cone_tangent: str = "consistent"):
    """Stress update of the cone and the plane at n points (module docstring).

    Args:
        sigma_old, deps: committed stress and strain increment, ``(n, 6)`` Mandel (Pa).
        normal: unit normals of the planes, ``(3,)`` or ``(n, 3)``.
        mu_c, beta_c: the cone's friction and dilatancy, scalars or ``(n,)``.
        mu_p, delta: the plane's friction and dilation ratio, scalars or ``(n,)``.
        K, G: moduli, Pa, scalars. viscosity: the plane's overstress modulus η ≥ 0, Pa.
        cone_tangent: the tangent kind of the cone's single return.

    Returns:
        ``(stress, plastic_strain_increment, branch, tangent)``: ``(n, 6)``, ``(n, 6)``, ``(n,)``
        codes ELASTIC, CONE, PLANE, BOTH, and ``(n, 6, 6)``.
    """
    sigma_old = np.asarray(sigma_old, float)
    deps = np.asarray(deps, float)
    n = sigma_old.shape[0]
    nrm = np.broadcast_to(np.asarray(normal, float), (n, 3))
    nrm = nrm / np.linalg.norm(nrm, axis=1)[:, None]
    mu_c, beta_c, mu_p, delta, eta = (np.broadcast_to(np.asarray(x, float), (n,)).copy()
                                      for x in (mu_c, beta_c, mu_p, delta, viscosity))
    K, G = float(K), float(G)
    cone = cone_return_map(sigma_old, deps, mu_c, beta_c, K, G, tangent=cone_tangent)
    plane = plane_return_map(sigma_old, deps, nrm, mu_p, delta, K, G, viscosity=eta)
    p_stress, _, _, p_deps, p_D = plane
    sigma_tr = sigma_old + np.einsum("ij,kj->ki", elastic_stiffness(K, G), deps)
    tol = TOLERANCE * 10.0 * (np.linalg.norm(sigma_tr, axis=1) + 1.0)
    cone_on = cone.branch != 0
    plane_on = _plane_yield(sigma_tr, nrm, mu_p) > 0.0
    keep_cone = cone_on & (_plane_yield(cone.stress, nrm, mu_p) <= tol)
    keep_plane = ~keep_cone & plane_on & (yield_function(p_stress, mu_c) <= tol)
    both = (cone_on | plane_on) & ~keep_cone & ~keep_plane

    stress = np.where(keep_cone[:, None], cone.stress, p_stress)
    deps_p = np.where(keep_cone[:, None], cone.plastic_strain_increment, p_deps)
    D = np.where(keep_cone[:, None, None], cone.tangent.matrix(), p_D)
    branch = np.where(keep_cone, CONE, np.where(plane_on, PLANE, ELASTIC)).astype(np.int8)
    failed = 0
    if both.any():
        k = np.flatnonzero(both)
        s, _, _, J, ok = _both(sigma_tr[k], nrm[k], mu_c[k], beta_c[k], mu_p[k], delta[k],
                               np.full(k.size, K), np.full(k.size, G), eta[k])
        failed = int((~ok).sum())
        k, s, J = k[ok], s[ok], J[ok]
        stress[k] = s
        deps_p[k] = _elastic_compliance(np.full(k.size, K), np.full(k.size, G), sigma_tr[k] - s)
        rhs = np.zeros((k.size, 8, 6))
        rhs[:, :6, :] = elastic_stiffness(K, G)
        D[k] = np.linalg.solve(J, rhs)[:, :6, :]
        branch[k] = BOTH
    if logger.isEnabledFor(logging.DEBUG):
        logger.debug("cone and plane: %d points, %d elastic, %d cone, %d plane, %d both, "
                   "%d kept the plane's return", n, int((branch == ELASTIC).sum()),
                   int((branch == CONE).sum()), int((branch == PLANE).sum()),
                   int((branch == BOTH).sum()), failed)
    return stress, deps_p, branch, D


__all__ = ["BOTH", "CONE", "ELASTIC", "PLANE", "return_map"]
