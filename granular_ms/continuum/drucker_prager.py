"""Nonassociative Drucker–Prager return map with frozen PIVs (pure numpy, no dolfinx).

Model (docs/conventions.md), **tension positive**, stresses in Pa::

    F = q + μ p − c        (yield function)
    Q = q + β p            (plastic potential)
    Δε^p = Δλ (3 s / (2 q) + β δ / 3),  so  Δε_v^p = β Δλ,  Δε_s^p = Δλ

with p = tr σ / 3 (negative in compression), q = sqrt(3/2) |s|, s = dev σ, isotropic elasticity
(bulk modulus K, shear modulus G, Pa) and small strain. The plastic internal variables μ
(friction) and β (dilatancy) are frozen within a load step, so the return map is closed form.

Storage: symmetric tensors are Mandel 6-vectors ``(xx, yy, zz, √2 yz, √2 xz, √2 xy)`` of shape
``(n, 6)``, one row per quadrature point; per-point scalars have shape ``(n,)``. In Mandel form
``σ = D ε`` is a plain matrix–vector product and ``D`` is a plain ``(6, 6)`` matrix per point.

Tangent index convention: ``D[k, i, j] = ∂σ_i / ∂ε_j`` at point ``k`` (derivative of the new
stress with respect to the new total strain, Mandel components), and ``(x ⊗ y)_ij = x_i y_j``, so
``(x ⊗ y) : dε = x (y : dε)``. With n = s^tr / |s^tr| the tangents are stored compactly as::

    D = a I_dev + b n⊗n + c_nd n⊗δ + c_dn δ⊗n + d δ⊗δ

(:class:`CompactTangent`). ``c_nd`` couples a volumetric strain into the deviatoric stress
(it carries μ), ``c_dn`` a deviatoric strain into the mean stress (it carries β); D is symmetric
exactly when μ = β.

Branches (per point, :class:`Branch`): 0 elastic, 1 return to the cone, 2 return to the apex
σ = (c/μ) δ. The apex is chosen a priori: ``μ p^tr − c > (K μ β / 3G) q^tr``, which is exactly the
condition under which the cone return would give q < 0.

Apex tangent: the exact derivative of the apex return is zero (σ does not depend on ε there),
which would leave a singular global matrix. The tangent at apex points is therefore the elastic
stiffness scaled by ``apex_regularisation`` (default :data:`APEX_REGULARISATION` = 1e-6).
"""

from __future__ import annotations

import enum
import logging
from dataclasses import dataclass

import numpy as np

from granular_ms.continuum.law import MaterialLaw
from granular_ms.providers.base import piv_problem
from granular_ms.tensors import IDENTITY_MANDEL, deviator, deviator_stress, mean_stress, trace

logger = logging.getLogger(__name__)

#: Scale of the elastic stiffness used as the tangent at apex points (the exact one is zero).
APEX_REGULARISATION = 1.0e-6

#: Names accepted by ``return_map(..., tangent=...)``.
TANGENTS = ("consistent", "continuum")

#: Number of scalars of the compact tangent per point: a, b, c_nd, c_dn, d and n (6).
TANGENT_SIZE = 11

_SQRT6 = np.sqrt(6.0)
_SQRT3_2 = np.sqrt(1.5)
_I6 = np.eye(6)
_IDEV = _I6 - np.outer(IDENTITY_MANDEL, IDENTITY_MANDEL) / 3.0


class Branch(enum.IntEnum):
    """Branch code of the return map at a point."""

    ELASTIC = 0
    CONE = 1
    APEX = 2


@dataclass(frozen=True)
class CompactTangent:
    """Isotropic-plus-direction tangent ``D = a I_dev + b n⊗n + c_nd n⊗δ + c_dn δ⊗n + d δ⊗δ``.

    All coefficients are per point, shape ``(n,)``, in Pa; ``n`` is the unit deviatoric direction,
    shape ``(n, 6)`` (Mandel; zero at elastic and apex points). ``D[k, i, j] = ∂σ_i/∂ε_j``.
    ``kind`` is ``"consistent"`` or ``"continuum"``.
    """

    a: np.ndarray
    b: np.ndarray
    c_nd: np.ndarray
    c_dn: np.ndarray
    d: np.ndarray
    n: np.ndarray
    kind: str = "consistent"

    def __len__(self) -> int:
        return self.a.shape[0]

    def matrix(self) -> np.ndarray:
        """Full Mandel tangents, shape ``(n, 6, 6)``, Pa; ``D[k, i, j] = ∂σ_i / ∂ε_j``."""
        delta = IDENTITY_MANDEL
        nn = np.einsum("ki,kj->kij", self.n, self.n)
        nd = np.einsum("ki,j->kij", self.n, delta)
        # Split the mixed terms into symmetric and skew parts, so that D is bitwise symmetric
        # when c_nd == c_dn (μ == β).
        sym = 0.5 * (self.c_nd + self.c_dn)
        skew = 0.5 * (self.c_nd - self.c_dn)
        nd_sym = nd + np.swapaxes(nd, 1, 2)
        nd_skew = nd - np.swapaxes(nd, 1, 2)
        return (
            self.a[:, None, None] * _IDEV
            + self.b[:, None, None] * nn
            + sym[:, None, None] * nd_sym
            + skew[:, None, None] * nd_skew
            + self.d[:, None, None] * np.outer(delta, delta)
        )

    def packed(self) -> np.ndarray:
        """The storage of :class:`DruckerPrager`: ``(n, 11)`` rows ``a, b, c_nd, c_dn, d, n0..n5``."""
        return np.column_stack([self.a, self.b, self.c_nd, self.c_dn, self.d, self.n])

    def apply(self, deps: np.ndarray) -> np.ndarray:
        """``D : dε`` for strain increments ``deps`` of shape ``(n, 6)``; returns ``(n, 6)``, Pa.

        Does not build the 6×6 matrices.
        """
        deps = _as_points(deps, "deps", len(self))
        tr = trace(deps)
        nde = np.einsum("ki,ki->k", self.n, deps)
        return (
            self.a[:, None] * deviator(deps)
            + (self.b * nde + self.c_nd * tr)[:, None] * self.n
            + (self.c_dn * nde + self.d * tr)[:, None] * IDENTITY_MANDEL
        )


@dataclass(frozen=True)
class ReturnMapResult:
    """Output of :func:`return_map`, one entry per quadrature point.

    Attributes:
        stress: new stress σ, shape ``(n, 6)`` Mandel, Pa, tension positive.
        dlambda: plastic multiplier increment Δλ ≥ 0, shape ``(n,)``; equals the plastic
            deviatoric strain increment Δε_s^p (on the apex too, where Δλ := q^tr / 3G).
        branch: :class:`Branch` codes, shape ``(n,)`` (0 elastic, 1 cone, 2 apex).
        plastic_strain_increment: Δε^p, shape ``(n, 6)`` Mandel; on the cone
            Δλ (3 s/(2q) + β δ/3), on the apex the total minus the elastic increment.
        tangent: :class:`CompactTangent`, or ``None`` if no tangent was asked for.
    """

    stress: np.ndarray
    dlambda: np.ndarray
    branch: np.ndarray
    plastic_strain_increment: np.ndarray
    tangent: CompactTangent | None


def _as_points(x: np.ndarray, name: str, n: int | None = None) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != 6 or (n is not None and x.shape[0] != n):
        expected = f"({n}, 6)" if n is not None else "(n, 6)"
        raise ValueError(f"expected {name} of shape {expected} (Mandel vectors), found {x.shape}")
    return x


def _per_point(x, name: str, n: int) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    try:
        return np.broadcast_to(x, (n,)).copy()
    except ValueError:
        raise ValueError(f"expected {name} as a scalar or of shape ({n},), found {x.shape}") from None


def elastic_stiffness(K, G) -> np.ndarray:
    """Isotropic elastic stiffness ``D^e = 2G I_dev + K δ⊗δ`` in Mandel form.

    ``K`` and ``G`` in Pa, scalars (returns ``(6, 6)``) or arrays ``(n,)`` (returns ``(n, 6, 6)``).
    """
    K = np.asarray(K, dtype=float)
    G = np.asarray(G, dtype=float)
    K, G = np.broadcast_arrays(K, G)
    return 2.0 * G[..., None, None] * _IDEV + K[..., None, None] * np.outer(
        IDENTITY_MANDEL, IDENTITY_MANDEL
    )


def elastic_trial(sigma_old: np.ndarray, deps: np.ndarray, K, G) -> np.ndarray:
    """Trial stress ``σ^tr = σ_old + 2G dev Δε + K tr(Δε) δ``, shape ``(n, 6)``, Pa."""
    sigma_old = _as_points(sigma_old, "sigma_old")
    n = sigma_old.shape[0]
    deps = _as_points(deps, "deps", n)
    K = _per_point(K, "K", n)
    G = _per_point(G, "G", n)
    return sigma_old + 2.0 * G[:, None] * deviator(deps) + (K * trace(deps))[:, None] * IDENTITY_MANDEL


def yield_function(sigma: np.ndarray, mu, c=0.0) -> np.ndarray:
    """``F = q + μ p − c`` in Pa, shape ``(n,)``, for stresses ``(n, 6)`` (tension positive)."""
    sigma = _as_points(sigma, "sigma")
    n = sigma.shape[0]
    return deviator_stress(sigma) + _per_point(mu, "mu", n) * mean_stress(sigma) - _per_point(c, "c", n)


def yield_gradient(sigma: np.ndarray, mu) -> np.ndarray:
    """``∂F/∂σ = sqrt(3/2) s/|s| + μ δ/3``, shape ``(n, 6)`` (the s-term is zero where s = 0)."""
    sigma = _as_points(sigma, "sigma")
    mu = _per_point(mu, "mu", sigma.shape[0])
    return _SQRT3_2 * _unit_deviator(sigma)[0] + (mu / 3.0)[:, None] * IDENTITY_MANDEL


def _unit_deviator(sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(s/|s|, |s|)`` with s/|s| := 0 where s = 0."""
    s = deviator(sigma)
    ns = np.sqrt(np.einsum("ki,ki->k", s, s))
    safe = np.where(ns > 0.0, ns, 1.0)
    return np.where((ns > 0.0)[:, None], s / safe[:, None], 0.0), ns


def limit_deviator_triaxial(mu, sigma_c, c=0.0):
    """Limit deviator q_f (Pa) of triaxial compression at constant confining pressure.

    The radial stress is held at ``−σ_c`` (``sigma_c`` > 0 is the confining pressure magnitude,
    Pa) and the axial stress is ``−σ_c − q``; then ``p = −σ_c − q/3`` and F = 0 gives
    ``q_f = 3 (μ σ_c + c) / (3 − μ)`` (``3 μ σ_c / (3 − μ)`` for sand). Requires ``μ < 3``;
    scalars or arrays broadcast together.
    """
    mu = np.asarray(mu, dtype=float)
    if np.any(mu >= 3.0):
        raise ValueError(f"no triaxial compression limit for mu >= 3 (found max mu = {mu.max()})")
    q = 3.0 * (mu * np.asarray(sigma_c, float) + np.asarray(c, float)) / (3.0 - mu)
    return q[()] if np.ndim(q) == 0 else q


def return_map(
    sigma_old: np.ndarray,
    deps: np.ndarray,
    mu,
    beta,
    K,
    G,
    c=0.0,
    tangent: str | None = "consistent",
    apex_regularisation: float = APEX_REGULARISATION,
) -> ReturnMapResult:
    """Stress update for a strain increment at n quadrature points, PIVs frozen.

    Args:
        sigma_old: committed stress, shape ``(n, 6)`` Mandel, Pa, tension positive. It may lie
            outside the current cone (e.g. after μ dropped between steps); it is projected.
        deps: total strain increment ``ε_new − ε_old``, shape ``(n, 6)`` Mandel.
        mu: friction μ ≥ 0, scalar or ``(n,)``.
        beta: dilatancy β (> 0 dilative), scalar or ``(n,)``; ``3G + Kμβ > 0`` is required.
        K, G: bulk and shear moduli, Pa, scalars or ``(n,)``.
        c: cohesion ≥ 0, Pa, scalar or ``(n,)`` (0 for sand).
        tangent: ``"consistent"`` (algorithmic, for Newton), ``"continuum"`` (the rate tangent
            of Andrade et al. 2011, Eq. 2.9) or ``None``.
        apex_regularisation: scale of D^e used as the tangent at apex points.

    Returns:
        :class:`ReturnMapResult` with arrays of shapes ``(n, 6)`` and ``(n,)``.
    """
    if tangent is not None and tangent not in TANGENTS:
        raise ValueError(f"unknown tangent {tangent!r}; expected one of {TANGENTS} or None")
    sigma_old = _as_points(sigma_old, "sigma_old")
    n = sigma_old.shape[0]
    deps = _as_points(deps, "deps", n)
    mu = _per_point(mu, "mu", n)
    beta = _per_point(beta, "beta", n)
    K = _per_point(K, "K", n)
    G = _per_point(G, "G", n)
    c = _per_point(c, "c", n)
    _check_parameters(mu, beta, K, G, c)

    sigma_tr = elastic_trial(sigma_old, deps, K, G)
    p_tr = mean_stress(sigma_tr)
    unit, s_norm = _unit_deviator(sigma_tr)
    q_tr = _SQRT3_2 * s_norm
    f_tr = q_tr + mu * p_tr - c

    A = 1.0 / (3.0 * G + K * mu * beta)
    plastic = f_tr > 0.0
    apex = plastic & (3.0 * G * (mu * p_tr - c) > K * mu * beta * q_tr)
    cone = plastic & ~apex
    branch = np.zeros(n, dtype=np.int8)
    branch[cone] = Branch.CONE
    branch[apex] = Branch.APEX

    # Cone return, evaluated everywhere and selected below (division guarded where q^tr = 0).
    dlam_cone = np.where(cone, f_tr * A, 0.0)
    q_tr_safe = np.where(q_tr > 0.0, q_tr, 1.0)
    ratio = np.where(cone, 3.0 * G * dlam_cone / q_tr_safe, 0.0)  # r = 3GΔλ/q^tr
    s_tr = deviator(sigma_tr)
    sigma_cone = (1.0 - ratio)[:, None] * s_tr + (p_tr - K * beta * dlam_cone)[:, None] * IDENTITY_MANDEL

    mu_safe = np.where(mu > 0.0, mu, 1.0)
    p_apex = c / mu_safe

    stress = sigma_tr.copy()
    stress[cone] = sigma_cone[cone]
    stress[apex] = p_apex[apex, None] * IDENTITY_MANDEL

    dlambda = np.where(apex, q_tr / (3.0 * G), dlam_cone)
    deps_p = np.zeros((n, 6))
    deps_p[cone] = dlam_cone[cone, None] * (
        _SQRT3_2 * unit[cone] + (beta[cone] / 3.0)[:, None] * IDENTITY_MANDEL
    )
    # Apex: Δε^p = Δε − (D^e)^-1 (σ − σ_old) = (D^e)^-1 (σ^tr − σ).
    deps_p[apex] = s_tr[apex] / (2.0 * G[apex, None]) + (
        (p_tr[apex] - p_apex[apex]) / (3.0 * K[apex])
    )[:, None] * IDENTITY_MANDEL

    if logger.isEnabledFor(logging.DEBUG):
        logger.debug(
            "return map: %d points, %d elastic, %d cone, %d apex",
            n, n - int(plastic.sum()), int(cone.sum()), int(apex.sum()),
        )

    if tangent is None:
        return ReturnMapResult(stress, dlambda, branch, deps_p, None)

    a = 2.0 * G
    b = np.zeros(n)
    c_nd = np.where(cone, -_SQRT6 * G * K * A * mu, 0.0)
    c_dn = np.where(cone, -_SQRT6 * G * K * A * beta, 0.0)
    d = np.where(cone, K * (1.0 - K * mu * beta * A), K)
    if tangent == "consistent":
        a = np.where(cone, 2.0 * G * (1.0 - ratio), a)
        b = np.where(cone, 6.0 * G**2 * (dlam_cone / q_tr_safe - A), b)
    else:
        b = np.where(cone, -6.0 * G**2 * A, b)
    a = np.where(apex, apex_regularisation * 2.0 * G, a)
    d = np.where(apex, apex_regularisation * K, d)
    direction = np.where(cone[:, None], unit, 0.0)
    return ReturnMapResult(
        stress, dlambda, branch, deps_p, CompactTangent(a, b, c_nd, c_dn, d, direction, tangent)
    )


def _check_parameters(mu, beta, K, G, c) -> None:
    def bad(name, mask, what):
        if np.any(mask):
            idx = np.flatnonzero(mask)
            raise ValueError(
                f"{name}: expected {what}, found {idx.size} point(s) violating it "
                f"(first at index {idx[0]})"
            )

    bad("K", ~(K > 0.0), "K > 0 Pa")
    bad("G", ~(G > 0.0), "G > 0 Pa")
    bad("mu", ~(mu >= 0.0), "mu >= 0")
    bad("c", ~(c >= 0.0), "c >= 0 Pa")
    bad("beta", ~np.isfinite(beta), "finite beta")
    bad("beta", ~(3.0 * G + K * mu * beta > 0.0), "3G + K mu beta > 0 (beta too contractive)")


def compact_tangent_action(T, e):
    """UFL ``D e`` for the packed compact tangent ``T`` = (a, b, c_nd, c_dn, d, n0..n5) and a
    UFL Mandel strain ``e``: ``D = a I_dev + b n⊗n + c_nd n⊗δ + c_dn δ⊗n + d δ⊗δ``."""
    import ufl

    delta = ufl.as_vector([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    n = ufl.as_vector([T[5 + i] for i in range(6)])
    tr = e[0] + e[1] + e[2]
    ne = ufl.dot(n, e)
    return T[0] * (e - tr / 3.0 * delta) + (T[1] * ne + T[2] * tr) * n + (T[3] * ne + T[4] * tr) * delta


class DruckerPrager(MaterialLaw):
    """The nonassociative Drucker–Prager law with frozen PIVs μ, β, as a material law.

    Per point it reads ``mu`` and ``beta`` from the provider, keeps the plastic strain as its
    state and stores the compact tangent (:class:`CompactTangent`, 11 scalars). ``bulk`` K and
    ``shear`` G in Pa; ``tangent`` is ``"consistent"`` or ``"continuum"`` (:func:`return_map`).
    The update does not change its arguments.
    """

    name = "drucker-prager"
    state_variables = {"plastic_strain": (6,)}
    tangent_shape = (TANGENT_SIZE,)
    params = ("mu", "beta")
    output_fields = ("mu", "beta")

    def __init__(self, bulk: float, shear: float, tangent: str = "consistent"):
        if tangent not in TANGENTS:
            raise ValueError(f"unknown tangent {tangent!r}; expected one of {TANGENTS}")
        self.bulk, self.shear, self.tangent = float(bulk), float(shear), tangent

    @classmethod
    def from_settings(cls, material, options) -> "DruckerPrager":
        """The law of a :class:`~granular_ms.settings.Material` and
        :class:`~granular_ms.settings.SolverOptions` (its ``tangent``)."""
        return cls(material.bulk_modulus, material.shear_modulus, options.tangent)

    def update(self, state, deps, params):
        r = return_map(state["stress"], deps, params["mu"], params["beta"], self.bulk, self.shear,
                       tangent=self.tangent)
        return r.stress, r.tangent.packed(), {"plastic_strain": state["plastic_strain"] + r.plastic_strain_increment}

    def tangent_action(self, tangent, strain):
        return compact_tangent_action(tangent, strain)

    def problem(self, params, label, stage):
        return piv_problem(label, params["mu"], params["beta"], stage, self.shear, self.bulk)

    def describe(self) -> dict:
        return {"name": self.name, "tangent": self.tangent}


__all__ = [
    "APEX_REGULARISATION",
    "Branch",
    "CompactTangent",
    "DruckerPrager",
    "ReturnMapResult",
    "TANGENTS",
    "TANGENT_SIZE",
    "compact_tangent_action",
    "elastic_stiffness",
    "elastic_trial",
    "limit_deviator_triaxial",
    "return_map",
    "yield_function",
    "yield_gradient",
]
