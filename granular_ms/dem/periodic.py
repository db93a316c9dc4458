"""A deformable, triply periodic cell of spheres: state, stepping, stress, checkpoints.

The cell is the parallelepiped spanned by the **columns** of the cell matrix ``h`` (3×3, m);
its volume is ``V = det h``. Particles are stored by scaled coordinates ``s ∈ [0, 1)³``
(Cartesian ``x = h s``, wrapped into the cell) and by their fluctuation velocity ``v`` (m/s),
relative to the affine field ``L x`` of the imposed velocity gradient ``L`` (1/s); the cell
follows ``ḣ = L h``. So a particle on which no force acts keeps its scaled coordinates and moves
affinely, ``x(t) = h(t) h(0)⁻¹ x(0)``; its total velocity is ``v + L x``. The branch vector of a
pair is taken through the nearest periodic image (minimum image in scaled coordinates). This is
the homogeneous-deformation periodic cell without Lees–Edwards images (YADE's periodic ``Cell``,
LAMMPS's triclinic box under ``fix deform … remap v``). Kernels and equations of motion:
:mod:`granular_ms.dem.periodic_kernels`.

The contact law is that of the walled engine (:mod:`granular_ms.dem.params`: linear normal and
tangential springs ``k_n``, ``k_t`` with Coulomb friction ``μ_p`` and viscous damping as
fractions of critical, Table 1 of Andrade et al. 2011 with ``k = k̂ κ σ_c d50``), with optional
Cundall local damping on the fluctuation velocities.

**Stress** (Pa), tension positive (compression negative, as the whole project; Love–Weber):
``σ = (1/V) Σ_c f_i^c ⊗ d^c``, where ``f_i^c`` is the force of contact ``c`` on its first
particle ``i`` and ``d^c = x_j − x_i`` (nearest image) the branch vector to the second, i.e.
``σ = −(1/V) Σ_c f_j^c ⊗ d^c`` with the force on ``j``. A repulsive contact gives a negative
normal stress. The optional kinetic part is ``−(1/V) Σ_i m_i v_i ⊗ v_i`` with the fluctuation
velocities. :meth:`PeriodicCell.stress` returns the symmetric part (the antisymmetric part
vanishes in equilibrium).

**Strain.** ``F = h h_ref⁻¹`` is the deformation gradient since a reference cell. The cell's
strain of an increment is the time integral of the rate of deformation ``D = sym L``; for the
coaxial, piecewise-constant ``L`` of the loadings here it equals the logarithmic (Hencky)
strain of the increment, and ``tr ∫D dt = ln(V₁/V₀)`` exactly. Invariants (``ε_v``, ``ε_s``,
``p``, ``q``, ``μ``) are those of :mod:`granular_ms.tensors`.

**Checkpoints.** :meth:`PeriodicCell.save` writes one ``.npz`` (format
``granular-ms-periodic-cell``, no pickles, written atomically) with ``h``, the scaled positions,
fluctuation and angular velocities, forces, the pair list with its tangential springs (the
contact history), the servo, counters and step count; :func:`load_cell` reads it, checking every
array. A loaded cell continues bit for bit. :meth:`PeriodicCell.commit` keeps a copy of the state
in memory and :meth:`PeriodicCell.rollback` returns to it.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from granular_ms import tensors
from granular_ms.atomic import atomic_write
from granular_ms.dem import kernels as K
from granular_ms.dem import periodic_kernels as PK
from granular_ms.dem.checkpoint import CheckpointError
from granular_ms.dem.params import ContactParameters
from granular_ms.errors import ComputationError
from granular_ms.npzformat import finite, open_npz, save_npz

FORMAT = "granular-ms-periodic-cell"
FORMAT_VERSION = 1

#: Arrays of the state with dtype and shape ("n" particles, "m" pairs).
STATE_ARRAYS = {
    "h": (float, (3, 3)), "h_nb": (float, (3, 3)), "l_dev": (float, (3, 3)),
    "s": (float, ("n", 3)), "vel": (float, ("n", 3)), "omega": (float, ("n", 3)),
    "force": (float, ("n", 3)), "torque": (float, ("n", 3)), "radius": (float, ("n",)),
    "mass": (float, ("n",)), "inv_mass": (float, ("n",)), "inv_inertia": (float, ("n",)),
    "disp_nb": (float, ("n", 3)), "pair_i": (np.int64, ("m",)), "pair_j": (np.int64, ("m",)),
    "spring": (float, ("m", 3)), "pair_force": (float, ("m", 3)), "pair_branch": (float, ("m", 3)),
    "pair_touch": (np.int64, ("m",)), "virial": (float, (3, 3)),
    "servo": (float, (PK.N_SERVO,)), "counters": (np.int64, (PK.N_COUNTERS,)),
    "stats": (float, (PK.N_STATS,)),
}
SCALARS = ("dt", "density", "skin", "step_count", "contact")


class CellTooThinError(ComputationError):
    """The sheared cell became narrower than twice the neighbour cut-off distance."""


class PeriodicCell:
    """Spheres in a deformable triply periodic cell, integrated by velocity Verlet.

    Parameters
    ----------
    h : (3, 3) cell matrix, columns are the cell vectors (m), ``det h > 0``
    positions : (n, 3) Cartesian centres (m); wrapped into the cell
    radii : (n,) radii (m)
    contact : the contact law (:class:`~granular_ms.dem.params.ContactParameters`; its walls
        are not used)
    density : grain density (kg/m³)
    dt : time step (s)
    skin : neighbour-list skin (m); default 0.2 of the mean radius
    """

    def __init__(self, h, positions, radii, contact: ContactParameters, density: float, dt: float,
                 skin: float | None = None):
        h = np.array(h, dtype=float)
        radius = np.array(radii, dtype=float)
        n = radius.shape[0]
        x = np.array(positions, dtype=float)
        if h.shape != (3, 3) or not np.all(np.isfinite(h)) or not np.linalg.det(h) > 0:
            raise ValueError(f"the cell matrix h must be a (3, 3) array with det h > 0, found {h!r}")
        if x.shape != (n, 3) or not np.all(np.isfinite(x)):
            raise ValueError(f"positions must be finite with shape ({n}, 3), found {x.shape}")
        if n < 1 or np.any(radius <= 0):
            raise ValueError("need at least one particle, with radii > 0")
        if not density > 0 or not dt > 0:
            raise ValueError(f"density and dt must be > 0, found {density}, {dt}")
        self.contact = contact
        self.density = float(density)
        self.dt = float(dt)
        self.skin = float(skin if skin is not None else 0.2 * radius.mean())
        self.step_count = 0
        self.h = h
        self.h_nb = h.copy()
        self.l_dev = np.zeros((3, 3))
        s = np.linalg.solve(h, x.T).T
        self.s = np.ascontiguousarray(s - np.floor(s))
        self.s[self.s >= 1.0] = 0.0
        self.vel = np.zeros((n, 3))
        self.omega = np.zeros((n, 3))
        self.force = np.zeros((n, 3))
        self.torque = np.zeros((n, 3))
        self.radius = radius
        self.mass = density * 4.0 / 3.0 * np.pi * radius**3
        self.inv_mass = 1.0 / self.mass
        self.inv_inertia = 1.0 / (0.4 * self.mass * radius**2)
        self.disp_nb = np.zeros((n, 3))
        self.pair_i = np.zeros(0, np.int64)
        self.pair_j = np.zeros(0, np.int64)
        self.spring = np.zeros((0, 3))
        self.pair_force = np.zeros((0, 3))
        self.pair_branch = np.zeros((0, 3))
        self.pair_touch = np.zeros(0, np.int64)
        self.virial = np.zeros((3, 3))
        self.servo = np.zeros(PK.N_SERVO)
        self.counters = np.zeros(PK.N_COUNTERS, np.int64)
        self.stats = np.zeros(PK.N_STATS)
        self._committed: dict | None = None
        self.rebuild()
        self.refresh_forces()

    # ------------------------------------------------------------------ geometry
    @property
    def n(self) -> int:
        return self.radius.shape[0]

    @property
    def time(self) -> float:
        return self.step_count * self.dt

    @property
    def volume(self) -> float:
        """``det h`` (m³)."""
        return float(np.linalg.det(self.h))

    @property
    def positions(self) -> np.ndarray:
        """Cartesian centres ``h s`` wrapped into the cell, (n, 3) m."""
        return self.s @ self.h.T

    @property
    def velocity_gradient(self) -> np.ndarray:
        """The current ``L`` (3, 3) 1/s (the deviatoric part set and the servo's rates)."""
        L = np.empty((3, 3))
        PK.velocity_gradient(self.l_dev, self.servo, L)
        return L

    def velocities(self) -> np.ndarray:
        """Total velocities ``v + L x`` of the wrapped positions, (n, 3) m/s."""
        return self.vel + self.positions @ self.velocity_gradient.T

    def widths(self) -> np.ndarray:
        """Distances between opposite faces of the cell (3,) m."""
        return PK.cell_widths(self.h)

    def solid_fraction(self) -> float:
        return float(np.sum(4.0 / 3.0 * np.pi * self.radius**3) / self.volume)

    # ------------------------------------------------------------------ stepping
    def prm(self) -> np.ndarray:
        c = self.contact
        p = np.zeros(K.N_PRM)
        p[K.P_DT] = self.dt
        p[K.P_KN] = c.kn
        p[K.P_KT] = c.kt
        p[K.P_MU] = c.mu
        p[K.P_ZN] = c.zeta_n
        p[K.P_ZT] = c.zeta_t
        p[K.P_ALPHA] = c.local_damping
        p[K.P_SKIN] = self.skin
        return p

    def _check_width(self, width: float, cut: float) -> None:
        if width < 2.0 * cut:
            raise CellTooThinError(
                f"the periodic cell is {width:.4g} m across its narrowest width, less than twice "
                f"the neighbour cut-off {cut:.4g} m (2 r_max + skin): the nearest image of a pair "
                "is no longer unique; use a larger cell (more particles) or less shear")

    def rebuild(self) -> None:
        """Rebuild the neighbour pairs now (springs carried)."""
        self.pair_i, self.pair_j, self.spring, self.pair_force, width, cut = PK.build_periodic_pairs(
            self.s, self.h, self.radius, self.skin, self.pair_i, self.pair_j, self.spring)
        self.pair_branch = np.zeros((len(self.pair_i), 3))
        self.pair_touch = np.zeros(len(self.pair_i), np.int64)
        self.stats[PK.T_WIDTH] = width
        self.stats[PK.T_CUT] = cut
        self.disp_nb[:] = 0.0
        self.h_nb[:] = self.h
        self._check_width(width, cut)

    def refresh_forces(self) -> None:
        """Forces and virial at the current state, springs unchanged (after edits of the state)."""
        nc, sum_d2 = PK.periodic_forces(0.0, self.s, self.h, self.velocity_gradient, self.vel,
                                        self.omega, self.radius, self.mass, self.pair_i, self.pair_j,
                                        self.spring, self.pair_force, self.pair_branch,
                                        self.pair_touch, self.force, self.torque, self.virial,
                                        self.prm())
        vol = self.volume
        self.stats[PK.T_P] = np.trace(self.virial) / (3.0 * vol)
        self.stats[PK.T_NC] = nc
        self.stats[PK.T_KA] = self.contact.kn * sum_d2 / (9.0 * vol)

    def run(self, nsteps: int) -> None:
        """Advance by ``nsteps`` steps in one compiled call."""
        if nsteps <= 0:
            return
        before = int(self.counters[PK.C_STEPS])
        (self.pair_i, self.pair_j, self.spring, self.pair_force, self.pair_branch,
         self.pair_touch) = PK.run_periodic_block(
            int(nsteps), self.s, self.vel, self.omega, self.force, self.torque, self.radius,
            self.mass, self.inv_mass, self.inv_inertia, self.disp_nb, self.h, self.h_nb,
            self.l_dev, self.servo, self.pair_i, self.pair_j, self.spring, self.pair_force,
            self.pair_branch, self.pair_touch, self.virial, self.prm(), self.counters, self.stats)
        self.step_count += int(self.counters[PK.C_STEPS]) - before
        if self.counters[PK.C_TOO_THIN]:
            self.counters[PK.C_TOO_THIN] = 0
            self._check_width(self.stats[PK.T_WIDTH], self.stats[PK.T_CUT])

    def set_contact(self, contact: ContactParameters) -> None:
        self.contact = contact

    def set_velocity_gradient(self, L) -> None:
        """Impose a constant velocity gradient ``L`` (3, 3, 1/s): servo off, ``ḣ = L h``."""
        L = np.asarray(L, float)
        if L.shape != (3, 3) or not np.all(np.isfinite(L)):
            raise ValueError(f"L must be a finite (3, 3) array, found {L!r}")
        tr = float(np.trace(L))
        self.l_dev = np.ascontiguousarray(L - tr / 3.0 * np.eye(3))
        self.servo[PK.S_ON] = PK.SERVO_OFF
        self.servo[PK.S_RATE_V] = tr

    def set_pressure_servo(self, p_target: float, l_dev=None, gain: float = 0.05,
                           integral_steps: float = 0.0, rate_max: float = 1.0,
                           reset: bool = True, axes: bool = False) -> None:
        """Servo-control ``tr L`` to hold the contact mean stress at ``p_target`` (Pa, < 0 in
        compression) while the deviatoric part of ``L`` is ``l_dev`` (3, 3, 1/s; default 0);
        or, with ``axes``, each component of a symmetric ``L`` to hold the stress at
        ``p_target δ`` (an isotropic stress; ``l_dev`` must then be None).

        ``gain``, ``integral_steps`` and ``rate_max`` (1/s) as in
        :mod:`granular_ms.dem.periodic_kernels`; ``reset`` clears the integrals of the errors
        (switching between the two modes always does).
        """
        if axes and l_dev is not None:
            raise ValueError("the axes servo sets the whole of L: no l_dev")
        if not p_target < 0 or not math.isfinite(p_target):
            raise ValueError(f"the target mean stress must be < 0 (compression), found {p_target!r}")
        if not 0 < gain <= 1 or not integral_steps >= 0 or not rate_max > 0:
            raise ValueError(f"servo needs 0 < gain <= 1, integral_steps >= 0, rate_max > 0; found "
                             f"{gain}, {integral_steps}, {rate_max}")
        l_dev = np.zeros((3, 3)) if l_dev is None else np.asarray(l_dev, float)
        if l_dev.shape != (3, 3) or abs(np.trace(l_dev)) > 1e-12 * max(1.0, np.abs(l_dev).max()):
            raise ValueError("l_dev must be a traceless (3, 3) array")
        self.l_dev = np.ascontiguousarray(l_dev - np.trace(l_dev) / 3.0 * np.eye(3))
        mode = PK.SERVO_AXES if axes else PK.SERVO_MEAN
        if self.servo[PK.S_ON] != mode:
            reset = True
            L = self.velocity_gradient
            self.servo[PK.S_RATE_V] = np.trace(L)
            D = 0.5 * (L + L.T)
            self.servo[PK.S_RATE_AXES:PK.S_RATE_AXES + 6] = [D[a, b] for a, b in PK.VOIGT]
        self.servo[PK.S_ON] = mode
        self.servo[PK.S_P_TARGET] = float(p_target)
        self.servo[PK.S_GAIN] = float(gain)
        self.servo[PK.S_TI] = float(integral_steps)
        self.servo[PK.S_RATE_MAX] = float(rate_max)
        if reset:
            self.servo[PK.S_INT] = 0.0
            self.servo[PK.S_INT_AXES:PK.S_INT_AXES + 6] = 0.0

    # ------------------------------------------------------------------ diagnostics
    def contacts(self) -> np.ndarray:
        """Indices into the pair list of the touching pairs."""
        return np.nonzero(self.pair_touch)[0]

    def contact_arrays(self) -> dict:
        """Touching pairs: ``pair`` (c, 2) particle indices, ``force`` (c, 3) N on the first,
        ``branch`` (c, 3) m from the first to the nearest image of the second, ``overlap`` (c,) m."""
        act = self.contacts()
        d = self.pair_branch[act]
        overlap = self.radius[self.pair_i[act]] + self.radius[self.pair_j[act]] - np.linalg.norm(d, axis=1)
        return {"pair": np.stack([self.pair_i[act], self.pair_j[act]], axis=1),
                "force": self.pair_force[act].copy(), "branch": d.copy(), "overlap": overlap}

    def stress(self, kinetic: bool = False, symmetric: bool = True) -> np.ndarray:
        """Love–Weber stress of the cell (3, 3) Pa, tension positive (see the module docstring);
        ``kinetic`` adds ``−(1/V) Σ m v ⊗ v`` of the fluctuation velocities."""
        sig = self.virial / self.volume
        if kinetic:
            sig = sig - np.einsum("i,ia,ib->ab", self.mass, self.vel, self.vel) / self.volume
        return 0.5 * (sig + sig.T) if symmetric else sig.copy()

    def mean_stress(self) -> float:
        return float(tensors.mean_stress(self.stress()))

    def coordination_number(self) -> float:
        """Mean contacts per particle ``2 N_c / n`` (rattlers included)."""
        return 2.0 * float(np.count_nonzero(self.pair_touch)) / self.n

    def unbalanced_force_ratio(self) -> float:
        """Mean resultant force per particle over mean contact-force magnitude (0 without
        contacts), as the walled engine's."""
        act = self.contacts()
        if len(act) == 0:
            return 0.0
        m = np.linalg.norm(self.pair_force[act], axis=1).mean()
        return float(np.linalg.norm(self.force, axis=1).mean() / m) if m > 0 else 0.0

    def kinetic_energy(self) -> float:
        """Fluctuating translational plus rotational kinetic energy (J)."""
        inertia = 0.4 * self.mass * self.radius**2
        return float(0.5 * np.sum(self.mass[:, None] * self.vel**2)
                     + 0.5 * np.sum(inertia[:, None] * self.omega**2))

    def inertial_number(self, d50: float | None = None) -> float:
        """``I = ε̇ d sqrt(ρ / |p|)`` of the current ``L`` (``ε̇`` its largest principal rate of
        deformation in magnitude; ``d`` the mean diameter unless given); nan when ``p ≥ 0``."""
        p = self.mean_stress()
        if not p < 0:
            return float("nan")
        d = 2.0 * float(self.radius.mean()) if d50 is None else d50
        L = self.velocity_gradient
        rate = float(np.abs(np.linalg.eigvalsh(0.5 * (L + L.T))).max())
        return rate * d * math.sqrt(self.density / -p)

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict:
        """Copies of every array and scalar needed to continue bit for bit."""
        d = {name: np.array(getattr(self, name), copy=True) for name in STATE_ARRAYS}
        d["scalars"] = {"dt": self.dt, "density": self.density, "skin": self.skin,
                        "step_count": self.step_count, "contact": self.contact.to_dict()}
        return d

    def load_state_dict(self, d: dict) -> None:
        """Replace the state by ``d`` (as :meth:`state_dict` returns)."""
        for name, (dtype, _) in STATE_ARRAYS.items():
            setattr(self, name, np.array(d[name], dtype=dtype, copy=True, order="C"))
        s = d["scalars"]
        self.dt = float(s["dt"])
        self.density = float(s["density"])
        self.skin = float(s["skin"])
        self.step_count = int(s["step_count"])
        self.contact = ContactParameters.from_dict(dict(s["contact"]))

    @classmethod
    def from_state_dict(cls, d: dict) -> "PeriodicCell":
        cell = cls.__new__(cls)
        cell._committed = None
        cell.load_state_dict(d)
        return cell

    def copy(self) -> "PeriodicCell":
        return PeriodicCell.from_state_dict(self.state_dict())

    def commit(self) -> None:
        """Keep the current state in memory as the last accepted one."""
        self._committed = self.state_dict()

    def rollback(self) -> None:
        """Return to the state of the last :meth:`commit`."""
        if self._committed is None:
            raise RuntimeError("rollback without a committed state")
        self.load_state_dict(self._committed)

    def save(self, path: str | os.PathLike, info: dict | None = None) -> Path:
        """Write the state (and a JSON-ready ``info``) to ``path`` (.npz, atomically)."""
        state = self.state_dict()
        data = {f"cell/{k}": v for k, v in state.items() if k != "scalars"}
        data["format"] = np.array(FORMAT)
        data["format_version"] = np.array(FORMAT_VERSION)
        data["info"] = np.array(json.dumps({"cell": state["scalars"], "info": info or {}}))
        return atomic_write(Path(path), lambda fh: save_npz(fh, data))


def load_cell(path: str | os.PathLike) -> tuple[PeriodicCell, dict]:
    """Read a cell written by :meth:`PeriodicCell.save`; returns ``(cell, info)``.

    A missing, damaged or edited file raises :class:`~granular_ms.dem.checkpoint.CheckpointError`
    naming the file and the field.
    """
    path = Path(path)
    where = f"cell checkpoint {path}"
    with open_npz(path, where, CheckpointError) as npz:
        if "format" not in npz.files or npz.scalar("format", str) != FORMAT:
            raise CheckpointError(f"{where}: not a {FORMAT} file")
        if npz.scalar("format_version", int) != FORMAT_VERSION:
            raise CheckpointError(f"{where}: format_version is not {FORMAT_VERSION}")
        try:
            payload = json.loads(npz.scalar("info", str))
            scalars = payload["cell"]
            info = payload["info"]
        except (json.JSONDecodeError, KeyError, TypeError) as exc:
            raise CheckpointError(f"{where}: field 'info' is malformed ({exc})") from None
        for key in SCALARS:
            if key not in scalars:
                raise CheckpointError(f"{where}: field 'info' lacks the cell scalar {key!r}")
        state = {}
        for name, (dtype, _) in STATE_ARRAYS.items():
            a = npz[f"cell/{name}"]
            if a.dtype.kind not in "iuf":
                raise CheckpointError(f"{where}: field 'cell/{name}' has dtype {a.dtype}")
            state[name] = finite(np.asarray(a, dtype=dtype), where, f"cell/{name}", CheckpointError)
    n, m = len(state["radius"]), len(state["pair_i"])
    for name, (_, shape) in STATE_ARRAYS.items():
        want = tuple(n if k == "n" else m if k == "m" else k for k in shape)
        if state[name].shape != want:
            raise CheckpointError(f"{where}: field 'cell/{name}' has shape {state[name].shape}, "
                                  f"expected {want} ({n} particles, {m} pairs)")
    for name in ("pair_i", "pair_j"):
        if m and (state[name].min() < 0 or state[name].max() >= n):
            raise CheckpointError(f"{where}: field 'cell/{name}' holds indices outside 0..{n - 1}")
    if not np.linalg.det(state["h"]) > 0 or np.any(state["radius"] <= 0):
        raise CheckpointError(f"{where}: the cell matrix must have det h > 0 and the radii be > 0")
    state["scalars"] = scalars
    try:
        cell = PeriodicCell.from_state_dict(state)
    except (TypeError, ValueError, KeyError) as exc:
        raise CheckpointError(f"{where}: cell scalars are malformed ({type(exc).__name__}: {exc})") from None
    return cell, info


__all__ = ["FORMAT", "FORMAT_VERSION", "CellTooThinError", "PeriodicCell", "STATE_ARRAYS", "load_cell"]
