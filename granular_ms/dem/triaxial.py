"""Quasi-static triaxial compression of a polydisperse sphere packing between six walls.

Protocol (z is the axial direction; stresses tension positive, σ_c given as a magnitude):

1. **Cloud**: ``n`` spheres on a jittered lattice (:func:`~granular_ms.dem.packing.loose_packing`).
2. **Isotropic consolidation**: all six walls servo-controlled to ``σ_c``, with the particle
   friction lowered to ``consolidation_friction`` (0 gives the densest packing) and local
   damping ``local_damping_consolidation``; wall speeds capped by the strain rate of inertial
   number ``consolidation_inertial_number``, until every wall stress is within
   ``compaction_stress_tolerance`` of σ_c and the unbalanced-force ratio is below
   ``compaction_unbalanced_tolerance`` (a frictionless packing keeps creeping, so this first
   criterion is looser). Then friction is set to the contact law's ``μ_p`` and the sample is
   held until every wall stress is within ``stress_tolerance`` of σ_c and the unbalanced-force
   ratio is below ``unbalanced_tolerance``. This state is the **reference stage** (stage 0).
   **Elastic probe**: a copy of it is probed with small strain increments of amplitude
   ``probe_strain`` and half of it (:mod:`granular_ms.dem.probe`; 0 = no probe), which gives the
   packing's K, G, E and ν; the shearing starts from the unprobed state.
3. **Shearing**: the z walls approach each other at a constant axial strain rate
   ``ε̇ = I · sqrt(σ_c / ρ) / d50`` (``I = inertial_number``), the four lateral walls stay
   servo-controlled at σ_c; until the axial strain ``(L_z0 − L_z) / L_z0`` reaches
   ``axial_strain``. A snapshot is written every ``snapshot_spacing`` of axial strain.

**Quasi-static control.** No density scaling: the grains keep their density ``ρ`` and the
strain rate follows from the inertial number ``I = ε̇ d50 sqrt(ρ / |p|)``, the dimensionless
number that decides quasi-staticity (its value, not the physical rate, matters; the number of
steps to a given strain is ``∝ sqrt(κ) / I`` whatever ``ρ``). Cundall's local damping
(``-α |F| sign(v)``, α = ``local_damping_shear`` while shearing) removes kinetic energy without
a viscous drag. Every block records the measured inertial number (largest wall strain rate)
and the unbalanced-force ratio (mean resultant force per particle / mean contact force); the
run reports their extremes, and ``quasi_static`` is false (with a warning) when, while
shearing, the inertial number exceeded :data:`QUASI_STATIC_INERTIAL` or the unbalanced-force
ratio :data:`QUASI_STATIC_UNBALANCED`.

**Degenerate samples** are refused: fewer than
:data:`~granular_ms.config_keys.MIN_PARTICLES` spheres (by the configuration), and a
consolidated packing whose mean coordination is below :data:`MIN_COORDINATION`
(:class:`~granular_ms.errors.ComputationError`).

**Output** (directory ``out``): ``snapshot_NNNN.npz`` (grain-scale format, stage 0 = start of
shearing), ``history.csv`` (one row per block: step, time, phase, box, outward wall pushes (N), wall
stresses (Pa), box strains ``eps_aa = L_a / L_a0 − 1`` and ``eps_v = V / V0 − 1`` (finite,
from the walls; tension positive), ``p``, ``q``, ``μ``, unbalanced force, inertial number,
coordination, solid fraction, kinetic energy),
``checkpoint.npz`` (rewritten at every snapshot, every ``checkpoint_blocks`` blocks of
consolidation, and at the first block end after ``checkpoint_seconds`` (an argument of
:class:`TriaxialRun`, ``--checkpoint-every``, default 300) of wall time since the
last one, whichever comes first) and ``run.json`` (``n_particles``, ``steps``, ``consolidation_steps``,
``shear_steps``, ``dt``, ``wall_time_s``, ``particle_steps_per_s`` = n × steps / wall time,
``peak_q`` (Pa), ``peak_mu``, ``axial_strain_at_peak_q``, ``final_mu``, ``final_eps_v``,
``max_inertial_number`` and ``max_unbalanced_force`` over the shearing blocks,
``final_unbalanced_force``, ``quasi_static`` and its limits, the consolidated state,
``elastic_probe`` (K, G, E, ν, the increments, unbalanced forces and amplitudes of the probes;
None without a probe), the contact law and the configuration). :meth:`TriaxialRun.resume`
checks the checkpoint (a damaged, edited or NaN state is refused, naming the key) and continues
from it; it
gives bit-identical results: blocks are scheduled on absolute step numbers and the engine is
serial (one rank), hence deterministic for a seed.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granular_ms import interrupts, tensors
from granular_ms.atomic import atomic_write
from granular_ms.csvformat import csv_number
from granular_ms.dem.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from granular_ms.dem.engine import Engine, stable_time_step
from granular_ms.dem.packing import RadiusDistribution, loose_packing
from granular_ms.dem.params import parameter_set
from granular_ms.dem.snapshots import engine_snapshot
from granular_ms.dem.walls import box_lengths, wall_areas, wall_pushes
from granular_ms.errors import ComputationError, InputError

log = logging.getLogger(__name__)

LATERAL_WALLS = (0, 1, 2, 3)
AXIAL_WALLS = (4, 5)
CHECKPOINT = "checkpoint.npz"
#: Wall time (s) after which a checkpoint is written at the next block end, whatever the steps.
CHECKPOINT_SECONDS = 300.0
#: Below this mean coordination (contacts per sphere, wall contacts included) a consolidated
#: packing is not mechanically stable: isostatic packings of frictional spheres have 4 (d + 1)
#: contacts per load-bearing sphere, frictionless ones 6 (2d), and even with 10–15 % rattlers
#: counted as zero a stable packing keeps above 3.4 (Agnolin & Roux 2007).
MIN_COORDINATION = 3.0
#: Shearing is flagged as not quasi-static above these (inertial number: the quasi-static
#: regime of dense granular flow is I < 1e-2, GDR MiDi 2004; unbalanced-force ratio: 5 %).
QUASI_STATIC_INERTIAL = 1e-2
QUASI_STATIC_UNBALANCED = 0.05
HISTORY = "history.csv"
RUN_JSON = "run.json"


@dataclass
class TriaxialConfig:
    """Settings of a triaxial run (SI units; ``confining`` is the magnitude of σ_c)."""

    n_particles: int = 1800
    confining: float = 170e3
    axial_strain: float = 0.2
    seed: int = 0
    distribution: str = "uniform"
    d50: float = 1.0e-3
    spread: float = 1.0 / 3.0
    aspect: float = 1.0
    density: float = 2650.0
    parameter_set: str = "andrade2011"
    kappa: float = 1000.0
    dt_factor: float = 0.1
    inertial_number: float = 1.0e-3
    consolidation_inertial_number: float = 1.0e-2
    consolidation_friction: float = 0.0
    local_damping_consolidation: float = 0.7
    local_damping_shear: float = 0.1
    stress_tolerance: float = 0.005
    unbalanced_tolerance: float = 0.005
    compaction_stress_tolerance: float = 0.01
    compaction_unbalanced_tolerance: float = 0.02
    servo_gain: float = 0.1
    servo_integral_steps: float = 1000.0
    lateral_speed_factor: float = 5.0
    snapshot_spacing: float = 0.01
    block_steps: int = 1000
    checkpoint_blocks: int = 50
    max_consolidation_steps: int = 2_000_000
    probe_strain: float = 1.0e-4

    def __post_init__(self):
        from granular_ms.config_keys import DEM_TRIAXIAL
        from granular_ms.validation import check_fields

        check_fields(self, DEM_TRIAXIAL, "dem triaxial")
        if self.axial_strain > 0 and self.snapshot_spacing > self.axial_strain:
            raise InputError(f"[dem triaxial] snapshot_spacing = {self.snapshot_spacing!r}: must be <= "
                             f"axial_strain = {self.axial_strain!r} (no stage would be recorded)")
        RadiusDistribution(self.distribution, self.d50, self.spread)  # validates

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "TriaxialConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise InputError(f"[dem triaxial] {sorted(unknown)[0]}: unknown key; allowed: {', '.join(sorted(names))}")
        return cls(**d)

    def contact(self, local_damping: float = 0.0):
        return parameter_set(self.parameter_set, self.confining, self.d50, kappa=self.kappa,
                             local_damping=local_damping)

    def radius_distribution(self) -> RadiusDistribution:
        return RadiusDistribution(self.distribution, self.d50, self.spread)

    def probe_settings(self):
        """The elastic probes of the consolidated state (amplitudes ``probe_strain`` and half of
        it), or None when ``probe_strain`` is 0."""
        from granular_ms.dem.probe import ProbeSettings

        if self.probe_strain == 0:
            return None
        return ProbeSettings(amplitudes=(self.probe_strain, 0.5 * self.probe_strain),
                             rate=self.strain_rate(), local_damping=self.local_damping_consolidation)

    def strain_rate(self, stress: float | None = None) -> float:
        """Axial strain rate (1/s) of inertial number ``I`` at stress ``σ_c``."""
        s = self.confining if stress is None else stress
        return self.inertial_number * math.sqrt(s / self.density) / self.d50


HISTORY_COLUMNS = (
    "phase", "step", "time", "axial_strain",
    "xmin", "xmax", "ymin", "ymax", "zmin", "zmax",
    "push_x-", "push_x+", "push_y-", "push_y+", "push_z-", "push_z+",
    "sxx", "syy", "szz", "p", "q", "mu", "eps_xx", "eps_yy", "eps_zz", "eps_v",
    "unbalanced", "inertial", "coordination", "solid_fraction", "kinetic_energy",
)


PHASES = ("compaction", "friction", "shear", "done")


def write_history(path: str | Path, rows) -> Path:
    """Write ``history.csv``: the :data:`HISTORY_COLUMNS` of each row, floats as
    :func:`~granular_ms.csvformat.csv_number` writes them (NaN as ``nan``)."""
    def write(fh):
        w = csv.DictWriter(fh, fieldnames=HISTORY_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for row in rows:
            w.writerow({k: csv_number(v) if isinstance(v, float) else v for k, v in row.items()})
    return atomic_write(path, write, text=True)


def unstable_packing(engine: Engine) -> str | None:
    """Why ``engine``'s packing is no sample to shear (mean coordination, wall contacts
    included, below :data:`MIN_COORDINATION`), or None."""
    coordination = engine.coordination_number(with_walls=True)
    if coordination >= MIN_COORDINATION:
        return None
    return (f"the consolidated packing of {engine.n} spheres has a mean coordination of "
            f"{coordination:.2f} contacts per sphere (walls included), below the "
            f"{MIN_COORDINATION:g} of a mechanically stable packing: it is no sample to shear; "
            "use more particles (1800 in the paper) or a denser consolidation")


def _protocol_state(info: dict, arrays: dict, engine: Engine, where: str) -> dict:
    """The protocol state of a checkpoint's ``info``, each key checked (type, range, shape)."""
    import numbers

    def need(key, ok, what):
        if key not in info:
            raise CheckpointError(f"{where}: missing key {key!r}")
        if not ok(info[key]):
            raise CheckpointError(f"{where}: key {key!r} must be {what}, found {info[key]!r:.80}")
        return info[key]

    def count(v):
        return isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= engine.step_count

    def seconds(v):
        return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v) and v >= 0

    def box(v):
        return v is None or (isinstance(v, list) and np.shape(v) in ((3,), (6,))
                             and all(isinstance(x, numbers.Real) and math.isfinite(x) for x in v))

    state = {
        "config": need("config", lambda v: isinstance(v, dict), "a table"),
        "phase": need("phase", lambda v: v in PHASES, f"one of {', '.join(PHASES)}"),
        "history": need("history", lambda v: isinstance(v, list) and all(isinstance(r, dict) for r in v),
                        "a list of rows"),
        "stage": need("stage", lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0,
                      "an integer >= 0"),
        "shear_start_step": need("shear_start_step", count, "a step number <= the engine's step count"),
        "wall_time": need("wall_time", seconds, "a number of seconds >= 0"),
        "kernel_time": need("kernel_time", seconds, "a number of seconds >= 0"),
        "consolidation_steps": need("consolidation_steps", count, "a step number <= the engine's step count"),
        "snapshots": need("snapshots", lambda v: isinstance(v, list) and all(isinstance(x, str) for x in v),
                          "a list of file names"),
        "_last_step": need("last_step", lambda v: v is None or count(v), "a step number or null"),
    }
    L0 = need("L0", box, "null or 3 finite lengths")
    last_box = need("last_box", box, "null or 6 finite wall positions")
    state["L0"] = None if L0 is None else np.array(L0, float)
    state["_last_box"] = None if last_box is None else np.array(last_box, float)
    if state["phase"] in ("shear", "done"):
        if state["L0"] is None or "pos_ref" not in arrays:
            raise CheckpointError(f"{where}: phase {state['phase']!r} needs key 'L0' and array 'extra/pos_ref'")
        if arrays["pos_ref"].shape != (engine.n, 3):
            raise CheckpointError(f"{where}: array 'extra/pos_ref' has shape {arrays['pos_ref'].shape}, "
                                  f"expected ({engine.n}, 3)")
    for i, row in enumerate(state["history"]):
        for key, value in row.items():
            if isinstance(value, float) and math.isinf(value):
                raise CheckpointError(f"{where}: key 'history' row {i}: {key} is infinite")
    state["pos_ref"] = arrays.get("pos_ref")
    return state


class TriaxialRun:
    """A configured triaxial test; :meth:`run` executes it (or what is left of it) and returns
    the summary that is also written to ``out/run.json``.

    Use :meth:`resume` to continue from ``out/checkpoint.npz``.
    """

    def __init__(self, config: TriaxialConfig, out: str | Path | None = None, progress: bool = False,
                 checkpoint_seconds: float = CHECKPOINT_SECONDS):
        self.config = config
        self.checkpoint_seconds = checkpoint_seconds
        self._checkpoint_time = time.monotonic()
        self.out = Path(out) if out is not None else None
        self.progress = progress
        self.engine: Engine | None = None
        self.phase = "new"  # new -> compaction -> friction -> shear -> done
        self.history: list[dict] = []
        self.stage = 0
        self.shear_start_step = 0
        self.L0 = None
        self.pos_ref = None
        self.wall_time = 0.0
        self.kernel_time = 0.0
        self.consolidation_steps = 0
        self.snapshots: list[str] = []
        self.summary: dict | None = None
        self._last_box = None
        self._last_step = None
        self.probe: dict | None = None

    # ------------------------------------------------------------------ construction
    @classmethod
    def resume(cls, out: str | Path, progress: bool = False,
               checkpoint_seconds: float = CHECKPOINT_SECONDS) -> "TriaxialRun":
        """Continue the run whose checkpoint is ``out/checkpoint.npz`` (checked first: a
        damaged, edited or NaN state raises :class:`CheckpointError` naming the key)."""
        out = Path(out)
        path = out / CHECKPOINT
        engine, info, arrays = load_checkpoint(path)
        state = _protocol_state(info, arrays, engine, f"checkpoint {path}")
        try:
            config = TriaxialConfig.from_dict(state.pop("config"))
        except InputError as exc:
            raise CheckpointError(f"checkpoint {path}: key 'config': {exc}") from None
        except TypeError as exc:
            raise CheckpointError(f"checkpoint {path}: key 'config' is malformed ({exc})") from None
        if config.n_particles != engine.n:
            raise CheckpointError(f"checkpoint {path}: key 'config': n_particles = {config.n_particles} "
                                  f"but the engine holds {engine.n} particles")
        run = cls(config, out, progress, checkpoint_seconds=checkpoint_seconds)
        run.engine = engine
        for k, v in state.items():
            setattr(run, k, v)
        run.probe = info.get("probe")
        log.info("resuming %s at step %d (phase %s)", out, engine.step_count, run.phase)
        return run

    def _setup(self) -> None:
        cfg = self.config
        pk = loose_packing(cfg.n_particles, cfg.radius_distribution(), cfg.seed, cfg.aspect)
        contact = cfg.contact(cfg.local_damping_consolidation).replace(mu=cfg.consolidation_friction)
        dt = stable_time_step(pk.radii, cfg.density, contact, cfg.dt_factor)
        eng = Engine(pk.positions, pk.radii, contact, cfg.density, dt, box=pk.box)
        eng.servo_gain = cfg.servo_gain
        eng.servo_integral_steps = cfg.servo_integral_steps
        eng.set_wall_servo(range(6), cfg.confining)
        rate = cfg.consolidation_inertial_number * math.sqrt(cfg.confining / cfg.density) / cfg.d50
        eng.servo_vmax = 0.5 * rate * float(box_lengths(pk.box).max())
        self.engine = eng
        self.phase = "compaction"
        self._last_box = eng.box
        self._last_step = 0
        log.info("triaxial: %d spheres, d50 %.3g m, dt %.3g s, k_n %.4g N/m, initial solid fraction %.3f",
                 eng.n, cfg.d50, dt, contact.kn, pk.solid_fraction())

    # ------------------------------------------------------------------ measurements
    def measure(self) -> dict:
        """State summary of the current block end (one history row)."""
        eng, cfg = self.engine, self.config
        box = eng.box
        sig = eng.wall_stress()
        p, q = tensors.stress_invariants(sig)
        lengths = box_lengths(box)
        if self.L0 is not None:
            eps = lengths / self.L0 - 1.0
            axial = -eps[2]
            eps_v = float(np.prod(lengths) / np.prod(self.L0) - 1.0)
        else:
            eps = np.zeros(3)
            axial = 0.0
            eps_v = 0.0
        dsteps = eng.step_count - self._last_step if self._last_step is not None else 0
        inertial = float("nan")
        if dsteps > 0 and p < 0:
            rate = np.abs(box_lengths(box) - box_lengths(self._last_box)) / (lengths * dsteps * eng.dt)
            inertial = float(rate.max() * cfg.d50 * math.sqrt(cfg.density / -p))
        self._last_box = box
        self._last_step = eng.step_count
        row = {"phase": self.phase, "step": eng.step_count, "time": eng.time, "axial_strain": axial}
        row.update(zip(("xmin", "xmax", "ymin", "ymax", "zmin", "zmax"), box.tolist()))
        row.update(zip(HISTORY_COLUMNS[10:16], wall_pushes(box, eng.wall_force).tolist()))
        row.update(sxx=sig[0, 0], syy=sig[1, 1], szz=sig[2, 2], p=float(p), q=float(q),
                   mu=float(-q / p) if p < 0 else float("nan"),
                   eps_xx=eps[0], eps_yy=eps[1], eps_zz=eps[2], eps_v=eps_v,
                   unbalanced=eng.unbalanced_force_ratio(), inertial=inertial,
                   coordination=eng.coordination_number(), solid_fraction=eng.solid_fraction(),
                   kinetic_energy=eng.kinetic_energy())
        return {k: (float(v) if k != "phase" and not isinstance(v, int) else v) for k, v in row.items()}

    def _wall_errors(self) -> np.ndarray:
        eng = self.engine
        stress = wall_pushes(eng.wall_pos, eng.wall_force) / wall_areas(eng.wall_pos)
        return np.abs(stress / self.config.confining - 1.0)

    def _consolidated(self, row: dict) -> bool:
        cfg = self.config
        if self.phase == "compaction":
            tol_s, tol_u = cfg.compaction_stress_tolerance, cfg.compaction_unbalanced_tolerance
        else:
            tol_s, tol_u = cfg.stress_tolerance, cfg.unbalanced_tolerance
        return float(self._wall_errors().max()) < tol_s and row["unbalanced"] < tol_u

    # ------------------------------------------------------------------ running
    def _block(self, nsteps: int) -> dict:
        t0 = time.perf_counter()
        self.engine.run(nsteps)
        interrupts.check()  # Ctrl-C stops the run here, between compiled blocks
        self.kernel_time += time.perf_counter() - t0
        row = self.measure()
        self.history.append(row)
        return row

    def run(self, stop_after_steps: int | None = None) -> dict:
        """Run to the end (or, if ``stop_after_steps`` is given, stop at the first block end at or
        after that step, write the checkpoint and return with ``completed`` false).
        Returns the summary (also written to ``out/run.json``). Ctrl-C stops the run between
        two blocks, never inside a kernel or while a file is written."""
        with interrupts.deferred():
            return self._run(stop_after_steps)

    def _run(self, stop_after_steps: int | None) -> dict:
        t_start = time.perf_counter()
        wall_before = self.wall_time
        if self.engine is None:
            self._setup()
        try:
            from tqdm import tqdm
        except ImportError:  # pragma: no cover - Debian's python3-tqdm is a dependency
            tqdm = None
        bar = None
        if self.progress and tqdm is not None:
            bar = tqdm(total=None, unit="step", desc=self.phase, dynamic_ncols=True)

        def tick(n, row):
            self.wall_time = wall_before + time.perf_counter() - t_start
            if bar is not None:
                bar.set_description(self.phase)
                bar.update(n)
                bar.set_postfix_str(f"E_a={row['axial_strain']:.4f} q={row['q'] / 1e3:.1f}kPa "
                                    f"p={row['p'] / 1e3:.1f}kPa ufr={row['unbalanced']:.3g}")

        cfg, eng = self.config, self.engine
        bs = cfg.block_steps
        blocks = 0
        while self.phase in ("compaction", "friction"):
            n = bs - eng.step_count % bs
            row = self._block(n)
            blocks += 1
            tick(n, row)
            if self._consolidated(row):
                if self.phase == "compaction":
                    log.info("compaction converged at step %d: solid fraction %.4f, "
                             "coordination %.3f; friction now %.3g", eng.step_count,
                             row["solid_fraction"], row["coordination"], cfg.contact().mu)
                    self.phase = "friction"
                    eng.set_contact(cfg.contact(cfg.local_damping_consolidation))
                else:
                    self._start_shear(row)
                    break
            elif eng.step_count >= cfg.max_consolidation_steps:
                raise ComputationError(
                    f"isotropic consolidation did not converge in {eng.step_count} steps "
                    f"(wall stress error {self._wall_errors().max():.3g}, unbalanced force "
                    f"{row['unbalanced']:.3g}); raise max_consolidation_steps or loosen the tolerances")
            if self.out is not None and (blocks % cfg.checkpoint_blocks == 0 or self._checkpoint_due()):
                self._checkpoint()
            if stop_after_steps is not None and eng.step_count >= stop_after_steps:
                break
        stopped = stop_after_steps is not None and eng.step_count >= stop_after_steps
        if self.phase == "shear" and not stopped:
            if bar is not None:
                bar.reset(total=self._shear_total_steps())
                bar.update(eng.step_count - self.shear_start_step)
            self._shear(tick, stop_after_steps)
        if bar is not None:
            bar.close()
        self.wall_time = wall_before + time.perf_counter() - t_start
        self.summary = self._summary()
        if self.summary["quasi_static"] is False:
            log.warning("the shearing was not quasi-static: inertial number up to %.3g (limit %g), "
                        "unbalanced-force ratio up to %.3g (limit %g); lower --inertial-number or "
                        "raise the damping (run.json: quasi_static false)",
                        self.summary["max_inertial_number"] or 0.0, QUASI_STATIC_INERTIAL,
                        self.summary["max_unbalanced_force"] or 0.0, QUASI_STATIC_UNBALANCED)
        if self.out is not None:
            self._checkpoint()
            self._write_history()
            atomic_write(self.out / RUN_JSON,
                         lambda fh: fh.write(json.dumps(self.summary, indent=2) + "\n"), text=True)
        return self.summary

    # ------------------------------------------------------------------ shearing
    def _steps_per_stage(self) -> int:
        cfg = self.config
        return max(1, int(round(cfg.snapshot_spacing / (cfg.strain_rate() * self.engine.dt))))

    def _shear_total_steps(self) -> int:
        cfg = self.config
        per = self._steps_per_stage()
        return int(round(cfg.axial_strain / cfg.snapshot_spacing * per))

    def _start_shear(self, row: dict) -> None:
        cfg, eng = self.config, self.engine
        problem = unstable_packing(eng)
        if problem:
            raise ComputationError(problem)
        settings = cfg.probe_settings()
        if settings is not None:
            from granular_ms.dem.probe import elastic_probe

            # on a copy of the engine: the shearing below starts from the unprobed state
            self.probe = elastic_probe(eng, settings)
        self.consolidation_steps = eng.step_count
        self.L0 = box_lengths(eng.box)
        self.pos_ref = eng.pos.copy()
        self.shear_start_step = eng.step_count
        self.phase = "shear"
        per = self._steps_per_stage()
        rate = cfg.snapshot_spacing / (per * eng.dt)  # exact: stages fall on whole steps
        v = 0.5 * rate * self.L0[2]
        eng.set_contact(cfg.contact(cfg.local_damping_shear))
        eng.set_wall_velocity(AXIAL_WALLS, [v, -v])
        eng.set_wall_servo(LATERAL_WALLS, cfg.confining)
        eng.servo_vmax = cfg.lateral_speed_factor * v
        row["phase"] = "reference"
        log.info("consolidated at step %d: p %.5g Pa, solid fraction %.4f, coordination %.3f, "
                 "unbalanced force %.3g; shearing at %.4g 1/s, %d steps per stage",
                 eng.step_count, row["p"], row["solid_fraction"], row["coordination"],
                 row["unbalanced"], rate, per)
        self._snapshot()

    def _shear(self, tick, stop_after_steps: int | None = None) -> None:
        cfg, eng = self.config, self.engine
        per = self._steps_per_stage()
        total = self._shear_total_steps()
        bs = cfg.block_steps
        while True:
            k = eng.step_count - self.shear_start_step
            if k >= total:
                break
            stage_end = min((k // per + 1) * per, total)
            n = min(stage_end - k, bs - k % bs)
            row = self._block(n)
            tick(n, row)
            if eng.step_count - self.shear_start_step == stage_end:
                self._snapshot()
            elif self.out is not None and self._checkpoint_due():
                self._checkpoint()
            if stop_after_steps is not None and eng.step_count >= stop_after_steps:
                return
        self.phase = "done"

    def _snapshot(self) -> None:
        if self.out is None:
            self.stage += 1
            return
        eng = self.engine
        row = self.history[-1] if self.history else {}
        from granular_ms.micro.snapshot import FILE_PATTERN, save_snapshot

        snap = engine_snapshot(eng, self.stage, self.pos_ref, meta={
            "protocol": "triaxial", "phase": self.phase, "axial_strain": row.get("axial_strain", 0.0),
            "confining_stress": self.config.confining, "seed": self.config.seed,
            "contact": eng.contact.to_dict(), "density": eng.density, "dt": eng.dt,
        })
        name = FILE_PATTERN.format(stage=self.stage)
        save_snapshot(self.out / name, snap)
        self.snapshots.append(name)
        self.stage += 1
        self._checkpoint()
        self._write_history()

    # ------------------------------------------------------------------ files
    def _info(self) -> dict:
        return {
            "config": self.config.to_dict(), "phase": self.phase, "history": self.history,
            "stage": self.stage, "shear_start_step": self.shear_start_step,
            "wall_time": self.wall_time, "kernel_time": self.kernel_time,
            "consolidation_steps": self.consolidation_steps, "snapshots": self.snapshots,
            "L0": None if self.L0 is None else self.L0.tolist(),
            "last_box": None if self._last_box is None else np.asarray(self._last_box).tolist(),
            "last_step": self._last_step, "probe": self.probe,
        }

    def _checkpoint_due(self) -> bool:
        return time.monotonic() - self._checkpoint_time >= self.checkpoint_seconds

    def _checkpoint(self) -> None:
        arrays = {} if self.pos_ref is None else {"pos_ref": self.pos_ref}
        save_checkpoint(self.out / CHECKPOINT, self.engine, self._info(), arrays)
        self._checkpoint_time = time.monotonic()
        log.debug("checkpoint at step %d (%s)", self.engine.step_count, self.phase)

    def _write_history(self) -> None:
        write_history(self.out / HISTORY, self.history)

    def _summary(self) -> dict:
        eng, cfg = self.engine, self.config
        shear = [r for r in self.history if r["phase"] in ("shear", "reference")]
        qs = [r["q"] for r in shear]
        mus = [r["mu"] for r in shear]
        inert = [r["inertial"] for r in shear if r["phase"] == "shear" and math.isfinite(r["inertial"])]
        ufr = [r["unbalanced"] for r in shear if r["phase"] == "shear"]
        ref = next((r for r in self.history if r["phase"] == "reference"), None)
        steps = eng.step_count
        ipeak = int(np.argmax(qs)) if qs else None
        return {
            "completed": self.phase == "done",
            "n_particles": eng.n,
            "steps": steps,
            "consolidation_steps": self.consolidation_steps,
            "shear_steps": steps - self.shear_start_step if self.phase == "done" else 0,
            "dt": eng.dt,
            "wall_time_s": self.wall_time,
            "kernel_time_s": self.kernel_time,
            "particle_steps_per_s": eng.n * steps / self.wall_time if self.wall_time > 0 else None,
            "kernel_particle_steps_per_s": eng.n * steps / self.kernel_time if self.kernel_time > 0 else None,
            "peak_q": max(qs) if qs else None,
            "peak_mu": max(mus) if mus else None,
            "axial_strain_at_peak_q": shear[ipeak]["axial_strain"] if qs else None,
            "final_q": qs[-1] if qs else None,
            "final_mu": mus[-1] if mus else None,
            "final_eps_v": shear[-1]["eps_v"] if shear else None,
            "max_inertial_number": max(inert) if inert else None,
            "max_unbalanced_force": max(ufr) if ufr else None,
            "quasi_static": None if not (inert or ufr) else bool(
                (max(inert) if inert else 0.0) <= QUASI_STATIC_INERTIAL
                and (max(ufr) if ufr else 0.0) <= QUASI_STATIC_UNBALANCED),
            "quasi_static_limits": {"inertial_number": QUASI_STATIC_INERTIAL,
                                    "unbalanced_force": QUASI_STATIC_UNBALANCED},
            "final_unbalanced_force": self.history[-1]["unbalanced"] if self.history else None,
            "consolidated": None if ref is None else {
                k: ref[k] for k in ("p", "q", "sxx", "syy", "szz", "unbalanced", "solid_fraction",
                                    "coordination")},
            "elastic_probe": self.probe,
            "strain_rate": cfg.snapshot_spacing / (self._steps_per_stage() * eng.dt),
            "axial_strain": shear[-1]["axial_strain"] if shear else 0.0,
            "neighbour_rebuilds": int(eng.counters[0]),
            "snapshots": self.snapshots,
            "seed": cfg.seed,
            "ranks": 1,
            "contact": eng.contact.to_dict(),
            "stiffness_scaling": f"k = k_hat * kappa * sigma_c * d50, kappa = {cfg.kappa:g}",
            "config": cfg.to_dict(),
        }


def run_dem_triaxial(config: TriaxialConfig | None = None, out: str | Path | None = None,
                     progress: bool = False, **kw) -> dict:
    """Configure and run a triaxial test (``kw`` override :class:`TriaxialConfig` fields)."""
    cfg = config or TriaxialConfig(**kw)
    if config is not None and kw:
        cfg = dataclasses.replace(config, **kw)
    return TriaxialRun(cfg, out, progress).run()


__all__ = ["HISTORY_COLUMNS", "MIN_COORDINATION", "TriaxialConfig", "TriaxialRun", "run_dem_triaxial",
           "unstable_packing", "write_history"]
