"""DEM state (structure of arrays) and stepping in compiled blocks.

:class:`Engine` owns the particle arrays, the neighbour pairs with their tangential springs, and
the six walls; :meth:`Engine.run` advances it by a block of steps in one call of
:func:`granular_ms.dem.kernels.run_block`. Diagnostics (stress from the walls, unbalanced-force
ratio, coordination, energy) and the contact arrays of a snapshot are numpy passes over the
state between blocks.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from granular_ms.dem import kernels as K
from granular_ms.dem.neighbours import build_pairs
from granular_ms.dem.params import ContactParameters
from granular_ms.dem.walls import WALL_SERVO, WALL_VELOCITY, wall_stress

log = logging.getLogger(__name__)

#: Arrays of the state, saved by checkpoints, with their dtypes.
STATE_ARRAYS = {
    "ids": np.int64, "pos": float, "vel": float, "omega": float, "force": float, "torque": float,
    "radius": float, "mass": float, "inv_mass": float, "inv_inertia": float, "pos_nb": float,
    "pair_i": np.int64, "pair_j": np.int64, "spring": float, "pair_force": float,
    "wall_pos": float, "wall_vel": float, "wall_mode": np.int64, "wall_target": float,
    "wall_force": float, "wall_nc": np.int64, "wall_fn": float, "wall_int": float,
    "counters": np.int64,
}


class Engine:
    """Spheres between six walls, integrated by velocity Verlet.

    Parameters
    ----------
    positions : (n, 3) centres (m)
    radii : (n,) radii (m)
    contact : contact law, see :class:`~granular_ms.dem.params.ContactParameters`
    density : grain density (kg/m³)
    dt : time step (s)
    box : (6,) wall positions ``xmin, xmax, ymin, ymax, zmin, zmax`` (m), or ``None`` for no walls
    skin : neighbour-list skin (m); default 0.1 of the mean diameter
    ids : (n,) particle ids (default ``0..n-1``)
    """

    def __init__(self, positions, radii, contact: ContactParameters, density: float, dt: float,
                 box=None, skin: float | None = None, ids=None):
        pos = np.array(positions, dtype=float, order="C")
        radius = np.array(radii, dtype=float)
        n = radius.shape[0]
        if pos.shape != (n, 3):
            raise ValueError(f"positions must have shape ({n}, 3), found {pos.shape}")
        if np.any(radius <= 0):
            raise ValueError("radii must be > 0")
        if not density > 0 or not dt > 0:
            raise ValueError(f"density and dt must be > 0, found {density}, {dt}")
        self.contact = contact
        self.density = float(density)
        self.dt = float(dt)
        self.skin = float(skin if skin is not None else 0.2 * radius.mean())
        self.servo_gain = 0.1
        self.servo_integral_steps = 0.0
        self.servo_vmax = 0.0
        self.walls_active = box is not None
        self.step_count = 0
        self.ids = np.arange(n, dtype=np.int64) if ids is None else np.asarray(ids, np.int64).copy()
        self.pos = pos
        self.vel = np.zeros((n, 3))
        self.omega = np.zeros((n, 3))
        self.force = np.zeros((n, 3))
        self.torque = np.zeros((n, 3))
        self.radius = radius
        self.mass = density * 4.0 / 3.0 * np.pi * radius**3
        self.inv_mass = 1.0 / self.mass
        self.inv_inertia = 1.0 / (0.4 * self.mass * radius**2)
        self.pos_nb = pos.copy()
        self.pair_i = np.zeros(0, np.int64)
        self.pair_j = np.zeros(0, np.int64)
        self.spring = np.zeros((0, 3))
        self.pair_force = np.zeros((0, 3))
        if box is None:
            box = np.array([-1.0, 1.0, -1.0, 1.0, -1.0, 1.0]) * 1e30
        self.wall_pos = np.array(box, dtype=float)
        if self.wall_pos.shape != (6,) or np.any(self.wall_pos[1::2] <= self.wall_pos[0::2]):
            raise ValueError(f"box must be (xmin, xmax, ymin, ymax, zmin, zmax), found {box}")
        self.wall_vel = np.zeros(6)
        self.wall_mode = np.full(6, WALL_VELOCITY, np.int64)
        self.wall_target = np.zeros(6)
        self.wall_force = np.zeros((6, 3))
        self.wall_nc = np.zeros(6, np.int64)
        self.wall_fn = np.zeros((n, 6))
        self.wall_int = np.zeros(6)
        self.counters = np.zeros(K.N_COUNTERS, np.int64)
        self.rebuild()
        self.refresh_forces()

    # ------------------------------------------------------------------ set-up and stepping
    @property
    def n(self) -> int:
        return self.radius.shape[0]

    @property
    def time(self) -> float:
        return self.step_count * self.dt

    @property
    def box(self) -> np.ndarray:
        return self.wall_pos.copy()

    def prm(self) -> np.ndarray:
        """The kernels' parameter vector."""
        c = self.contact
        p = np.zeros(K.N_PRM)
        p[K.P_DT] = self.dt
        p[K.P_KN] = c.kn
        p[K.P_KT] = c.kt
        p[K.P_MU] = c.mu
        p[K.P_ZN] = c.zeta_n
        p[K.P_ZT] = c.zeta_t
        p[K.P_KW] = c.kn_wall
        p[K.P_ZW] = c.zeta_wall
        p[K.P_ALPHA] = c.local_damping
        p[K.P_SKIN] = self.skin
        p[K.P_GAIN] = self.servo_gain
        p[K.P_VMAX] = self.servo_vmax
        p[K.P_WALLS] = 1.0 if self.walls_active else 0.0
        p[K.P_TI] = self.servo_integral_steps
        return p

    def rebuild(self) -> None:
        """Rebuild the neighbour pairs now (springs carried)."""
        self.pair_i, self.pair_j, self.spring, self.pair_force = build_pairs(
            self.pos, self.radius, self.skin, self.pair_i, self.pair_j, self.spring)
        self.pos_nb[:] = self.pos

    def refresh_forces(self) -> None:
        """Forces at the current state without incrementing the springs (after edits of the state)."""
        K.compute_forces(0.0, self.pos, self.vel, self.omega, self.radius, self.mass,
                         self.pair_i, self.pair_j, self.spring, self.pair_force, self.wall_pos,
                         self.wall_vel, self.wall_fn, self.wall_force, self.wall_nc, self.force,
                         self.torque, self.prm())

    def run(self, nsteps: int) -> None:
        """Advance by ``nsteps`` time steps in one compiled call."""
        if nsteps <= 0:
            return
        self.pair_i, self.pair_j, self.spring, self.pair_force = K.run_block(
            int(nsteps), self.pos, self.vel, self.omega, self.force, self.torque, self.radius,
            self.mass, self.inv_mass, self.inv_inertia, self.pos_nb, self.pair_i, self.pair_j,
            self.spring, self.pair_force, self.wall_pos, self.wall_vel, self.wall_mode,
            self.wall_target, self.wall_force, self.wall_nc, self.wall_fn, self.wall_int,
            self.prm(), self.counters)
        self.step_count += int(nsteps)

    def set_contact(self, contact: ContactParameters) -> None:
        self.contact = contact

    def fix_particles(self, mask) -> None:
        """Give the particles in ``mask`` infinite mass and inertia (their velocities stay as set)."""
        self.inv_mass[mask] = 0.0
        self.inv_inertia[mask] = 0.0

    def set_wall_servo(self, walls, stress: float) -> None:
        """Servo-control ``walls`` (indices 0..5) to a compressive normal stress ``stress`` > 0 (Pa)."""
        for k in walls:
            self.wall_mode[k] = WALL_SERVO
            self.wall_target[k] = float(stress)
            self.wall_int[k] = 0.0

    def set_wall_velocity(self, walls, velocity: float | list) -> None:
        """Prescribe the velocity (m/s, along the wall's axis) of ``walls``."""
        v = np.broadcast_to(np.asarray(velocity, float), (len(walls),))
        for k, vk in zip(walls, v):
            self.wall_mode[k] = WALL_VELOCITY
            self.wall_vel[k] = vk

    # ------------------------------------------------------------------ diagnostics
    def _overlaps(self):
        d = self.pos[self.pair_j] - self.pos[self.pair_i]
        dist = np.linalg.norm(d, axis=1)
        delta = self.radius[self.pair_i] + self.radius[self.pair_j] - dist
        return d, dist, delta

    def active_pairs(self) -> np.ndarray:
        """Indices into the pair list of the pairs in contact."""
        _, _, delta = self._overlaps()
        return np.nonzero(delta > 0)[0]

    def wall_contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """``(particle, wall)`` index arrays of the particle–wall contacts."""
        if not self.walls_active:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        a = np.arange(6) // 2
        x = self.pos[:, a]
        gap = np.where(np.arange(6) % 2 == 0, x - self.wall_pos, self.wall_pos - x)
        i, k = np.nonzero(gap < self.radius[:, None])
        return i.astype(np.int64), k.astype(np.int64)

    def coordination_number(self, with_walls: bool = False) -> float:
        """Mean number of contacts per particle (2 × pair contacts / n, plus wall contacts if asked)."""
        nc = 2.0 * len(self.active_pairs())
        if with_walls:
            nc += len(self.wall_contacts()[0])
        return nc / self.n

    def wall_stress(self) -> np.ndarray:
        """Stress measured by the walls, (3, 3) Pa, tension positive."""
        return wall_stress(self.wall_pos, self.wall_force)

    def unbalanced_force_ratio(self) -> float:
        """Mean resultant contact force per particle over mean contact-force magnitude.

        Contacts include particle–wall contacts; 0 when there are none (nothing to balance).
        """
        act = self.active_pairs()
        mags = [np.linalg.norm(self.pair_force[act], axis=1)]
        i, k = self.wall_contacts()
        mags.append(np.abs(self.wall_fn[i, k]))
        m = np.concatenate(mags)
        if m.size == 0 or m.mean() == 0:
            return 0.0
        return float(np.linalg.norm(self.force, axis=1).mean() / m.mean())

    def kinetic_energy(self) -> float:
        """Translational plus rotational kinetic energy (J)."""
        inertia = 0.4 * self.mass * self.radius**2
        return float(0.5 * np.sum(self.mass[:, None] * self.vel**2)
                     + 0.5 * np.sum(inertia[:, None] * self.omega**2))

    def elastic_energy(self) -> float:
        """Energy stored in the normal and tangential springs and the wall springs (J)."""
        c = self.contact
        _, _, delta = self._overlaps()
        act = delta > 0
        e = 0.5 * c.kn * np.sum(delta[act] ** 2) + 0.5 * c.kt * np.sum(self.spring[act] ** 2)
        i, k = self.wall_contacts()
        if len(i):
            a = k // 2
            x = self.pos[i, a]
            gap = np.where(k % 2 == 0, x - self.wall_pos[k], self.wall_pos[k] - x)
            e += 0.5 * c.kn_wall * np.sum((self.radius[i] - gap) ** 2)
        return float(e)

    def total_energy(self) -> float:
        return self.kinetic_energy() + self.elastic_energy()

    def mean_speed(self) -> float:
        return float(np.linalg.norm(self.vel, axis=1).mean())

    def solid_fraction(self) -> float:
        vol = np.prod(self.wall_pos[1::2] - self.wall_pos[0::2])
        return float(np.sum(4.0 / 3.0 * np.pi * self.radius**3) / vol)

    def contact_arrays(self) -> dict:
        """Contacts in the snapshot layout (see :mod:`granular_ms.dem.snapshots`).

        Pair contacts first (sorted by particle index), then wall contacts. Returns a dict with
        ``contact_ids`` (m, 2) int64 (ids; for a wall contact the second entry is the wall
        index), ``contact_is_wall`` (m,) bool, ``contact_forces`` (m, 3) N on the first body,
        ``contact_points`` (m, 3) m, ``branch_vectors`` (m, 3) m and ``overlaps`` (m,) m.
        For a wall contact the contact point is the foot of the centre on the wall plane and
        the branch vector runs from the centre to it.
        """
        d, dist, delta = self._overlaps()
        act = np.nonzero(delta > 0)[0]
        pi, pj = self.pair_i[act], self.pair_j[act]
        nrm = d[act] / dist[act, None]
        pts = self.pos[pi] + (self.radius[pi] - 0.5 * delta[act])[:, None] * nrm
        wi, wk = self.wall_contacts()
        a = wk // 2
        sgn = np.where(wk % 2 == 1, 1.0, -1.0)
        x = self.pos[wi, a]
        gap = np.where(wk % 2 == 0, x - self.wall_pos[wk], self.wall_pos[wk] - x)
        wbranch = np.zeros((len(wi), 3))
        wbranch[np.arange(len(wi)), a] = sgn * gap
        wforce = np.zeros((len(wi), 3))
        wforce[np.arange(len(wi)), a] = -sgn * self.wall_fn[wi, wk]
        return {
            "contact_ids": np.concatenate([np.stack([self.ids[pi], self.ids[pj]], axis=1),
                                           np.stack([self.ids[wi], wk], axis=1)]).astype(np.int64),
            "contact_is_wall": np.concatenate([np.zeros(len(act), bool), np.ones(len(wi), bool)]),
            "contact_forces": np.concatenate([self.pair_force[act], wforce]),
            "contact_points": np.concatenate([pts, self.pos[wi] + wbranch]),
            "branch_vectors": np.concatenate([d[act], wbranch]),
            "overlaps": np.concatenate([delta[act], self.radius[wi] - gap]),
        }

    def contact_stress(self) -> np.ndarray:
        """Love–Weber stress ``(1/V) Σ_c f^c ⊗ l^c`` over all contacts incl. walls, (3, 3) Pa.

        With the wall branch vectors of :meth:`contact_arrays` this equals the wall stress in
        static equilibrium (a check independent of the micro module).
        """
        c = self.contact_arrays()
        vol = np.prod(self.wall_pos[1::2] - self.wall_pos[0::2])
        s = np.einsum("ci,cj->ij", c["contact_forces"], c["branch_vectors"]) / vol
        return 0.5 * (s + s.T)

    # ------------------------------------------------------------------ checkpoint support
    def state_dict(self) -> dict:
        """All arrays and scalars needed to continue the run bit for bit."""
        d = {name: getattr(self, name).copy() for name in STATE_ARRAYS}
        d["scalars"] = {
            "dt": self.dt, "density": self.density, "skin": self.skin,
            "servo_gain": self.servo_gain, "servo_vmax": self.servo_vmax,
            "servo_integral_steps": self.servo_integral_steps,
            "walls_active": self.walls_active, "step_count": self.step_count,
            "contact": self.contact.to_dict(),
        }
        return d

    @classmethod
    def from_state_dict(cls, d: dict) -> "Engine":
        s = d["scalars"]
        eng = cls.__new__(cls)
        for name, dtype in STATE_ARRAYS.items():
            setattr(eng, name, np.array(d[name], dtype=dtype))
        eng.contact = ContactParameters.from_dict(dict(s["contact"]))
        eng.dt = float(s["dt"])
        eng.density = float(s["density"])
        eng.skin = float(s["skin"])
        eng.servo_gain = float(s["servo_gain"])
        eng.servo_vmax = float(s["servo_vmax"])
        eng.servo_integral_steps = float(s["servo_integral_steps"])
        eng.walls_active = bool(s["walls_active"])
        eng.step_count = int(s["step_count"])
        return eng


def stable_time_step(radii, density: float, contact: ContactParameters, factor: float = 0.1) -> float:
    """``factor · sqrt(m_min / max(k_n, k_t, k_wall))`` (s)."""
    m_min = density * 4.0 / 3.0 * math.pi * float(np.min(radii)) ** 3
    return factor * math.sqrt(m_min / max(contact.kn, contact.kt, contact.kn_wall))


__all__ = ["STATE_ARRAYS", "Engine", "stable_time_step"]
