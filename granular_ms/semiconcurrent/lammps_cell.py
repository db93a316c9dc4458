"""A periodic grain cell run by LAMMPS (Debian's ``python3-lammps``), in-process.

One LAMMPS instance per cell, on an MPI communicator of its own (``COMM_SELF`` by default):
``units si``, ``atom_style sphere``, a triclinic periodic box, ``pair_style
gran/hooke/history`` with the project's contact law, ``fix nve/sphere``, and the box driven by
``fix deform … remap v`` (the grains keep their own velocities; a grain crossing the boundary
takes its image's velocity, so the drive reaches the grains through the contacts, and the
relative velocities that load the tangential springs are the true ones).

**Contact law.** :class:`~granular_ms.dem.params.ContactParameters` (default: the paper's
Table 1 with ``k = κ |p| d50``). ``k_n``, ``k_t`` and ``μ_p`` go to LAMMPS as they are (N/m;
``si`` units). LAMMPS's dashpots are ``m* γ_n v_n`` and ``m* γ_t v_t`` with ``m*`` the pair's
effective mass and ``γ`` per unit effective mass (1/s), the project's are ``2 ζ sqrt(k m*) v``;
so ``γ = 2 ζ sqrt(k / m*_ref)`` with ``m*_ref`` the effective mass of two spheres of diameter
``d50``. A pair of other masses is damped at ``ζ sqrt(m* / m*_ref)`` of critical: exactly the
project's value for equal masses of ``d50`` (any monodisperse cell), within a factor 0.55–1.55
for diameters in ``[2/3, 4/3] d50``. Known differences from the built-in engine: LAMMPS caps
the tangential force (spring and dashpot together) at ``μ_p |F_n|`` with ``F_n`` including its
dashpot, and its normal force can turn slightly attractive at the end of an impact.

**Time step** ``dt_factor · sqrt(m_min / max(k_n, k_t))``, as the built-in engine.

**Drive.** :meth:`LammpsCell.advance` takes a deviatoric strain increment ``E`` (Mandel 6-vector,
traceless, tension positive) and a target mean stress ``p*`` (Pa, tension positive, < 0). The
cell's material frame differs from LAMMPS's (whose box must stay upper triangular) by a rotation
``Q``, kept by the cell: the increment is applied as the stretch ``exp(Q E Qᵀ)`` followed by the
rotation that brings the box back to upper-triangular form (a QR factorisation), and ``Q`` is
updated by it. The box goes linearly in time from one block of ``block_steps`` steps to the
next along ``exp(t Q E Qᵀ)`` (``t`` from 0 to 1), times an isotropic stretch that a PI servo
(:mod:`~granular_ms.semiconcurrent.servo`) sets each block from the measured mean stress, so
the grains decide the volume change. The servo's time constant is ``servo_time`` times the
time an elastic wave takes to cross the cell (with the affine bulk modulus of a packing of
coordination 6 at φ = 0.62, which over-estimates a real packing's, so the servo errs on the
slow side), its integral time ``servo_integral_factor`` times that; a faster servo shakes the
packing (120 grains, ε_s = 1 % at I = 1e-3: μ = 0.93–1.07 for time constants of 1.3 to 2.7
transit times, 0.71 at 0.67 and 0.57 at 0.33), a slower one lets p stray further from the
target while the cell dilates (±1 % at 1.3, −4 % at 2.7). The deviatoric rate is the one of inertial number
``inertial_number``: ``ε̇_s = I sqrt(|p*| / ρ) / d50``. When the box rate changes, the change of
the affine velocity field is added to the grains (``set … vx v_…``), as LAMMPS's streaming
profile (that of ``compute temp/deform``) has it. Then the cell **relaxes** at zero deviatoric
rate, the servo still on, until it is at quasi-static equilibrium:

- ``|p − p*| ≤ stress_tolerance |p*|``,
- unbalanced-force ratio (mean resultant force per grain / mean contact force) ≤ ``unbalanced_limit``,
- inertial number ``ε̇ d50 sqrt(ρ / |p|)`` ≤ ``inertial_limit``, with ``ε̇`` the largest
  principal box strain rate (the servo's, once the drive has stopped): the cell no longer
  creeps;
- optionally, the agitation number ``v' sqrt(ρ / |p|)`` ≤ ``agitation_limit``, with ``v'`` the
  grains' rms velocity about the streaming profile (``compute temp/deform``); off by default,
  because rattlers, which touch nothing, keep their velocity long after the packing is still
  (it is reported in ``info`` either way);

or ``max_relax_steps`` have passed (then ``converged`` is False).

**Answer.** ``μ = −q/p`` of the Love–Weber stress of the contacts at the end,
``σ = −(1/V) Σ_c d^c ⊗ f^c`` (LAMMPS's ``compute pressure NULL virial``: the pair virial,
periodic images included, no kinetic part; LAMMPS keeps ``Σ d_x f_y`` for xy, which is
symmetric at equilibrium); ``eps_v``, ``eps_s``: the logarithmic strain ``½ log(F Fᵀ)`` of the
box's deformation gradient ``F = h₁ h₀⁻¹`` over the increment. Its deviatoric part is the
imposed one exactly (the servo only scales the box), so ``eps_s`` = ``ε_s(E)``; for a load
step's small increments it equals the small-strain value to second order.

**Accept / revert.** :meth:`~LammpsCell.accept` writes a LAMMPS restart file (positions,
velocities, angular velocities, box, and the tangential springs of every contact, which the
pair style's history fix stores per atom, all in binary) to the cell's temporary directory and
reads it back, with the cell's own state (``Q``, the servo's integral, the box rates);
:meth:`~LammpsCell.revert` reads it again. LAMMPS files the history under a fix ID with a
per-process counter that ``clear`` does not reset, so a plain ``clear`` + ``read_restart``
would lose every tangential spring; the cell renames the ID in the file to the one the
reading pair style gets (see :meth:`LammpsCell._restore`), and checks that it was matched.
Accept and revert both end on the file's bits, so an advance after a revert repeats the
advance before it bit for bit. Tilts beyond half a box length are
folded back (an equivalent lattice basis, ``change_box``) before a restart is written and before
an increment: LAMMPS refuses to read a box more skewed than that.

**Packing.** ``n_particles`` spheres with diameters from
:class:`~granular_ms.dem.packing.RadiusDistribution` (seeded by ``seed``), placed by random
sequential addition at solid fraction ``initial_solid_fraction``, then compressed by a servo on
each stress component (normal ones to the target mean stress, shear ones to zero; ``remap x``,
a viscous drag, particle friction ``generation_friction``), and held the same way with the
contact law's friction (``remap v``, no drag) until every component is within
``stress_tolerance`` and the unbalanced-force ratio below its limit; then under the cell's own
volumetric servo until equilibrium as above.
:attr:`LammpsCell.packing` reports the solid fraction and the coordination number.

Debian 12's LAMMPS is built without C++ exceptions: an error in a LAMMPS command ends the
process (Debian 13's raises it as a Python exception). The cell checks its input before LAMMPS
sees it; LAMMPS's log (with the error, if one
happens) is ``log.lammps`` in the cell's temporary directory, truncated at each accept.
Tested with LAMMPS 29 Sep 2021 (Debian 12) and 4 Feb 2025 (Debian 13).
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import shutil
import struct
import tempfile
import weakref
from dataclasses import dataclass

import numpy as np

from granular_ms.dem.packing import RadiusDistribution
from granular_ms.dem.params import ContactParameters, andrade2011, critical_time_step
from granular_ms.semiconcurrent.cell import CellAnswer
from granular_ms.semiconcurrent.servo import PIServo, gain_for
from granular_ms.tensors import deviator, deviatoric_strain, from_mandel, norm, trace


@dataclass(frozen=True)
class LammpsCellSettings:
    """Settings of a :class:`LammpsCell` (SI units; stresses tension positive)."""

    n_particles: int = 200
    mean_stress: float = -100e3  #: target of the packing generation (Pa, < 0)
    d50: float = 1.0e-3
    distribution: str = "uniform"
    spread: float = 1.0 / 3.0
    density: float = 2650.0
    contact: ContactParameters | None = None  #: None: andrade2011(|mean_stress|, d50, kappa)
    kappa: float = 1000.0
    dt_factor: float = 0.1
    initial_solid_fraction: float = 0.3
    generation_friction: float = 0.0
    generation_inertial_number: float = 0.05
    generation_drag: float = 0.3  #: viscous drag while generating, fraction of 2 sqrt(k_n m50)
    generation_unbalanced_limit: float = 0.02
    inertial_number: float = 1.0e-3  #: of the deviatoric drive
    inertial_limit: float = 1.0e-4  #: of the box strain rate, at the end of an increment
    agitation_limit: float = math.inf  #: of the grains' rms velocity (rattlers keep it up)
    unbalanced_limit: float = 0.01
    stress_tolerance: float = 0.01
    block_steps: int = 25
    servo_time: float = 2.0  #: time constant of the servo's proportional part, in transit times
    servo_integral_factor: float = 3.0  #: integral time / time constant
    servo_rate_factor: float = 10.0  #: servo rate limit / the drive's deviatoric rate
    max_relax_steps: int = 20000
    max_generation_steps: int = 200000
    skin: float = 0.2  #: neighbour skin, fraction of d50
    #: "reference": ``gran/hooke/history``, the dashpots per unit effective mass, exact for two
    #: spheres of d50; "pair": ``pair_style granular`` (hooke, linear_history, damping tsuji),
    #: every pair damped at the contact law's fraction of critical, as the built-in engine
    pair_damping: str = "reference"

    def __post_init__(self):
        RadiusDistribution(self.distribution, self.d50, self.spread)  # validates
        if isinstance(self.n_particles, bool) or int(self.n_particles) != self.n_particles or self.n_particles < 2:
            raise ValueError(f"LammpsCellSettings.n_particles must be an integer >= 2, found {self.n_particles!r}")
        if not (math.isfinite(self.mean_stress) and self.mean_stress < 0):
            raise ValueError("LammpsCellSettings.mean_stress must be < 0 (compression, Pa), "
                             f"found {self.mean_stress!r}")
        positive = ("d50", "density", "kappa", "dt_factor", "generation_inertial_number", "inertial_number",
                    "inertial_limit", "unbalanced_limit", "stress_tolerance", "servo_time",
                    "servo_integral_factor", "servo_rate_factor", "skin", "generation_unbalanced_limit")
        for name in positive:
            v = getattr(self, name)
            if isinstance(v, bool) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"LammpsCellSettings.{name} must be a finite number > 0, found {v!r}")
        if not 0 < self.initial_solid_fraction <= 0.35:
            raise ValueError("LammpsCellSettings.initial_solid_fraction must be in (0, 0.35] (random sequential "
                             f"addition), found {self.initial_solid_fraction!r}")
        if not self.dt_factor <= 0.3:
            raise ValueError(f"LammpsCellSettings.dt_factor must be <= 0.3, found {self.dt_factor!r}")
        if not self.agitation_limit > 0:
            raise ValueError("LammpsCellSettings.agitation_limit must be > 0 (inf: not checked), "
                             f"found {self.agitation_limit!r}")
        if self.pair_damping not in ("reference", "pair"):
            raise ValueError("LammpsCellSettings.pair_damping must be 'reference' or 'pair', "
                             f"found {self.pair_damping!r}")
        if not self.generation_friction >= 0 or not self.generation_drag >= 0:
            raise ValueError("LammpsCellSettings.generation_friction and generation_drag must be >= 0")
        for name in ("block_steps", "max_relax_steps", "max_generation_steps"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < 1:
                raise ValueError(f"LammpsCellSettings.{name} must be an integer >= 1, found {v!r}")

    def contact_law(self) -> ContactParameters:
        if self.contact is not None:
            return self.contact
        return andrade2011(abs(self.mean_stress), self.d50, kappa=self.kappa)

    def replace(self, **changes) -> "LammpsCellSettings":
        return dataclasses.replace(self, **changes)


def lammps_available() -> tuple[bool, str]:
    """Whether the ``lammps`` module imports and opens an instance (and why not)."""
    try:
        import lammps

        lammps.lammps(cmdargs=["-screen", "none", "-log", "none", "-nocite"]).close()
    except Exception as exc:  # ImportError, or OSError when liblammps.so is missing
        return False, f"the lammps Python module cannot be used ({exc}); scripts/setup installs " \
                      "python3-lammps and liblammps-dev"
    return True, ""


#: Format name of :meth:`LammpsCell.save`'s files.
CHECKPOINT_FORMAT = "granular-ms-lammps-cell"

_HISTORY_ID = re.compile(r"^NEIGH_HISTORY_HH(_DUMMY)?(\d+)$")


def _rename_history(path: str, old: int, new: int) -> None:
    """Give the contact-history fix of a LAMMPS restart file the instance number ``new``: its
    ID is stored as a length-prefixed string (int32 length with the NUL, then the bytes)."""
    def packed(n: int) -> bytes:
        name = f"NEIGH_HISTORY_HH{n}".encode() + b"\0"
        return struct.pack("i", len(name)) + name

    with open(path, "rb") as fh:
        data = fh.read()
    if packed(old) not in data:
        raise RuntimeError(f"LAMMPS cell: {path} holds no contact history NEIGH_HISTORY_HH{old}")
    with open(path, "wb") as fh:
        fh.write(data.replace(packed(old), packed(new)))


def _advance_pair_count(n: int) -> None:
    """Make this process's next ``n`` pair styles (LAMMPS numbers them per process, whichever
    instance makes them) in a LAMMPS instance of its own, so that the next one gets a number
    ``n`` higher."""
    if n <= 0:
        return
    from lammps import lammps
    from mpi4py import MPI

    lmp = lammps(comm=MPI.COMM_SELF, cmdargs=["-screen", "none", "-log", "none", "-nocite"])
    try:
        lmp.commands_list(["pair_style zero 1.0", "pair_style none"] * int(n))
    finally:
        lmp.close()


def _tsuji_alpha(e: float) -> float:
    """LAMMPS's ``damping tsuji`` coefficient α of the restitution ``e`` (its polynomial)."""
    return (1.2728 - 4.2783 * e + 11.087 * e**2 - 22.348 * e**3 + 27.467 * e**4 - 18.022 * e**5
            + 4.8218 * e**6)


def tsuji_restitution(alpha: float) -> float:
    """The restitution ``e`` in [0, 1] for which LAMMPS's ``damping tsuji`` gives the dashpot
    ``α sqrt(m* k_n)`` (bisection to the last bit; α decreases with e over [0, 1])."""
    lo, hi = 0.0, 1.0
    if not _tsuji_alpha(hi) <= alpha <= _tsuji_alpha(lo):
        raise ValueError(f"damping tsuji: α = {alpha!r} is outside [{_tsuji_alpha(hi):.4g}, {_tsuji_alpha(lo):.4g}]")
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if _tsuji_alpha(mid) > alpha:
            lo = mid
        else:
            hi = mid
    return lo if abs(_tsuji_alpha(lo) - alpha) <= abs(_tsuji_alpha(hi) - alpha) else hi


def _f(x: float) -> str:
    """A float as LAMMPS reads it back bit for bit (numpy's own repr is not a number)."""
    return repr(float(x))


def _num(x: float) -> str:
    """A float as LAMMPS reads it back bit for bit (parenthesised, for the variable parser)."""
    return f"({float(x)!r})"


def _expm_sym(e: np.ndarray) -> np.ndarray:
    w, v = np.linalg.eigh(e)
    return (v * np.exp(w)) @ v.T


def _logm_spd(b: np.ndarray) -> np.ndarray:
    w, v = np.linalg.eigh(b)
    return (v * np.log(w)) @ v.T


def _qr_positive(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``m = r t`` with ``r`` orthogonal and ``t`` upper triangular with a positive diagonal."""
    r, t = np.linalg.qr(m)
    s = np.sign(np.diag(t))
    s[s == 0] = 1.0
    return r * s, s[:, None] * t


def log_strain(h0: np.ndarray, h1: np.ndarray) -> np.ndarray:
    """``½ log(F Fᵀ)`` of ``F = h1 h0⁻¹`` (3×3)."""
    f = h1 @ np.linalg.inv(h0)
    return 0.5 * _logm_spd(f @ f.T)


def random_sequential_addition(diameters: np.ndarray, length: float, rng: np.random.Generator,
                               max_tries: int = 100000) -> np.ndarray:
    """Positions of non-overlapping spheres in a periodic cube of side ``length``, the largest
    first, each drawn uniformly until it overlaps none placed before."""
    order = np.argsort(-diameters, kind="stable")
    pos = np.empty((len(diameters), 3))
    placed = []
    for i in order:
        for _ in range(max_tries):
            x = rng.random(3) * length
            if placed:
                q = np.asarray(placed)
                d = pos[q] - x
                d -= length * np.round(d / length)
                if np.any(np.einsum("ij,ij->i", d, d) < (0.5 * (diameters[q] + diameters[i])) ** 2):
                    continue
            pos[i] = x
            placed.append(i)
            break
        else:
            raise RuntimeError(f"random sequential addition: no room for sphere {len(placed) + 1} of "
                               f"{len(diameters)} after {max_tries} tries; lower initial_solid_fraction")
    return pos


class LammpsCell:
    """A periodic LAMMPS grain cell (see the module docstring); implements
    :class:`~granular_ms.semiconcurrent.cell.GrainCell`.

    ``LammpsCell(settings, seed)`` generates and consolidates a packing;
    :meth:`from_arrays` builds a cell from given grains and box (no generation). ``comm``: an
    mpi4py communicator for LAMMPS (default ``MPI.COMM_SELF``); every method is collective over it.
    """

    def __init__(self, settings: LammpsCellSettings | None = None, seed: int = 0, comm=None,
                 _arrays: tuple | None = None, _dt: float | None = None, _saved: dict | None = None):
        from lammps import lammps
        from mpi4py import MPI

        self.settings = s = settings if settings is not None else LammpsCellSettings()
        self.seed = int(seed)
        self.comm = comm if comm is not None else MPI.COMM_SELF
        self.contact = s.contact_law()
        self.cost = float(s.n_particles)
        workdir = tempfile.mkdtemp(prefix="gms-lammps-") if self.comm.rank == 0 else None
        self.workdir = self.comm.bcast(workdir, root=0)
        self._restart = os.path.join(self.workdir, "accepted.restart")
        self._log = os.path.join(self.workdir, "log.lammps")
        self.lmp = lammps(comm=self.comm, cmdargs=["-screen", "none", "-log", self._log, "-nocite"])
        self._finalizer = weakref.finalize(self, LammpsCell._cleanup, self.lmp, self.workdir, self.comm.rank == 0)

        if _saved is not None:
            positions, diameters, h = None, _saved["diameters"], None
            _dt = float(_saved["meta"]["dt"])
        elif _arrays is None:
            rng = np.random.default_rng(self.seed)
            diameters = RadiusDistribution(s.distribution, s.d50, s.spread).sample_diameters(s.n_particles, rng)
            length = (np.sum(np.pi / 6 * diameters**3) / s.initial_solid_fraction) ** (1.0 / 3.0)
            positions = random_sequential_addition(diameters, length, rng)
            h = np.diag([length] * 3)
        else:
            positions, diameters, h = _arrays
        self.diameters = np.asarray(diameters, dtype=float)
        masses = s.density * np.pi / 6 * self.diameters**3
        self.dt = s.dt_factor * critical_time_step(self.contact.kn, self.contact.kt, float(masses.min()))
        if _dt is not None:  # given exactly (a packing of another engine)
            self.dt = float(_dt)
        m_ref = 0.5 * s.density * np.pi / 6 * s.d50**3  # effective mass of two d50 spheres
        self.gamma_n = 2 * self.contact.zeta_n * math.sqrt(self.contact.kn / m_ref)
        self.gamma_t = 2 * self.contact.zeta_t * math.sqrt(self.contact.kt / m_ref)
        self.grain_volume = float(np.sum(np.pi / 6 * self.diameters**3))
        # servo scales: the affine bulk modulus of a packing of coordination 6 at φ = 0.62
        # (p = z φ f / (π d²) with f = k_n δ, δ = −ε_v d / 3), and the time an elastic wave
        # of that modulus takes to cross the cell
        self.bulk_modulus = 6 * 0.62 * self.contact.kn / (3 * np.pi * s.d50)
        side = (self.grain_volume / 0.62) ** (1.0 / 3.0)
        self.transit_time = side / math.sqrt(self.bulk_modulus / (0.62 * s.density))
        if _saved is not None:
            self._resume(_saved)
            return
        self.center = np.asarray(h, dtype=float) @ np.full(3, 0.5)
        self._write_data(np.asarray(positions, dtype=float), np.asarray(h, dtype=float))
        self.lmp.commands_list(["units si", "atom_style sphere", "boundary p p p", "atom_modify map array",
                                f"read_data {self._data}"])
        # the cell's own state besides LAMMPS's (saved with each accept)
        self.rotation = np.eye(3)  # Q: LAMMPS frame = Q · material frame
        self._rate = np.zeros((3, 3))  # box velocity gradient of the last block
        self._lo_rate = np.zeros(3)  # rate of the box's lower corner of the last block
        self.servo = self._make_servo(s.mean_stress, drive=True)
        self.total_steps = 0
        self._define(friction=self.contact.mu)
        self._measure()
        self.packing: dict = {}
        if _arrays is None:
            self._generate()
        self.accept()

    # ------------------------------------------------------------------ construction helpers
    @classmethod
    def from_arrays(cls, positions, diameters, box, settings: LammpsCellSettings | None = None,
                    comm=None, dt: float | None = None) -> "LammpsCell":
        """A cell of the given grains (positions (n, 3), diameters (n,), m) in the box ``box``
        (3×3 upper triangular, columns the cell's edge vectors, lower corner at the origin);
        the grains start at rest, nothing is generated."""
        positions = np.asarray(positions, dtype=float)
        diameters = np.asarray(diameters, dtype=float)
        box = np.asarray(box, dtype=float)
        if positions.ndim != 2 or positions.shape[1] != 3 or diameters.shape != (len(positions),):
            raise ValueError(f"from_arrays: positions must be (n, 3) and diameters (n,), found "
                             f"{positions.shape} and {diameters.shape}")
        if box.shape != (3, 3) or np.any(np.tril(box, -1) != 0) or np.any(np.diag(box) <= 0):
            raise ValueError("from_arrays: box must be 3×3 upper triangular with a positive diagonal")
        if abs(box[0, 1]) > 0.5 * box[0, 0] or abs(box[0, 2]) > 0.5 * box[0, 0] or abs(box[1, 2]) > 0.5 * box[1, 1]:
            raise ValueError("from_arrays: tilts must be within half a box length (|xy|, |xz| <= lx/2, |yz| <= ly/2)")
        if not (np.all(np.isfinite(positions)) and np.all(diameters > 0)):
            raise ValueError("from_arrays: positions must be finite and diameters > 0")
        s = settings if settings is not None else LammpsCellSettings()
        s = s.replace(n_particles=len(positions))
        return cls(s, seed=0, comm=comm, _arrays=(positions, diameters, box), _dt=dt)

    @classmethod
    def from_periodic_cell(cls, cell, settings: LammpsCellSettings | None = None, comm=None) -> "LammpsCell":
        """The grains of a built-in :class:`~granular_ms.dem.periodic.PeriodicCell` (positions,
        diameters, cell matrix, contact law, density, time step) in a LAMMPS cell, at rest and
        without tangential springs (LAMMPS takes no contact history from outside). The cell
        matrix ``h = Q R`` (``Q`` a rotation, ``R`` upper triangular) becomes LAMMPS's box
        ``R``, the grains are turned by ``Qᵀ``, and the cell keeps ``Qᵀ`` as its rotation, so
        that drives and stresses stay in the built-in cell's frame. ``settings`` gives the rest
        (its ``contact``, ``density``, ``d50`` and ``dt_factor`` are replaced by the cell's)."""
        h = np.asarray(cell.h, dtype=float)
        q, r = _qr_positive(h)
        s = np.linalg.solve(r, (q.T @ cell.positions.T)).T  # fractional coordinates in R
        s -= np.floor(s)
        positions = s @ r.T
        diameters = 2.0 * np.asarray(cell.radius, dtype=float)
        m_min = float(np.min(cell.mass))
        dt_factor = cell.dt / critical_time_step(cell.contact.kn, cell.contact.kt, m_min)
        base = settings if settings is not None else LammpsCellSettings()
        base = base.replace(contact=cell.contact, density=float(cell.density), dt_factor=float(dt_factor),
                            n_particles=len(diameters))
        out = cls.from_arrays(positions, diameters, r, base, comm=comm, dt=float(cell.dt))
        out.rotation = q.T.copy()
        out.accept()
        return out

    def _write_data(self, positions: np.ndarray, h: np.ndarray) -> None:
        self._data = os.path.join(self.workdir, "grains.data")
        if self.comm.rank == 0:
            lines = ["granular-ms LAMMPS cell", "", f"{len(positions)} atoms", "1 atom types", "",
                     f"0 {_f(h[0, 0])} xlo xhi", f"0 {_f(h[1, 1])} ylo yhi", f"0 {_f(h[2, 2])} zlo zhi",
                     f"{_f(h[0, 1])} {_f(h[0, 2])} {_f(h[1, 2])} xy xz yz", "", "Atoms # sphere", ""]
            for i, (x, d) in enumerate(zip(positions, self.diameters)):
                lines.append(f"{i + 1} 1 {_f(d)} {_f(self.settings.density)} {_f(x[0])} {_f(x[1])} {_f(x[2])}")
            with open(self._data, "w") as fh:
                fh.write("\n".join(lines) + "\n")
        self.comm.Barrier()

    def _make_servo(self, target: float, drive: bool) -> PIServo:
        s = self.settings
        tau = s.servo_time * self.transit_time
        i_rate = s.inertial_number * s.servo_rate_factor if drive else s.generation_inertial_number
        limit = i_rate * math.sqrt(abs(target) / s.density) / s.d50
        return PIServo(gain_for(tau, self.bulk_modulus, abs(target)), scale=abs(target),
                       integral_time=s.servo_integral_factor * tau, limit=limit)

    def _define(self, friction: float, drag: float = 0.0) -> None:
        """What a restart file does not hold: the pair style's settings are re-issued too."""
        s = self.settings
        cmds = [
            "comm_modify vel yes",
            f"neighbor {_f(s.skin * s.d50)} bin",
            "neigh_modify delay 0 every 1 check yes",
            *self._pair_commands(friction),
            f"timestep {_f(self.dt)}",
            "fix integrate all nve/sphere",
            "compute stress all pressure NULL virial",
            "compute agitation all temp/deform",
            "compute contacts all contact/atom",
            "compute coordination all reduce sum c_contacts",
            "compute pairs all pair/local force p4 cutoff radius",
            "thermo_style custom step c_stress[1] c_stress[2] c_stress[3] c_agitation c_coordination",
            "thermo 0",
        ]
        if drag > 0:
            cmds.append(f"fix drag all viscous {_f(drag)}")
        self.lmp.commands_list(cmds)

    def _pair_commands(self, friction: float) -> list[str]:
        """The pair style of the contact law with particle friction ``friction`` (see
        ``LammpsCellSettings.pair_damping``)."""
        c = self.contact
        if self.settings.pair_damping == "reference":
            return [f"pair_style gran/hooke/history {_f(c.kn)} {_f(c.kt)} {_f(self.gamma_n)} {_f(self.gamma_t)} "
                    f"{_f(friction)} 1", "pair_coeff * *"]
        # tsuji: η_n = α sqrt(m* k_n), α from the restitution e given; the built-in law has α = 2 ζ_n,
        # and η_t = x η_n with x = ζ_t sqrt(k_t) / (ζ_n sqrt(k_n))
        if not c.zeta_n > 0:
            raise ValueError("LammpsCellSettings.pair_damping = 'pair' needs a contact law with zeta_n > 0")
        x = c.zeta_t * math.sqrt(c.kt) / (c.zeta_n * math.sqrt(c.kn))
        return ["pair_style granular",
                f"pair_coeff * * hooke {_f(c.kn)} {_f(tsuji_restitution(2.0 * c.zeta_n))} "
                f"tangential linear_history {_f(c.kt)} {_f(x)} {_f(friction)} damping tsuji"]

    @staticmethod
    def _cleanup(lmp, workdir, root):
        try:
            lmp.close()
        finally:
            if root:
                shutil.rmtree(workdir, ignore_errors=True)

    def close(self) -> None:
        """End the LAMMPS instance and remove the temporary directory."""
        self._finalizer()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ measures
    def box(self) -> np.ndarray:
        """The box matrix h (columns the edge vectors), m."""
        lo, hi, xy, yz, xz, _, _ = self.lmp.extract_box()
        return np.array([[hi[0] - lo[0], xy, xz], [0.0, hi[1] - lo[1], yz], [0.0, 0.0, hi[2] - lo[2]]])

    def _box_lo(self) -> np.ndarray:
        return np.array(self.lmp.extract_box()[0])

    def volume(self) -> float:
        return float(np.prod(np.diag(self.box())))

    def _measure(self) -> None:
        """Forces, virial and computes of the current state (a zero-step run)."""
        self.lmp.command("run 0 post no")

    def stress_lammps(self) -> np.ndarray:
        """Love–Weber stress of the contacts in LAMMPS's frame (3×3, Pa, tension positive)."""
        from lammps import LMP_STYLE_GLOBAL, LMP_TYPE_VECTOR

        v = self.lmp.numpy.extract_compute("stress", LMP_STYLE_GLOBAL, LMP_TYPE_VECTOR)
        pxx, pyy, pzz, pxy, pxz, pyz = (float(x) for x in v[:6])
        return -np.array([[pxx, pxy, pxz], [pxy, pyy, pyz], [pxz, pyz, pzz]])

    def stress(self) -> np.ndarray:
        """Love–Weber stress in the material frame of the drives (3×3, Pa, tension positive)."""
        q = self.rotation
        return q.T @ self.stress_lammps() @ q

    def mean_stress(self) -> float:
        return float(np.trace(self.stress_lammps()) / 3.0)

    def friction(self) -> float:
        sig = self.stress_lammps()
        p = np.trace(sig) / 3.0
        q = math.sqrt(1.5) * float(norm(deviator(sig)))
        return float(-q / p) if p < 0 else float("nan")

    def _sum(self, *values: float) -> np.ndarray:
        local = np.array(values, dtype=float)
        if self.comm.size == 1:
            return local
        from mpi4py import MPI

        out = np.empty_like(local)
        self.comm.Allreduce(local, out, op=MPI.SUM)
        return out

    def unbalanced_force_ratio(self) -> float:
        """Mean resultant force per grain over the mean contact-force magnitude (0 without contacts)."""
        from lammps import LMP_SIZE_ROWS, LMP_STYLE_LOCAL, LMP_TYPE_ARRAY

        nlocal = self.lmp.extract_global("nlocal")
        f = self.lmp.numpy.extract_atom("f")[:nlocal]
        rows = int(self.lmp.extract_compute("pairs", LMP_STYLE_LOCAL, LMP_SIZE_ROWS) or 0)
        fc_sum = 0.0
        if rows > 0:
            a = self.lmp.numpy.extract_compute("pairs", LMP_STYLE_LOCAL, LMP_TYPE_ARRAY)
            fc_sum = float(np.sum(np.hypot(a[:, 0], a[:, 1])))
        fsum, n, csum, nc = self._sum(float(np.sum(np.linalg.norm(f, axis=1))), nlocal, fc_sum, rows)
        if nc == 0 or csum == 0:
            return 0.0
        return float((fsum / n) / (csum / nc))

    def coordination_number(self) -> float:
        """Mean number of contacts per grain (all grains, rattlers included)."""
        from lammps import LMP_STYLE_GLOBAL, LMP_TYPE_SCALAR

        return float(self.lmp.extract_compute("coordination", LMP_STYLE_GLOBAL, LMP_TYPE_SCALAR)) / len(self.diameters)

    def solid_fraction(self) -> float:
        return self.grain_volume / self.volume()

    def _agitation_velocity(self) -> float:
        """Mass-weighted rms velocity about LAMMPS's streaming profile (m/s)."""
        from lammps import LMP_STYLE_GLOBAL, LMP_TYPE_SCALAR

        t = float(self.lmp.extract_compute("agitation", LMP_STYLE_GLOBAL, LMP_TYPE_SCALAR))
        n = len(self.diameters)
        total_mass = self.settings.density * self.grain_volume
        return math.sqrt(max(0.0, (3 * n - 3) * self.lmp.extract_global("boltz") * t / total_mass))

    def inertial_numbers(self) -> tuple[float, float]:
        """(from the box strain rate, from the agitation) at the current mean stress."""
        p = self.mean_stress()
        if not p < 0:
            return float("inf"), float("inf")
        s = self.settings
        root = math.sqrt(s.density / -p)
        rate = float(np.max(np.abs(np.linalg.eigvalsh(0.5 * (self._rate + self._rate.T)))))
        return rate * s.d50 * root, self._agitation_velocity() * root

    def state_report(self) -> dict:
        i_rate, i_agit = self.inertial_numbers()
        return {"mean_stress": self.mean_stress(), "mu": self.friction(),
                "inertial_number": i_rate, "inertial_agitation": i_agit,
                "unbalanced": self.unbalanced_force_ratio(), "coordination": self.coordination_number(),
                "solid_fraction": self.solid_fraction()}

    # ------------------------------------------------------------------ driving
    def _run_block(self, target: np.ndarray, steps: int, remap: str = "v") -> None:
        """Run ``steps`` steps while the box goes linearly to ``target`` (upper triangular),
        its centre fixed; adds the change of the affine velocity field to the grains."""
        h = self.box()
        lo = self._box_lo()
        span = steps * self.dt
        rate = (target - h) @ np.linalg.inv(h) / span
        rate = np.triu(rate)
        new_lo = self.center - 0.5 * target @ np.ones(3)  # the centre lo + h (½, ½, ½) stays
        lo_rate = (new_lo - lo) / span
        if remap == "v":
            d_rate, d_lo = rate - self._rate, lo_rate - self._lo_rate
            if np.any(d_rate != 0) or np.any(d_lo != 0):
                cmds = []
                for k, comp in enumerate(("vx", "vy", "vz")):
                    expr = f"{comp}+{_num(d_lo[k])}" + "".join(
                        f"+{_num(d_rate[k, j])}*({ax}-{_num(lo[j])})" for j, ax in enumerate("xyz") if j >= k)
                    cmds += [f"variable gms_{comp} atom {expr}", f"set group all {comp} v_gms_{comp}"]
                self.lmp.commands_list(cmds)
            self._rate, self._lo_rate = rate, lo_rate
        else:
            self._rate, self._lo_rate = np.zeros((3, 3)), np.zeros(3)
        hi = new_lo + np.diag(target)
        # the fix lives for one run only: a later run (even of 0 steps) must not see its targets
        self.lmp.commands_list([
            f"fix deform all deform 1 x final {_f(new_lo[0])} {_f(hi[0])} y final {_f(new_lo[1])} {_f(hi[1])} "
            f"z final {_f(new_lo[2])} {_f(hi[2])} xy final {_f(target[0, 1])} xz final {_f(target[0, 2])} "
            f"yz final {_f(target[1, 2])} remap {remap} flip no units box",
            f"run {int(steps)} post no",
            "unfix deform",
        ])
        self.total_steps += int(steps)

    def _servo_block(self, target: float, steps: int, shape: np.ndarray | None = None,
                     volumetric: float = 0.0, remap: str = "v") -> float:
        """One block: the servo's volumetric rate from the current mean stress; the box goes to
        ``exp(volumetric_total / 3) · shape`` (``shape`` None: the current box). Returns the
        new accumulated volumetric log strain."""
        span = steps * self.dt
        rate = self.servo(self.mean_stress(), target, span)
        volumetric += rate * span
        if shape is None:
            goal = math.exp(rate * span / 3.0) * self.box()
        else:
            goal = math.exp(volumetric / 3.0) * shape
        self._run_block(goal, steps, remap=remap)
        return volumetric

    def _equilibrium(self, target: float, unbalanced_limit: float) -> tuple[bool, dict]:
        rep = self.state_report()
        s = self.settings
        ok = (abs(rep["mean_stress"] - target) <= s.stress_tolerance * abs(target)
              and rep["unbalanced"] <= unbalanced_limit and rep["inertial_number"] <= s.inertial_limit
              and rep["inertial_agitation"] <= s.agitation_limit)
        return ok, rep

    def _relax(self, target: float, max_steps: int, unbalanced_limit: float,
               remap: str = "v") -> tuple[bool, dict, int]:
        steps = 0
        while True:
            ok, rep = self._equilibrium(target, unbalanced_limit)
            if ok or steps >= max_steps:
                return ok, rep, steps
            self._servo_block(target, self.settings.block_steps, remap=remap)
            steps += self.settings.block_steps

    def _generate(self) -> None:
        """Compress the random cloud to the target stress, then hold it there with the contact
        law's friction until equilibrium (see the module docstring). Each stress component has
        a servo of its own (normal ones to the target mean stress, shear ones to zero), so the
        packing ends isotropic within ``stress_tolerance``."""
        s = self.settings
        target = s.mean_stress
        m50 = s.density * np.pi / 6 * s.d50**3
        drag = s.generation_drag * 2 * math.sqrt(self.contact.kn * m50)
        self.lmp.commands_list(self._pair_commands(s.generation_friction))
        if drag > 0:
            self.lmp.command(f"fix drag all viscous {_f(drag)}")
        servos = [self._make_servo(target, drive=False) for _ in range(6)]
        compaction = self._stress_hold(servos, target, s.generation_unbalanced_limit, remap="x",
                                       what="reach the target stress")
        if drag > 0:
            self.lmp.command("unfix drag")
        self.lmp.commands_list(self._pair_commands(self.contact.mu))
        servos = [self._make_servo(target, drive=True) for _ in range(6)]
        held = self._stress_hold(servos, target, s.unbalanced_limit, remap="v", what="settle")
        self._rate_settle(target)
        self.packing = {**self.state_report(), "compaction_steps": compaction, "hold_steps": held, "dt": self.dt}

    def _stress_hold(self, servos, target: float, unbalanced_limit: float, remap: str, what: str) -> int:
        """Servo every stress component (normal ones to ``target``, shear ones to 0) until each
        is within ``stress_tolerance |target|`` and the unbalanced-force ratio is below the limit."""
        s = self.settings
        goal = np.diag([target] * 3)
        steps, span = 0, s.block_steps * self.dt
        pairs = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))
        while True:
            sig = self.stress_lammps()
            unbalanced = self.unbalanced_force_ratio()
            if np.abs(sig - goal).max() <= s.stress_tolerance * abs(target) and unbalanced <= unbalanced_limit:
                return steps
            if steps >= s.max_generation_steps:
                raise RuntimeError(f"LAMMPS cell (seed {self.seed}): the packing did not {what} within "
                                   f"{s.max_generation_steps} steps (stress {np.diag(sig)} Pa, target {target:g}, "
                                   f"unbalanced {unbalanced:.3g})")
            rate = np.zeros((3, 3))
            for servo, (i, j) in zip(servos, pairs):
                d = servo(sig[i, j], goal[i, j], span)
                rate[min(i, j), max(i, j)] = d if i == j else 2.0 * d  # simple shear: L_ij = 2 D_ij
            self._run_block((np.eye(3) + rate * span) @ self.box(), s.block_steps, remap=remap)
            steps += s.block_steps

    def _rate_settle(self, target: float) -> None:
        """A few blocks under the cell's own (volumetric) servo, whose rate starts from zero."""
        self.servo = self._make_servo(target, drive=True)
        self._relax(target, self.settings.max_relax_steps, self.settings.unbalanced_limit)

    def _fold_box(self) -> None:
        """Fold tilts beyond half a box length back (an equivalent lattice basis)."""
        h = self.box()
        lx, ly = h[0, 0], h[1, 1]
        xy, xz, yz = h[0, 1], h[0, 2], h[1, 2]
        if abs(xy) <= 0.5 * lx and abs(xz) <= 0.5 * lx and abs(yz) <= 0.5 * ly:
            return
        k = round(yz / ly)
        yz, xz = yz - k * ly, xz - k * xy
        xy -= round(xy / lx) * lx
        xz -= round(xz / lx) * lx
        self.lmp.command(f"change_box all xy final {_f(xy)} xz final {_f(xz)} yz final {_f(yz)} units box")
        # the box's corner stays; its centre, which the blocks hold, moves with the new basis
        self.center = self._box_lo() + self.box() @ np.full(3, 0.5)
        self._measure()

    def advance(self, deviatoric_increment, mean_stress: float) -> CellAnswer:
        e = np.asarray(deviatoric_increment, dtype=float)
        if e.shape == (3, 3):
            e = 0.5 * (e + e.T)
        elif e.shape == (6,):
            e = from_mandel(e)
        else:
            raise ValueError("LammpsCell.advance: the increment must be a Mandel 6-vector or 3×3, "
                             f"found shape {e.shape}")
        if not np.all(np.isfinite(e)):
            raise ValueError("LammpsCell.advance: the increment must be finite")
        if abs(float(trace(e))) > 1e-9 * max(float(np.abs(e).max()), 1e-300):
            raise ValueError(f"LammpsCell.advance: the increment must be deviatoric (trace {float(trace(e)):.3g})")
        target = float(mean_stress)
        if not (math.isfinite(target) and target < 0):
            raise ValueError(f"LammpsCell.advance: mean_stress must be < 0 (compression, Pa), found {mean_stress!r}")
        e = e - np.trace(e) / 3.0 * np.eye(3)
        s = self.settings
        self.servo.limit = self._make_servo(target, drive=True).limit
        self._fold_box()
        h0 = self.box()
        e_lmp = self.rotation @ e @ self.rotation.T
        es = float(deviatoric_strain(e))
        rate = s.inertial_number * math.sqrt(abs(target) / s.density) / s.d50
        n_blocks = math.ceil(es / rate / (s.block_steps * self.dt)) if es > 0 else 0
        start = self.total_steps
        volumetric = 0.0
        spin = np.eye(3)
        for k in range(1, n_blocks + 1):
            spin, shape = _qr_positive(_expm_sym(k / n_blocks * e_lmp) @ h0)
            volumetric = self._servo_block(target, s.block_steps, shape=shape, volumetric=volumetric)
        drive_steps = self.total_steps - start
        self.servo.reset()  # its integral held the dilatancy rate of the shear, which has stopped
        ok, rep, relax_steps = self._relax(target, s.max_relax_steps, s.unbalanced_limit)
        self.rotation = spin.T @ self.rotation
        strain = log_strain(h0, self.box())
        return CellAnswer(mu=rep["mu"], eps_v=float(trace(strain)), eps_s=float(deviatoric_strain(strain)),
                          converged=bool(ok),
                          info={**rep, "steps": drive_steps + relax_steps, "drive_steps": drive_steps,
                                "relax_steps": relax_steps, "target": target})

    # ------------------------------------------------------------------ accepted state
    def _own_state(self) -> dict:
        return {"rotation": self.rotation.copy(), "rate": self._rate.copy(), "lo_rate": self._lo_rate.copy(),
                "center": self.center.copy(),
                "servo": self.servo.state(), "servo_limit": self.servo.limit, "total_steps": self.total_steps}

    def _history_instance(self) -> int | None:
        """The number in the ID of the pair style's contact-history fix (``NEIGH_HISTORY_HH<n>``,
        ``NEIGH_HISTORY_HH_DUMMY<n>`` before the first run); None for ``pair_style granular``,
        whose history fix has one fixed ID."""
        if self.settings.pair_damping == "pair":
            return None
        found = [m for i in self.lmp.available_ids("fix") if (m := _HISTORY_ID.match(i))]
        if len(found) != 1:
            raise RuntimeError(f"LAMMPS cell: expected one contact-history fix, found {[m.group(0) for m in found]}")
        return int(found[0].group(2))

    def _restore(self) -> None:
        """Read the accepted restart file back. LAMMPS files the contact history under the ID of
        the pair style's history fix, which embeds a per-process instance counter that ``clear``
        does not reset: read as it is, a new pair style would not recognise its history and
        every tangential spring would start from zero. So the file is read once to learn the
        number its pair style gets, the ID in the file is changed to the number the next one
        will get, and the file is read again."""
        self.lmp.commands_list(["clear", f"read_restart {self._restart}"])
        if self.settings.pair_damping == "pair":  # NEIGH_HISTORY_GRANULAR: one ID, nothing to rename
            self._settle_restored()
            return
        upcoming = self._history_instance() + 1
        if self.comm.size > 1:  # the counter is per process: the ranks may have made other cells
            from mpi4py import MPI

            target = self.comm.allreduce(upcoming, op=MPI.MAX)
            _advance_pair_count(target - upcoming)
            upcoming = target
        if self.comm.rank == 0:
            _rename_history(self._restart, self._accepted["history"], upcoming)
        self.comm.Barrier()
        self._accepted["history"] = upcoming
        self.lmp.commands_list(["clear", f"read_restart {self._restart}"])
        if self._history_instance() != upcoming:
            raise RuntimeError("LAMMPS cell: the contact history of the restart file was not matched")
        self._settle_restored()

    def _settle_restored(self) -> None:
        """The rest of :meth:`_restore`: the settings a restart file does not hold, the cell's own state."""
        self._define(friction=self.contact.mu)
        st = self._accepted
        self.rotation, self._rate, self._lo_rate = st["rotation"].copy(), st["rate"].copy(), st["lo_rate"].copy()
        self.center = st["center"].copy()
        self.servo.restore(st["servo"])
        self.servo.limit = st["servo_limit"]
        self.total_steps = st["total_steps"]
        self._measure()

    # ------------------------------------------------------------------ checkpoints
    def save(self, path: str | os.PathLike) -> str:
        """Write the accepted state to ``path`` (one ``.npz``, format :data:`CHECKPOINT_FORMAT`,
        written atomically; collective): the accepted LAMMPS restart file as the cell last read
        it, the cell's own state (``Q``, servo, box rates), its settings, grains and time step.
        :meth:`load` goes on from it as this cell goes on after its last accept."""
        import json

        from granular_ms.atomic import atomic_write
        from granular_ms.npzformat import save_npz

        if self.comm.rank == 0:
            with open(self._restart, "rb") as fh:
                restart = np.frombuffer(fh.read(), dtype=np.uint8)
            st = self._accepted
            own = {"rotation": st["rotation"].tolist(), "rate": st["rate"].tolist(),
                   "lo_rate": st["lo_rate"].tolist(), "center": st["center"].tolist(),
                   "servo": st["servo"], "servo_limit": st["servo_limit"], "total_steps": st["total_steps"],
                   "history": st["history"]}
            settings = dataclasses.asdict(self.settings)
            meta = {"settings": settings, "seed": self.seed, "dt": self.dt, "packing": self.packing, "own": own}
            data = {"format": np.array(CHECKPOINT_FORMAT), "format_version": np.array(1),
                    "restart": restart, "diameters": self.diameters, "meta": np.array(json.dumps(meta))}
            atomic_write(path, lambda fh: save_npz(fh, data))
        self.comm.Barrier()
        return str(path)

    @classmethod
    def load(cls, path: str | os.PathLike, comm=None) -> "LammpsCell":
        """The cell saved by :meth:`save` at ``path`` in a new LAMMPS instance on ``comm``
        (default ``COMM_SELF``). On as many ranks as the saved cell, it goes on bit for bit
        (the accepted state is always the file read back, see the module docstring)."""
        import json

        from mpi4py import MPI

        from granular_ms.dem.checkpoint import CheckpointError
        from granular_ms.npzformat import open_npz

        comm = comm if comm is not None else MPI.COMM_SELF
        payload = None
        if comm.rank == 0:
            where = f"LAMMPS cell checkpoint {path}"
            try:
                with open_npz(path, where, CheckpointError) as npz:
                    if "format" not in npz.files or npz.scalar("format", str) != CHECKPOINT_FORMAT:
                        raise CheckpointError(f"{where}: not a {CHECKPOINT_FORMAT} file")
                    meta = json.loads(npz.scalar("meta", str))
                    payload = {"restart": np.asarray(npz["restart"], dtype=np.uint8).tobytes(),
                               "diameters": np.asarray(npz["diameters"], dtype=float), "meta": meta}
            except CheckpointError as exc:
                payload = exc
        payload = comm.bcast(payload, root=0)
        if isinstance(payload, Exception):
            raise payload
        meta = payload["meta"]
        settings = dict(meta["settings"])
        if settings.get("contact") is not None:
            settings["contact"] = ContactParameters.from_dict(settings["contact"])
        return cls(LammpsCellSettings(**settings), seed=int(meta["seed"]), comm=comm, _saved=payload)

    def _resume(self, saved: dict) -> None:
        """The rest of ``__init__`` for :meth:`load`."""
        meta = saved["meta"]
        self.packing = dict(meta["packing"])
        if self.comm.rank == 0:
            with open(self._restart, "wb") as fh:
                fh.write(saved["restart"])
        self.comm.Barrier()
        own = meta["own"]
        self.servo = self._make_servo(self.settings.mean_stress, drive=True)
        self._accepted = {"rotation": np.array(own["rotation"]), "rate": np.array(own["rate"]),
                          "lo_rate": np.array(own["lo_rate"]), "center": np.array(own["center"]),
                          "servo": dict(own["servo"]), "servo_limit": float(own["servo_limit"]),
                          "total_steps": int(own["total_steps"]),
                          "history": None if own["history"] is None else int(own["history"])}
        self._restore()

    def accept(self) -> None:
        self._fold_box()
        self.lmp.commands_list([f"log {self._log}", f"write_restart {self._restart}"])
        self._accepted = {**self._own_state(), "history": self._history_instance()}
        self._restore()

    def revert(self) -> None:
        self._restore()


__all__ = ["CHECKPOINT_FORMAT", "LammpsCell", "LammpsCellSettings", "lammps_available", "log_strain",
           "random_sequential_addition"]
