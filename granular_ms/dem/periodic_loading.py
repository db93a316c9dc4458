"""Loadings of the periodic grain cell: a random packing, isotropic compression to a mean
stress, and the deviatoric strain increment at servo-held mean stress.

Sign convention: tension positive (p < 0 in compression), SI units; ``p = tr σ / 3``,
``q = sqrt(3/2) |dev σ|``, ``μ = −q/p``, ``ε_v = tr ε`` (> 0 dilation),
``ε_s = sqrt(2/3) |dev ε|``, ``β = Δε_v / Δε_s`` (> 0 dilative), as :mod:`granular_ms.tensors`.

**Packing** (:func:`random_cell`): ``n`` spheres with diameters from a
:class:`~granular_ms.dem.packing.RadiusDistribution` (the triaxial's, seeded), placed one by one
at random, overlap-free (nearest image), in a cubic cell of initial solid fraction
``solid_fraction``.

**Isotropic compression** (:func:`compress_isotropically`): ``L`` symmetric, each component
from the servo of the stress component against ``p* δ`` (mode ``SERVO_AXES`` of
:mod:`granular_ms.dem.periodic_kernels`: the cell's shape adapts so that the stress is
isotropic, not only its mean), the rates capped by the strain rate of inertial number
``compaction_inertial_number``, with the particle friction lowered to ``compaction_friction``
(0 gives a dense packing, ``μ_p`` a loose one) and Cundall damping ``compaction_damping``,
until the equilibrium criteria below hold with every ``|σ_ab / p* − δ_ab| ≤ p_tolerance``;
then friction back to ``μ_p`` and the criteria once more.

**Deviatoric increment** (:func:`deviatoric_increment`): the deviatoric strain increment ``Δe``
(3×3, symmetric, traceless) is imposed as ``dev L = Δe / (N Δt)`` over ``N`` steps, ``N`` such
that ``ε̇_s = sqrt(2/3)|dev L|`` has the inertial number ``inertial_number`` at the target mean
stress; meanwhile ``tr L`` is servo-controlled to hold the contact mean stress at ``p_target``,
so the grains decide the volume change. Then ``dev L = 0`` and the servo holds on until the
cell is in **quasi-static equilibrium**: ``|p / p* − 1| ≤ p_tolerance`` and unbalanced-force
ratio ``≤ unbalanced_tolerance`` (mean resultant force per particle over mean contact force),
checked every ``block_steps``; not reached in ``max_relax_steps`` is a
:class:`~granular_ms.errors.ComputationError` (the caller may roll the cell back). The increment
reports the inertial number of the drive (largest over the blocks, ``I = ε̇ d50 sqrt(ρ/|p|)``
with ``ε̇`` the largest principal rate of ``sym L``), refused above ``max_inertial_number``.

The strain of the increment is ``Δε = Δe + (Δε_v / 3) δ`` with ``Δε_v = ln(V₁/V₀)``: the time
integral of ``sym L``, which for this coaxial, piecewise-constant ``L`` is the logarithmic strain
(the Hencky strain ``½ ln(F Fᵀ)`` of ``F = h₁ h₀⁻¹`` is reported too). The answer of the
increment is ``μ = −q/p`` of the end state and ``β = Δε_v / Δε_s``, ``Δε_s = sqrt(2/3)|Δe|``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from granular_ms import tensors
from granular_ms.dem import periodic_kernels as PK
from granular_ms.dem.engine import stable_time_step
from granular_ms.dem.packing import RadiusDistribution
from granular_ms.dem.params import ContactParameters
from granular_ms.dem.periodic import PeriodicCell
from granular_ms.errors import ComputationError


@dataclass(frozen=True)
class CellSettings:
    """How the cell is loaded (SI units; the tolerances are the equilibrium criteria).

    ``inertial_number``: of the deviatoric drive; ``max_inertial_number``: the drive is refused
    above it; ``local_damping``: Cundall's coefficient while shearing; ``servo_gain``,
    ``servo_integral_steps``: the pressure servo; ``rate_factor``: its largest ``|ε̇_v|`` as a
    multiple of the drive's ``ε̇_s``; ``p_tolerance``, ``unbalanced_tolerance``: quasi-static
    equilibrium; ``block_steps``: steps between two checks; ``max_relax_steps``: limit of the
    relaxation; ``compaction_*``: the isotropic compression; ``d50``: the diameter of the
    inertial number (default: the mean diameter).
    """

    inertial_number: float = 1e-3
    max_inertial_number: float = 1e-2
    local_damping: float = 0.1
    servo_gain: float = 0.05
    servo_integral_steps: float = 200.0
    rate_factor: float = 5.0
    p_tolerance: float = 0.01
    unbalanced_tolerance: float = 0.01
    block_steps: int = 200
    max_relax_steps: int = 200_000
    compaction_inertial_number: float = 0.02
    compaction_friction: float = 0.0
    compaction_damping: float = 0.7
    max_compaction_steps: int = 1_000_000
    d50: float | None = None

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            if isinstance(v, bool) or not math.isfinite(v) or v < 0:
                raise ValueError(f"CellSettings.{f.name} must be a finite number >= 0, found {v!r}")
        for name in ("inertial_number", "max_inertial_number", "p_tolerance", "unbalanced_tolerance",
                     "compaction_inertial_number", "servo_gain", "rate_factor"):
            if not getattr(self, name) > 0:
                raise ValueError(f"CellSettings.{name} must be > 0")
        if not self.local_damping < 1 or not self.compaction_damping < 1 or not self.servo_gain <= 1:
            raise ValueError("CellSettings: damping coefficients must be < 1 and servo_gain <= 1")
        if self.block_steps < 1:
            raise ValueError("CellSettings.block_steps must be >= 1")

    def diameter(self, cell: PeriodicCell) -> float:
        return 2.0 * float(cell.radius.mean()) if self.d50 is None else float(self.d50)

    def strain_rate(self, cell: PeriodicCell, p: float, inertial: float | None = None) -> float:
        """Strain rate (1/s) of inertial number ``inertial`` at mean stress ``p`` (Pa)."""
        i = self.inertial_number if inertial is None else inertial
        return i * math.sqrt(abs(p) / cell.density) / self.diameter(cell)


def random_cell(n: int, contact: ContactParameters, distribution: RadiusDistribution | None = None,
                seed: int = 0, solid_fraction: float = 0.3, density: float = 2650.0,
                dt_factor: float = 0.1, max_tries: int = 10_000) -> PeriodicCell:
    """``n`` spheres at random, overlap-free, in a cubic periodic cell of the given solid fraction.

    Diameters from ``distribution`` (default: the triaxial's uniform one, d50 = 1 mm); the time
    step is ``dt_factor sqrt(m_min / k)`` (:func:`~granular_ms.dem.engine.stable_time_step`).
    Deterministic for a seed.
    """
    if n < 2:
        raise ValueError(f"a periodic cell needs at least 2 particles, found n={n}")
    if not 0 < solid_fraction <= 0.35:
        raise ValueError(f"initial solid fraction must be in (0, 0.35] (random sequential "
                         f"addition), found {solid_fraction}")
    dist = distribution or RadiusDistribution()
    rng = np.random.default_rng(seed)
    radii = 0.5 * dist.sample_diameters(n, rng)
    side = (np.sum(4.0 / 3.0 * np.pi * radii**3) / solid_fraction) ** (1.0 / 3.0)
    x = np.zeros((n, 3))
    placed = np.zeros(n, bool)
    for k in np.argsort(-radii, kind="stable"):  # largest first
        for _ in range(max_tries):
            c = rng.uniform(0.0, side, 3)
            d = x[placed] - c
            d -= side * np.round(d / side)
            if np.all(np.linalg.norm(d, axis=1) >= radii[placed] + radii[k]):
                break
        else:
            raise ComputationError(f"random_cell: could not place sphere {k} in {max_tries} tries")
        x[k] = c
        placed[k] = True
    dt = stable_time_step(radii, density, contact, dt_factor)
    return PeriodicCell(np.eye(3) * side, x, radii, contact, density, dt)


def _equilibrium(cell: PeriodicCell, p_target: float, s: CellSettings) -> tuple[bool, float, float]:
    if cell.servo[PK.S_ON] == PK.SERVO_AXES:  # every normal stress
        err = float(np.abs(cell.stress() / p_target - np.eye(3)).max())
    else:
        err = abs(cell.mean_stress() / p_target - 1.0)
    ufr = cell.unbalanced_force_ratio()
    return err <= s.p_tolerance and ufr <= s.unbalanced_tolerance, err, ufr


def _relax(cell: PeriodicCell, p_target: float, s: CellSettings, limit: int, what: str) -> int:
    """Blocks until the equilibrium criteria hold; returns the steps taken."""
    steps = 0
    while True:
        ok, err, ufr = _equilibrium(cell, p_target, s)
        if ok:
            return steps
        if steps >= limit:
            raise ComputationError(
                f"periodic cell, {what}: no quasi-static equilibrium after {steps} steps "
                f"(|p/p* - 1| = {err:.3g}, limit {s.p_tolerance:g}; unbalanced force {ufr:.3g}, "
                f"limit {s.unbalanced_tolerance:g})")
        cell.run(s.block_steps)
        steps += s.block_steps


def compress_isotropically(cell: PeriodicCell, p_target: float,
                           settings: CellSettings = CellSettings()) -> dict:
    """Compress ``cell`` isotropically to the mean stress ``p_target`` (Pa, < 0) in quasi-static
    equilibrium (see the module docstring); returns a record of the state reached."""
    s = settings
    mu = cell.contact.mu
    damping = cell.contact.local_damping
    rate = s.strain_rate(cell, p_target, s.compaction_inertial_number)
    cell.set_contact(cell.contact.replace(mu=s.compaction_friction, local_damping=s.compaction_damping))
    cell.set_pressure_servo(p_target, None, s.servo_gain, s.servo_integral_steps, rate, axes=True)
    steps = _relax(cell, p_target, s, s.max_compaction_steps, "isotropic compression")
    cell.set_contact(cell.contact.replace(mu=mu))
    steps += _relax(cell, p_target, s, s.max_compaction_steps, "isotropic compression, friction on")
    cell.set_contact(cell.contact.replace(local_damping=damping))
    sig = cell.stress()
    p, q = tensors.stress_invariants(sig)
    return {"p": float(p), "q": float(q), "stress": sig.tolist(), "steps": steps,
            "solid_fraction": cell.solid_fraction(), "coordination": cell.coordination_number(),
            "unbalanced": cell.unbalanced_force_ratio(), "compaction_friction": s.compaction_friction}


def _check_deviator(d_eps) -> np.ndarray:
    e = np.asarray(d_eps, float)
    if e.shape != (3, 3) or not np.all(np.isfinite(e)):
        raise ValueError(f"the deviatoric strain increment must be a finite (3, 3) array, found {e!r}")
    scale = max(np.abs(e).max(), 1e-300)
    if np.abs(e - e.T).max() > 1e-12 * scale or abs(np.trace(e)) > 1e-12 * scale:
        raise ValueError("the deviatoric strain increment must be symmetric and traceless")
    return 0.5 * (e + e.T) - np.trace(e) / 3.0 * np.eye(3)


def hencky(F: np.ndarray) -> np.ndarray:
    """Logarithmic strain ``½ ln(F Fᵀ)`` (3, 3)."""
    w, v = np.linalg.eigh(F @ F.T)
    return (v * (0.5 * np.log(w))) @ v.T


def deviatoric_increment(cell: PeriodicCell, d_eps_dev, p_target: float,
                         settings: CellSettings = CellSettings()) -> dict:
    """Impose the deviatoric strain increment ``d_eps_dev`` at servo-held mean stress
    ``p_target`` (Pa, < 0) and relax to quasi-static equilibrium (module docstring).

    Returns ``mu`` (= −q/p at the end), ``beta`` (Δε_v/Δε_s), ``d_eps`` (3, 3), ``d_eps_v``,
    ``d_eps_s``, ``hencky`` (3, 3), ``stress`` (3, 3) Pa, ``p``, ``q``, the drive's
    ``inertial_number`` and ``p_range`` (least and largest contact p over its steps, Pa), the
    final ``unbalanced`` force ratio, ``drive_steps``, ``relax_steps``, ``solid_fraction``,
    ``coordination``.
    """
    s = settings
    e = _check_deviator(d_eps_dev)
    d_eps_s = float(tensors.deviatoric_strain(e))
    if not d_eps_s > 0:
        raise ValueError("the deviatoric strain increment is zero")
    if not p_target < 0:
        raise ValueError(f"the target mean stress must be < 0 (compression), found {p_target!r}")
    rate = s.strain_rate(cell, p_target)
    nsteps = max(1, int(math.ceil(d_eps_s / (rate * cell.dt))))
    l_dev = e / (nsteps * cell.dt)
    h0 = cell.h.copy()
    v0 = cell.volume
    cell.set_contact(cell.contact.replace(local_damping=s.local_damping))
    cell.set_pressure_servo(p_target, l_dev, s.servo_gain, s.servo_integral_steps,
                            s.rate_factor * rate, reset=False)
    dev_rate = float(np.abs(np.linalg.eigvalsh(l_dev)).max())
    d = s.diameter(cell)
    inertial = 0.0
    p_lo, p_hi = np.inf, -np.inf
    done = 0
    while done < nsteps:
        k = min(s.block_steps, nsteps - done)
        cell.run(k)
        done += k
        p_lo = min(p_lo, cell.stats[PK.T_PMIN])
        p_hi = max(p_hi, cell.stats[PK.T_PMAX])
        p_end = min(cell.stats[PK.T_PMAX], -1e-300)
        inertial = max(inertial, (dev_rate + cell.stats[PK.T_RATEMAX] / 3.0) * d
                       * math.sqrt(cell.density / -p_end))
    if inertial > s.max_inertial_number:
        raise ComputationError(f"periodic cell: the deviatoric drive reached an inertial number of "
                               f"{inertial:.3g}, above the limit {s.max_inertial_number:g}; lower "
                               "inertial_number")
    cell.set_pressure_servo(p_target, None, s.servo_gain, s.servo_integral_steps,
                            s.rate_factor * rate, reset=False)
    relax = _relax(cell, p_target, s, s.max_relax_steps, "end of a deviatoric increment")
    d_eps_v = float(math.log(cell.volume / v0))
    d_eps = e + d_eps_v / 3.0 * np.eye(3)
    sig = cell.stress()
    p, q = tensors.stress_invariants(sig)
    return {
        "mu": float(-q / p), "beta": d_eps_v / d_eps_s, "d_eps": d_eps, "d_eps_v": d_eps_v,
        "d_eps_s": d_eps_s, "hencky": hencky(cell.h @ np.linalg.inv(h0)), "stress": sig,
        "p": float(p), "q": float(q), "inertial_number": inertial, "p_range": (float(p_lo), float(p_hi)),
        "unbalanced": cell.unbalanced_force_ratio(), "drive_steps": nsteps, "relax_steps": relax,
        "solid_fraction": cell.solid_fraction(), "coordination": cell.coordination_number(),
    }


__all__ = ["CellSettings", "compress_isotropically", "deviatoric_increment", "hencky", "random_cell"]
