"""Plasticity on one slip plane of fixed orientation, and the band law built on it (pure numpy).

A shear band in sand deforms as a slip zone of fixed orientation; the DIC measures that
orientation (the band's mid-plane, :func:`granular_ms.dic.band.fit_plane`). At a point of the
band with unit normal n the law is isotropic elasticity (K, G) plus single-plane plasticity,
**tension positive**::

    t = σ n,   σ_n = n·t,   τ = t − σ_n n                  (traction, normal and shear part)
    f = |τ| + μ_p σ_n ≤ 0                                    (yield)
    Δε^p = Δλ (sym(s ⊗ n) + δ n ⊗ n),   s = τ / |τ|          (nonassociated flow)

**Dilation ratio.** With s ⊥ n, sym(s⊗n) is a deviator of norm 1/√2 and orthogonal to
dev(n⊗n) (of norm √(2/3)), so Δε_v^p = δ Δλ and Δε_s^p = √(2/3) ‖dev Δε^p‖ =
Δλ √(1/3 + 4δ²/9). Their ratio is the PIV β when

    δ(β) = β / √(3 (1 − 4β²/9))      (|β| < 3/2;  δ ≈ β/√3 for small β).

**Plane friction from μ.** The PIVs stay μ and β. A slab of this law sheared between rigid
blocks has the plastic strain of docs/dic-calibration.md §7 (a jump sym(j⊗n), no in-plane
part), and it should flow at the same traction as the Drucker–Prager slab of μ, β there. For
Drucker–Prager with that strain the flow rule fixes the in-plane deviators, s_mm = s_yy =
−2qβ/9, s_my = 0, hence s_nn = 4qβ/9, and with the shear traction τ = s_nm:
q² = (3/2)(24q²β²/81 + 2τ²), i.e. q = √3 |τ| / √(1 − 4β²/9); on the cone q + μ p = 0 with
p = σ_nn − s_nn = σ_nn − 4qβ/9, so q (1/μ − 4β/9) = −σ_nn and

    |τ| / (−σ_nn) = √(1 − 4β²/9) / (√3 (1/μ − 4β/9)) =: μ_p(μ, β)      (μ/√3 at β = 0).

With that μ_p, a plane of dip α under the homogeneous outer state (σ_nn = −σ_c − q cos²α,
|τ| = q sin α cos α) slips at q_slab of :mod:`granular_ms.dic.slab` exactly.

**Return map** (closed form, μ_p and δ frozen over the step). With the elastic trial σ^tr, its
traction t^tr, M = K + 4G/3 and H = G + μ_p δ M > 0, the stress change −Δλ D^e(sym(s⊗n) + δ n⊗n)
changes the traction by −Δλ (G s + δ M n): the shear traction returns radially, as
Drucker–Prager's deviator does,

    Δλ = f^tr / H,   τ = (1 − GΔλ/|τ^tr|) τ^tr,   σ_n = σ_n^tr − δ M Δλ,

valid while |τ| ≥ 0, that is unless G σ_n^tr > δ M |τ^tr| (decided a priori, like
Drucker–Prager's apex). There (the **apex**: the plane opens, or the return would
overshoot its shear) the plane becomes traction free: Δε^p = sym(j⊗n) with j = τ^tr/G + (σ_n^tr/M) n,
which cancels t^tr, the stress in the plane staying elastic.

**Viscous regularisation** (``viscosity`` η ≥ 0, Pa). A slab of points that all slip at a
frozen μ_p leaves the share of the slip across its thickness free: the tangent is singular
along g(x·n)(s + δn) wherever the mesh can hold such a field (exactly so when the band's faces
are element faces). An overstress ηΔλ over the step, f − ηΔλ = 0 at the end of it (Perzyna's
law with the load step as its time), makes that share determinate: Δλ = f^tr/(H + η). The
stress then keeps the share η/(H + η) of its excess over the rate-independent return
(Duvaut–Lions' form of the same law), and so does an opening point's, whose plane would
otherwise open at no cost. η = 0 is the rate-independent law.

**Tangent** (``D[k, i, j] = ∂σ_i/∂ε_j``, Mandel): on the cone the consistent tangent

    D = D^e − (D^e r)(D^e a)ᵀ / (H + η) − (4G² Δλ / |τ^tr|) W Wᵀ,

with r = sym(s⊗n) + δ n⊗n (flow), a = sym(s⊗n) + μ_p n⊗n (yield gradient) and
W = sym(w⊗n), w = n × s (the turn of s within the plane); at the apex the exact
D^e − 4G Σ_v sym(v⊗n) sym(v⊗n)ᵀ − (D^e n⊗n)(D^e n⊗n)ᵀ / M (v the two in-plane unit vectors;
zero traction whatever the strain) plus ``apex_regularisation`` D^e.

:class:`BandSlip` is the law of the whole specimen: Drucker–Prager
(:mod:`granular_ms.continuum.drucker_prager`) at ordinary points, the plane law at the points
of a band (a per-point mask from the coordinates, one normal) once it is switched on.
"""

from __future__ import annotations

import logging

import numpy as np

from granular_ms.continuum.drucker_prager import APEX_REGULARISATION, TANGENTS, elastic_stiffness
from granular_ms.continuum.drucker_prager import return_map as dp_return_map
from granular_ms.continuum.law import MaterialLaw
from granular_ms.providers.base import piv_problem
from granular_ms.tensors import IDENTITY_MANDEL, SQRT2, from_mandel

logger = logging.getLogger(__name__)

#: Branch codes of :func:`return_map`.
ELASTIC, SLIP, APEX = 0, 1, 2

_SQRT3 = np.sqrt(3.0)
#: Fixed-point passes of a hardening band's friction per step (:class:`BandSlip`): each halves
#: the distance to the end-of-step friction, 5 leave 1/32 of the first prediction's error.
HARDENING_PASSES = 5


def slip_friction(mu, beta):
    """Plane friction μ_p = √(1 − 4β²/9) / (√3 (1/μ − 4β/9)) of the PIVs μ, β (module docstring);
    requires |β| < 3/2 and 4μβ/9 < 1. Scalars or arrays."""
    mu = np.asarray(mu, float)
    beta = np.asarray(beta, float)
    return mu * np.sqrt(1.0 - 4.0 * beta**2 / 9.0) / (_SQRT3 * (1.0 - 4.0 * mu * beta / 9.0))


def dilation_ratio(beta):
    """δ(β) = β / √(3 (1 − 4β²/9)): the flow sym(s⊗n) + δ n⊗n has Δε_v/Δε_s = β (|β| < 3/2)."""
    beta = np.asarray(beta, float)
    return beta / np.sqrt(3.0 * (1.0 - 4.0 * beta**2 / 9.0))


def sym_dyad(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Mandel vectors ``(n, 6)`` of sym(a ⊗ b) for vectors ``(n, 3)``."""
    h = SQRT2 / 2.0
    return np.column_stack([
        a[:, 0] * b[:, 0], a[:, 1] * b[:, 1], a[:, 2] * b[:, 2],
        h * (a[:, 1] * b[:, 2] + a[:, 2] * b[:, 1]),
        h * (a[:, 0] * b[:, 2] + a[:, 2] * b[:, 0]),
        h * (a[:, 0] * b[:, 1] + a[:, 1] * b[:, 0])])


def _elastic(K, G, x):
    """D^e x = 2G dev x + K tr x δ for Mandel ``x`` ``(n, 6)``."""
    tr = x[:, :3].sum(axis=1)
    return 2.0 * G[:, None] * (x - (tr / 3.0)[:, None] * IDENTITY_MANDEL) + (K * tr)[:, None] * IDENTITY_MANDEL


def _in_plane_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors ``(n, 3)`` spanning the plane of unit normals ``n``."""
    a = np.where((np.abs(n[:, 0]) < 0.9)[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    t1 = a - np.einsum("ki,ki->k", a, n)[:, None] * n
    t1 /= np.linalg.norm(t1, axis=1)[:, None]
    return t1, np.cross(n, t1)


def plane_traction(sigma: np.ndarray, normals: np.ndarray):
    """``(σ_n, τ, |τ|)`` of the stresses ``(n, 6)`` (Mandel, Pa) on planes of unit ``normals``
    ``(n, 3)``: t = σ n, σ_n = n·t, τ = t − σ_n n."""
    t = np.einsum("kij,kj->ki", from_mandel(sigma), normals)
    sn = np.einsum("ki,ki->k", t, normals)
    tau = t - sn[:, None] * normals
    return sn, tau, np.linalg.norm(tau, axis=1)


def return_map(sigma_old, deps, normal, mu_p, delta, K, G, tangent: bool = True,
               apex_regularisation: float = APEX_REGULARISATION, viscosity=0.0):
    """Stress update of the plane law at n points (module docstring).

    Args:
        sigma_old, deps: committed stress and strain increment, ``(n, 6)`` Mandel (Pa).
        normal: unit normals of the planes, ``(3,)`` or ``(n, 3)``.
        mu_p: plane friction ≥ 0, delta: dilation ratio; scalars or ``(n,)``; G + μ_p δ M > 0.
        K, G: moduli, Pa, scalars or ``(n,)``.
        tangent: also return the consistent tangent ``(n, 6, 6)``.
        viscosity: overstress modulus η ≥ 0 of the viscous regularisation, Pa, scalar or ``(n,)``.

    Returns:
        ``(stress, dlambda, branch, plastic_strain_increment, tangent or None)``.
    """
    sigma_old = np.asarray(sigma_old, float)
    n_pts = sigma_old.shape[0]
    deps = np.asarray(deps, float)
    nrm = np.broadcast_to(np.asarray(normal, float), (n_pts, 3))
    nrm = nrm / np.linalg.norm(nrm, axis=1)[:, None]
    mu_p, delta, K, G, eta = (np.broadcast_to(np.asarray(x, float), (n_pts,))
                              for x in (mu_p, delta, K, G, viscosity))
    M = K + 4.0 * G / 3.0
    H = G + mu_p * delta * M
    if np.any(H <= 0.0):
        raise ValueError("plane slip: G + mu_p delta (K + 4G/3) must be > 0 (dilation ratio too contractive)")
    if np.any(eta < 0.0):
        raise ValueError("plane slip: the viscosity must be >= 0")

    sigma_tr = sigma_old + _elastic(K, G, deps)
    sn, tau, tau_norm = plane_traction(sigma_tr, nrm)
    f = tau_norm + mu_p * sn
    plastic = f > 0.0
    apex = plastic & (G * sn > delta * M * tau_norm)
    slip = plastic & ~apex
    branch = np.zeros(n_pts, dtype=np.int8)
    branch[slip], branch[apex] = SLIP, APEX
    if logger.isEnabledFor(logging.DEBUG):
        logger.debug("plane slip: %d points, %d elastic, %d slip, %d apex", n_pts,
                     n_pts - int(plastic.sum()), int(slip.sum()), int(apex.sum()))

    safe = np.where(tau_norm > 0.0, tau_norm, 1.0)
    s = np.where((tau_norm > 0.0)[:, None], tau / safe[:, None], 0.0)
    S = sym_dyad(s, nrm)
    N = sym_dyad(nrm, nrm)
    dlam = np.where(slip, f / (H + eta), 0.0)
    r = S + delta[:, None] * N
    deps_p = dlam[:, None] * r
    # the viscous share of the return: the stress keeps η/(H + η) of its trial excess
    keep = eta / (H + eta)
    jump = (1.0 - keep)[:, None] * (tau / G[:, None] + (sn / M)[:, None] * nrm)
    deps_p = np.where(apex[:, None], sym_dyad(jump, nrm), deps_p)
    stress = sigma_tr - _elastic(K, G, deps_p)
    if not tangent:
        return stress, dlam, branch, deps_p, None

    De = elastic_stiffness(K, G)
    D = De.copy()
    if slip.any():
        k = slip
        w = np.cross(nrm[k], s[k])
        W = sym_dyad(w, nrm[k])
        Dr = _elastic(K[k], G[k], r[k])
        Da = _elastic(K[k], G[k], S[k] + mu_p[k, None] * N[k])
        turn = 4.0 * G[k] ** 2 * dlam[k] / safe[k]
        D[k] = (De[k] - np.einsum("ki,kj->kij", Dr, Da) / (H[k] + eta[k])[:, None, None]
                - turn[:, None, None] * np.einsum("ki,kj->kij", W, W))
    if apex.any():
        k = apex
        t1, t2 = _in_plane_basis(nrm[k])
        V1, V2 = sym_dyad(t1, nrm[k]), sym_dyad(t2, nrm[k])
        DN = _elastic(K[k], G[k], N[k])
        free = ((1.0 + apex_regularisation) * De[k]
                - 4.0 * G[k, None, None] * (np.einsum("ki,kj->kij", V1, V1) + np.einsum("ki,kj->kij", V2, V2))
                - np.einsum("ki,kj->kij", DN, DN) / M[k, None, None])
        D[k] = (1.0 - keep[k, None, None]) * free + keep[k, None, None] * De[k]
    return stress, dlam, branch, deps_p, D


def slip_problem(label: str, mu, beta, stage: int, shear: float, bulk: float) -> str | None:
    """What keeps the plane law from taking the PIVs ``mu``, ``beta`` of its points, or None."""
    mu, beta = np.asarray(mu, float), np.asarray(beta, float)
    bad = ~((np.abs(beta) < 1.5) & (4.0 * mu * beta / 9.0 < 1.0))
    if not bad.any():
        h = shear + slip_friction(mu, beta) * dilation_ratio(beta) * (bulk + 4.0 * shear / 3.0)
        bad = ~(h > 0.0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        return (f"{label} answered mu = {mu[i]:.6g}, beta = {beta[i]:.6g} at a band point at load step "
                f"{stage}: the slip plane needs |beta| < 1.5, 4 mu beta / 9 < 1 and G + mu_p delta "
                "(K + 4G/3) > 0")
    return None


class BandSlip(MaterialLaw):
    """Drucker–Prager at ordinary points, the slip plane of normal ``normal`` at band points.

    ``band_of(points) -> (n,) bool`` picks the band points from their coordinates (``(n, 3)``,
    m); the solver hands them to :meth:`bind` before the first step. While ``active`` is false
    (before the band forms) every point is Drucker–Prager. Both take the provider's μ and β;
    the plane maps them to μ_p and δ (:func:`slip_friction`, :func:`dilation_ratio`). The
    tangent is the full Mandel matrix; ``tangent`` is Drucker–Prager's kind (the plane's is
    always consistent); ``viscosity`` is the plane's overstress modulus η, Pa (:func:`return_map`).
    ``relax`` lists factors of η (decreasing, 0 for the rate-independent plane) that a converged
    step is solved again with (:meth:`relaxations`): η then only steers Newton to the band's
    slip, and the state kept has the overstress of the smallest factor that converges.

    ``friction`` (``(m,)`` for the ``m`` band points of this rank, or None), set between
    steps, replaces μ_p(μ, β) for the next step (the dilatancy δ stays δ(β)). With
    ``hardening`` too, a function of the band points' strain increment over the step (Mandel
    ``(m, 6)``) that returns their friction at its end (a band that hardens by its own γ,
    :mod:`granular_ms.dic.band_hardening`), each converged step is solved again after the
    relaxations, ``HARDENING_PASSES`` times, with ``friction`` moved halfway to that function's
    value at the last solve's increment: a fixed point, so that the step ends on the friction of
    its own end.

    With ``cone``, the band's points keep Drucker–Prager's cone of their μ, β beside the
    plane (:mod:`granular_ms.continuum.cone_plane`): the band then also flows diffusely, as the
    Drucker–Prager band does, and the plane gives it the slab's slip where the elements could
    not form it (on linear tetrahedra a dilatant Drucker–Prager band locks).
    """

    name = "band-slip"
    state_variables = {"plastic_strain": (6,)}
    params = ("mu", "beta")
    output_fields = ("mu", "beta")

    def __init__(self, bulk: float, shear: float, band_of, normal, tangent: str = "consistent",
                 active: bool = True, viscosity: float = 0.0, relax=(), cone: bool = False):
        if tangent not in TANGENTS:
            raise ValueError(f"unknown tangent {tangent!r}; expected one of {TANGENTS}")
        normal = np.asarray(normal, float)
        if normal.shape != (3,) or not np.linalg.norm(normal) > 0:
            raise ValueError(f"band slip: the normal must be a non-zero 3-vector, found {normal!r}")
        if not float(viscosity) >= 0.0:
            raise ValueError(f"band slip: the viscosity must be >= 0, found {viscosity!r}")
        self.bulk, self.shear, self.tangent = float(bulk), float(shear), tangent
        self.viscosity = float(viscosity)
        self.relax = tuple(float(f) for f in relax)
        if any(not 0.0 <= f < 1.0 for f in self.relax) or any(np.diff(self.relax) >= 0):
            raise ValueError(f"band slip: relax must be decreasing factors in [0, 1), found {relax!r}")
        self.cone = bool(cone)
        if self.cone:  # imported here: the two-surface return is built on this module's
            from granular_ms.continuum.cone_plane import return_map as cone_plane_return_map

            self._cone_plane = cone_plane_return_map
        self.band_of = band_of
        self.normal = normal / np.linalg.norm(normal)
        self.active = bool(active)
        self.mask: np.ndarray | None = None
        self.friction: np.ndarray | None = None
        self.hardening = None
        self._band_deps: np.ndarray | None = None  # the band points' increment at the last update

    def bind(self, points) -> None:
        self.mask = np.asarray(self.band_of(np.asarray(points, float)), bool)

    def _band(self, n: int) -> np.ndarray:
        if self.mask is None or self.mask.shape != (n,):
            raise ValueError(f"band slip: no band mask for {n} points (bind the law to the points first)")
        return self.mask if self.active else np.zeros(n, bool)

    def update(self, state, deps, params):
        sigma, mu, beta = state["stress"], params["mu"], params["beta"]
        n = sigma.shape[0]
        band = self._band(n)
        rest = ~band
        stress = np.empty((n, 6))
        D = np.empty((n, 6, 6))
        deps_p = np.empty((n, 6))
        if rest.any():
            r = dp_return_map(sigma[rest], deps[rest], mu[rest], beta[rest], self.bulk, self.shear,
                              tangent=self.tangent)
            stress[rest], D[rest], deps_p[rest] = r.stress, r.tangent.matrix(), r.plastic_strain_increment
        if band.any():
            b = beta[band]
            mu_p, delta = slip_friction(mu[band], b), dilation_ratio(b)
            if self.hardening is not None:  # for the passes after the step (relaxations)
                self._band_deps = deps[band].copy()
            if self.friction is not None:
                if self.friction.shape != b.shape:
                    raise ValueError(f"band slip: friction for {self.friction.shape[0]} band points, "
                                     f"found {b.shape[0]}")
                mu_p = self.friction
            if self.cone:
                s, dp, _, Db = self._cone_plane(
                    sigma[band], deps[band], self.normal, mu[band], b, mu_p, delta, self.bulk,
                    self.shear, viscosity=self.viscosity, cone_tangent=self.tangent)
            else:
                s, _, _, dp, Db = return_map(sigma[band], deps[band], self.normal, mu_p, delta,
                                             self.bulk, self.shear, viscosity=self.viscosity)
            stress[band], D[band], deps_p[band] = s, Db, dp
        return stress, D, {"plastic_strain": state["plastic_strain"] + deps_p}

    def relaxations(self):
        """The plane's viscosity times each factor of ``relax`` in turn, while the band slips
        (the law's own viscosity again once closed); then, with ``hardening``, the friction's
        fixed-point passes (class docstring)."""
        if not self.active:
            return
        own = self.viscosity
        try:
            if own > 0.0:
                for factor in self.relax:
                    self.viscosity = own * factor
                    yield f"viscosity {self.viscosity:.4g} Pa"
            if self.hardening is None or self.friction is None:
                return
            # a fixed number of passes: every rank solves each one (Newton is collective), whatever
            # its own points' change, and a rank may hold no band point
            m = self.friction.shape[0]
            for _ in range(HARDENING_PASSES):
                if self._band_deps is not None and self._band_deps.shape[0] == m and m:
                    target = np.asarray(self.hardening(self._band_deps), float)
                    self.friction = self.friction + 0.5 * (target - self.friction)
                yield "band friction moved halfway to its end-of-step value"
        finally:
            self.viscosity = own

    def problem(self, params, label, stage):
        mu, beta = np.asarray(params["mu"]), np.asarray(params["beta"])
        found = piv_problem(label, mu, beta, stage, self.shear, self.bulk)
        if found is None and self.active and self.mask is not None and self.mask.shape == mu.shape:
            found = slip_problem(label, mu[self.mask], beta[self.mask], stage, self.shear, self.bulk)
        return found

    def describe(self) -> dict:
        return {"name": self.name, "tangent": self.tangent, "normal": self.normal.tolist(),
                "viscosity": self.viscosity, "relax": list(self.relax), "cone": self.cone,
                "band_points": None if self.mask is None else int(self.mask.sum())}


__all__ = ["APEX", "BandSlip", "ELASTIC", "SLIP", "dilation_ratio", "plane_traction", "return_map",
           "slip_friction", "slip_problem", "sym_dyad"]
