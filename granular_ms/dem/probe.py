"""Elastic constants of a consolidated packing from small strain probes (the DEM practice).

The probes act on a **copy** of the engine, so the run they are taken from is unchanged. Each
probe is strain controlled by the six walls:

1. **Base state.** The copy's walls are stopped where they are (servo off) and the grains are
   let settle, so that the base and the probed states are equilibria of the same walls.
2. **Probe.** The walls move, at the strain rate of the shearing, by a diagonal strain
   increment ``Δε`` of amplitude ``a`` (``a`` = the largest |Δε_ii|), then stop, and the grains
   settle again (until the unbalanced-force ratio is below ``tolerance``).
   ``isotropic``: ``Δε = −a (1, 1, 1)``; ``deviatoric``: ``Δε = a (½, ½, −1)`` (axial
   compression at constant volume, z axial).
3. **Response.** ``Δσ`` is the change of the wall stress (the mean of the two walls normal to
   each axis, over the current wall area); ``Δε`` the change of the box strain
   ``L_a / L_a0 − 1``. The Love–Weber average stress of the contacts (walls included,
   :func:`granular_ms.micro.stress.average_stress`) is computed too, as a check: in equilibrium
   its normal components equal the wall stress.

K and G are the least-squares fits over the probes of one amplitude of the isotropic elastic
law ``Δp = K Δε_v`` and ``dev Δσ = 2G dev Δε`` (``Δp = tr Δσ / 3``, ``Δε_v = tr Δε``), exact
for any diagonal increments; E = 9KG/(3K + G), ν = (3K − 2G)/(2(3K + G)). Probing at two
amplitudes (``a`` and ``a/2`` by default) tells whether the response is linear: their moduli
must agree (``linearity`` is the largest relative difference).

Sign convention: tension positive, SI units (Pa), z axial.

Settling uses Cundall's local damping of the consolidation (a static end state does not depend
on a non-viscous damping that vanishes at rest, only the path to it does).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time

import numpy as np

from granular_ms import tensors
from granular_ms.dem.engine import Engine
from granular_ms.dem.walls import box_lengths
from granular_ms.errors import ComputationError

log = logging.getLogger(__name__)

#: Probe directions: unit diagonal strain increments (multiplied by the amplitude a > 0).
DIRECTIONS = {"isotropic": (-1.0, -1.0, -1.0), "deviatoric": (0.5, 0.5, -1.0)}


class ProbeError(ComputationError):
    """A probe did not settle, or its response is not elastic (the message says which)."""


@dataclasses.dataclass(frozen=True)
class ProbeSettings:
    """How the probes are done.

    ``amplitudes``: strain amplitudes a (> 0), the first one gives the moduli, the others check
    linearity; ``rate``: wall strain rate while loading (1/s); ``tolerance``: unbalanced-force
    ratio that counts as settled; ``max_settle_steps``: limit of each settling;
    ``block_steps``: steps between two checks of the settling; ``local_damping``: Cundall's
    coefficient while probing.
    """

    amplitudes: tuple = (1e-4, 5e-5)
    rate: float = 8.0
    tolerance: float = 1e-5
    max_settle_steps: int = 200_000
    block_steps: int = 200
    local_damping: float = 0.7

    def __post_init__(self):
        amps = tuple(float(a) for a in self.amplitudes)
        object.__setattr__(self, "amplitudes", amps)
        if not amps or any(not (0 < a < 0.01) for a in amps):
            raise ValueError(f"probe amplitudes must lie in (0, 0.01), found {amps}")
        if not self.rate > 0 or not self.tolerance > 0 or self.max_settle_steps < 1:
            raise ValueError("probe rate, tolerance and max_settle_steps must be > 0")


def _copy(engine: Engine) -> Engine:
    return Engine.from_state_dict(engine.state_dict())


def _freeze_walls(engine: Engine) -> None:
    engine.set_wall_velocity(range(6), 0.0)


def _settle(engine: Engine, s: ProbeSettings, what: str) -> int:
    """Run until the unbalanced-force ratio is below the tolerance; returns the steps taken."""
    steps = 0
    while engine.unbalanced_force_ratio() > s.tolerance:
        if steps >= s.max_settle_steps:
            raise ProbeError(f"elastic probe ({what}): the packing did not settle in {steps} "
                             f"steps (unbalanced force {engine.unbalanced_force_ratio():.3g} > "
                             f"{s.tolerance:g})")
        engine.run(s.block_steps)
        steps += s.block_steps
    return steps


def _state(engine: Engine) -> dict:
    """Wall stress, Love–Weber stress (3, 3) Pa and box lengths (3,) m of a settled state."""
    from granular_ms.dem.snapshots import engine_snapshot
    from granular_ms.micro.stress import average_stress

    return {"wall": engine.wall_stress(), "love_weber": average_stress(engine_snapshot(engine, 0)),
            "lengths": box_lengths(engine.box), "unbalanced": engine.unbalanced_force_ratio()}


def _strain_walls(engine: Engine, d_eps, s: ProbeSettings) -> int:
    """Move the walls by the diagonal strain ``d_eps`` at the probe rate, then stop them."""
    lengths = box_lengths(engine.box)
    d_eps = np.asarray(d_eps, float)
    steps = max(1, int(math.ceil(np.abs(d_eps).max() / (s.rate * engine.dt))))
    duration = steps * engine.dt
    # each wall moves by half the length change, the lower one the other way
    half = 0.5 * d_eps * lengths / duration
    engine.set_wall_velocity(range(6), np.repeat(half, 2) * np.tile([-1.0, 1.0], 3))
    engine.run(steps)
    _freeze_walls(engine)
    return steps


def _moduli(d_sig: np.ndarray, d_eps: np.ndarray) -> tuple[float, float]:
    """Least-squares K, G (Pa) of Δp = K Δε_v, dev Δσ = 2G dev Δε over a stack (m, 3, 3)."""
    ev = np.trace(d_eps, axis1=1, axis2=2)
    dp = np.trace(d_sig, axis1=1, axis2=2) / 3.0
    ds, de = tensors.deviator(d_sig), tensors.deviator(d_eps)
    return float(np.dot(dp, ev) / np.dot(ev, ev)), float(np.sum(ds * de) / (2.0 * np.sum(de * de)))


def _elastic_numbers(bulk: float, shear: float) -> dict:
    return {"bulk_modulus": bulk, "shear_modulus": shear,
            "young_modulus": 9 * bulk * shear / (3 * bulk + shear),
            "poisson": (3 * bulk - 2 * shear) / (2 * (3 * bulk + shear))}


def elastic_probe(engine: Engine, settings: ProbeSettings = ProbeSettings()) -> dict:
    """Probe a copy of ``engine`` (see the module docstring); returns a JSON-ready record.

    The record holds ``bulk_modulus``, ``shear_modulus``, ``young_modulus`` (Pa), ``poisson``
    of the first amplitude, ``linearity`` (largest relative difference of K or G between the
    amplitudes), ``love_weber_mismatch`` (largest |Δσ_LW − Δσ_wall| over ‖Δσ_wall‖), the base
    state, and per amplitude and direction the increments ``d_stress`` (diagonal, Pa),
    ``d_strain``, ``d_p``, ``d_q``, ``d_eps_v``, ``d_eps_s``, the unbalanced force after settling
    and the steps taken.
    """
    t0 = time.perf_counter()
    base = _copy(engine)
    base.set_contact(base.contact.replace(local_damping=settings.local_damping))
    _freeze_walls(base)
    base_steps = _settle(base, settings, "base state")
    s0 = _state(base)
    per_amp, fits = [], []
    mismatch = 0.0
    for amp in settings.amplitudes:
        probes, d_sig, d_eps = {}, [], []
        for name, direction in DIRECTIONS.items():
            eng = _copy(base)
            load_steps = _strain_walls(eng, amp * np.asarray(direction), settings)
            settle_steps = _settle(eng, settings, f"{name}, amplitude {amp:g}")
            s1 = _state(eng)
            ds = s1["wall"] - s0["wall"]
            de = np.diag(s1["lengths"] / s0["lengths"] - 1.0)
            dlw = s1["love_weber"] - s0["love_weber"]
            # normal components only: rigid walls also take moments, which put shear terms
            # into the Love–Weber sum that the walls' normal forces do not measure
            mismatch = max(mismatch, float(np.linalg.norm(np.diag(dlw - ds)) / np.linalg.norm(np.diag(ds))))
            dp, dq = tensors.stress_invariants(ds)
            probes[name] = {
                "d_stress": np.diag(ds).tolist(), "d_stress_love_weber": np.diag(dlw).tolist(),
                "d_strain": np.diag(de).tolist(), "d_p": float(dp), "d_q": float(dq),
                "d_eps_v": float(np.trace(de)), "d_eps_s": float(tensors.deviatoric_strain(de)),
                "unbalanced": s1["unbalanced"], "load_steps": load_steps,
                "settle_steps": settle_steps}
            d_sig.append(ds)
            d_eps.append(de)
        bulk, shear = _moduli(np.array(d_sig), np.array(d_eps))
        fits.append((bulk, shear))
        per_amp.append({"amplitude": amp, **_elastic_numbers(bulk, shear), "probes": probes})
    bulk, shear = fits[0]
    if not (bulk > 0 and shear > 0):
        raise ProbeError(f"elastic probe: K = {bulk:.4g} Pa, G = {shear:.4g} Pa is not an "
                         "elastic response (moduli must be > 0)")
    linearity = max((max(abs(k / bulk - 1), abs(g / shear - 1)) for k, g in fits[1:]), default=0.0)
    p0, q0 = tensors.stress_invariants(s0["wall"])
    record = {
        "method": "strain probes of the consolidated packing (isotropic and constant-volume "
                  "deviatoric), wall stress and strain increments, least-squares isotropic fit",
        **_elastic_numbers(bulk, shear),
        "amplitude": settings.amplitudes[0],
        "linearity": float(linearity),
        "love_weber_mismatch": mismatch,
        "base": {"stress": np.diag(s0["wall"]).tolist(), "p": float(p0), "q": float(q0),
                 "lengths": s0["lengths"].tolist(), "unbalanced": s0["unbalanced"],
                 "settle_steps": base_steps},
        "settings": {**dataclasses.asdict(settings), "amplitudes": list(settings.amplitudes)},
        "amplitudes": per_amp,
        "wall_time_s": time.perf_counter() - t0,
    }
    log.info("elastic probe (a = %s): K = %.5g Pa, G = %.5g Pa, E = %.5g Pa, nu = %.4f; "
             "amplitudes differ by %.2g", ", ".join(f"{a:g}" for a in settings.amplitudes),
             bulk, shear, record["young_modulus"], record["poisson"], linearity)
    return record


__all__ = ["DIRECTIONS", "ProbeError", "ProbeSettings", "elastic_probe"]
