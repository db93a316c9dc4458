"""Checkpoints of the continuum triaxial, so that a run killed or failed after load step k goes
on from step k and ends as the uninterrupted run ends (``granular-ms triaxial --restart``).

With ``[output] checkpoint = true`` every accepted load step ``k`` writes, in the output
directory's ``restart/`` (collectively; all ranks agree on a failure before anything is named):

- ``step_<k>/rank_<r>.npz``, one per rank: the committed displacement ``u`` (the rank's local
  array, ghosts included), the law's state (``state/<name>``: stress, strain, internal
  variables), ``gamma``, ``queried_strain`` and the rank's quadrature points (which check that
  the mesh and its partition are the same);
- ``step_<k>/run.json``: the step, the rank count, the digest of the configuration, the step
  records so far (Newton iterations, cuts, residuals: ``curves.csv`` and ``summary.json`` come
  out as in the uninterrupted run), ``global_gamma``, the wall time so far and the provider's
  own state (the live provider's count of accepted steps, which names the cells' set of that
  moment: :meth:`~granular_ms.providers.live_cells.LiveCellField.restart_state`);
- ``latest.json``, naming the last complete set, written last (atomically): a run killed while
  writing keeps the previous set; older sets are removed after it.
- ``fields/step_<j>.rank_<r>.npz``: the values written to ``fields.xdmf`` at step ``j``.
  ``fields.xdmf`` is written anew by a restarted run, steps ``0 … k`` from these files, then
  the new steps: appending to an XDMF/HDF5 file a killed process left behind is not reliable
  (its last step may be half written, and dolfinx 0.5 has no append mode for functions), and
  rewriting the same values in the same order gives the same file content.

Everything read back is checked (:func:`inspect` before a run is prepared, :meth:`Checkpoints.start`
for what needs the solver): the JSON, its keys and types, every array's presence, dtype, shape
and finiteness, the configuration's digest, the rank count, the dolfinx version and the mesh.
An edited, damaged or NaN checkpoint, or one of another configuration, rank count or mesh, is
a :class:`RestartError` naming it in one line, never restarted.

What else carries state from one step to the next, and how a restart reproduces it: the
Jacobian kept by :meth:`~granular_ms.continuum.triaxial.TriaxialSolver._assemble_jacobian` is
reassembled from the same tangent (the same matrix, the same factorisation); an iterative
solver's preconditioner, kept while it serves, would make the solves depend on the run's
history, so every load step of a checkpointed run starts with a new one, in a new KSP
(:meth:`~granular_ms.continuum.triaxial.TriaxialSolver._fresh_linear_solver`); offline
providers answer each query from the query alone; the live one restores its farm from the
cells' set the checkpoint names.

Collective over the solver's communicator.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import shutil
import time
from pathlib import Path

import numpy as np

from granular_ms.atomic import atomic_write
from granular_ms.errors import ComputationError, InputError
from granular_ms.jsonfile import read_json
from granular_ms.npzformat import finite, open_npz, save_npz
from granular_ms.step_sets import LATEST, name_latest, remove_sets, set_name
from granular_ms.workflows.parallel import on_root

log = logging.getLogger(__name__)

FORMAT = "granular-ms-triaxial-checkpoint"
FORMAT_VERSION = 1
#: The checkpoints' directory in the output directory.
DIRECTORY = "restart"
RUN_JSON = "run.json"
#: Keys of a step record (:class:`~granular_ms.continuum.triaxial.StepRecord`) and their types.
RECORD_KEYS = {"step": int, "eps_a": float, "eps_v": float, "eps_s": float, "p": float, "q": float,
               "reaction": float, "newton_iterations": int, "cuts": int, "residuals": list}
RUN_KEYS = ("format", "format_version", "step", "ranks", "config", "dolfinx", "records",
            "global_gamma", "provider", "elapsed", "state")


class RestartError(InputError):
    """A checkpoint that cannot be continued (the message names it and says why)."""


class CheckpointWriteError(ComputationError):
    """A checkpoint could not be written (full disk, permissions)."""


def config_digest(config) -> str:
    """The digest of what a run's results depend on: every table of the configuration but the
    output directory and the checkpoint switch."""
    def plain(x):
        return dataclasses.asdict(x) if dataclasses.is_dataclass(x) else x

    data = {"mesh": config.mesh, "material": plain(config.material), "loading": plain(config.loading),
            "solver": plain(config.solver), "provider": config.provider, "xdmf": bool(config.write_xdmf)}
    text = json.dumps(data, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def _rank_file(where: Path, rank: int) -> Path:
    return where / f"rank_{int(rank):04d}.npz"


def _fields_file(directory: Path, step: int, rank: int) -> Path:
    return directory / "fields" / f"{set_name(step)}.rank_{int(rank):04d}.npz"


def _kind(value, kind) -> bool:
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if kind is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value)
    return isinstance(value, kind)


def _records(run: dict, where: str, step: int) -> list[dict]:
    records = run["records"]
    if not isinstance(records, list) or len(records) != step + 1:
        raise RestartError(f"{where}: 'records' must list the {step + 1} steps 0..{step}")
    for k, rec in enumerate(records):
        if not isinstance(rec, dict) or sorted(rec) != sorted(RECORD_KEYS):
            raise RestartError(f"{where}: record {k} must have the keys {', '.join(RECORD_KEYS)}")
        for key, kind in RECORD_KEYS.items():
            if not _kind(rec[key], kind):
                raise RestartError(f"{where}: record {k}, key {key!r} = {rec[key]!r} is not a finite "
                                   f"{kind.__name__}")
        if rec["step"] != k:
            raise RestartError(f"{where}: record {k} is numbered {rec['step']}")
        for level in rec["residuals"]:
            if not isinstance(level, list) or not all(_kind(r, float) for r in level):
                raise RestartError(f"{where}: record {k}: 'residuals' must be lists of finite numbers")
    return records


def _check_rank_file(path: Path, step: int, rank: int, ranks: int, state_names) -> dict:
    """The arrays of one rank's file, every one checked (present, numeric, finite, shapes)."""
    where = f"checkpoint {path}"
    with open_npz(path, where, RestartError) as npz:
        if "format" not in npz or npz.scalar("format", str) != FORMAT:
            raise RestartError(f"{where}: not a {FORMAT} file")
        for key, want in (("format_version", FORMAT_VERSION), ("step", step), ("rank", rank), ("ranks", ranks)):
            got = npz.scalar(key, int)
            if got != want:
                raise RestartError(f"{where}: field {key!r} = {got}, expected {want}")
        arrays = {}
        for key in ("u", "gamma", "queried_strain", "points", *(f"state/{n}" for n in state_names)):
            a = npz[key]
            if a.dtype.kind not in "iuf":
                raise RestartError(f"{where}: field {key!r} has dtype {a.dtype}, expected numbers")
            arrays[key] = finite(np.array(a), where, key, RestartError)
        extra = sorted(k for k in npz.files if k.startswith("state/") and k[6:] not in state_names)
        if extra:
            raise RestartError(f"{where}: field {extra[0]!r} is not a state variable of the checkpoint")
    n = len(arrays["gamma"])
    shapes = {"u": (arrays["u"].ndim == 1), "gamma": arrays["gamma"].ndim == 1,
              "queried_strain": arrays["queried_strain"].shape == (n, 6),
              "points": arrays["points"].shape == (n, 3)}
    shapes.update({f"state/{s}": arrays[f"state/{s}"].ndim >= 1 and len(arrays[f"state/{s}"]) == n
                   for s in state_names})
    for key, ok in shapes.items():
        if not ok:
            raise RestartError(f"{where}: field {key!r} has shape {arrays[key].shape}, which does not "
                               f"fit {n} quadrature points")
    return arrays


def inspect(directory: str | os.PathLike, digest: str | None = None, ranks: int | None = None,
            deep: bool = True) -> dict:
    """The ``run.json`` of the last complete checkpoint in ``directory``, checked (one process,
    nothing written): with ``digest`` and ``ranks``, that it is of this configuration and rank
    count; with ``deep``, every rank's file too. A :class:`RestartError` names what is wrong."""
    directory = Path(directory)
    latest = read_json(directory / LATEST, ("step", "directory"), RestartError)
    step = latest["step"]
    if not _kind(step, int) or step < 1 or latest["directory"] != set_name(step):
        raise RestartError(f"{directory / LATEST}: names no checkpoint step ({latest})")
    where = directory / set_name(step)
    path = where / RUN_JSON
    run = read_json(path, RUN_KEYS, RestartError)
    if run["format"] != FORMAT or run["format_version"] != FORMAT_VERSION:
        raise RestartError(f"{path}: not a {FORMAT} file of version {FORMAT_VERSION}")
    if run["step"] != step:
        raise RestartError(f"{path}: 'step' = {run['step']!r}, but {directory / LATEST} names step {step}")
    if digest is not None and run["config"] != digest:
        raise RestartError(f"{path}: written by a run of another configuration (a restart needs the "
                           "same [mesh], [material], [loading], [solver], [provider] and [output] xdmf)")
    if not _kind(run["ranks"], int) or run["ranks"] < 1:
        raise RestartError(f"{path}: 'ranks' = {run['ranks']!r} is not a rank count")
    if ranks is not None and run["ranks"] != ranks:
        raise RestartError(f"{path}: written by a run on {run['ranks']} rank(s); this run has {ranks}: "
                           f"restart it on {run['ranks']}")
    if not _kind(run["global_gamma"], float) or not _kind(run["elapsed"], float):
        raise RestartError(f"{path}: 'global_gamma' and 'elapsed' must be finite numbers")
    if not isinstance(run["state"], list) or not all(isinstance(s, str) for s in run["state"]):
        raise RestartError(f"{path}: 'state' must list the names of the law's state variables")
    if run["provider"] is not None and not isinstance(run["provider"], dict):
        raise RestartError(f"{path}: 'provider' must be an object or null")
    _records(run, str(path), step)
    if deep:
        for r in range(run["ranks"]):
            _check_rank_file(_rank_file(where, r), step, r, run["ranks"], run["state"])
    return run


def _agree(comm, error: str | None, kind: type[Exception]) -> None:
    """Raise ``kind`` on every rank when one of them has an error (the first rank's)."""
    errors = [error] if comm is None or comm.size == 1 else comm.allgather(error)
    first = next((e for e in errors if e), None)
    if first:
        raise kind(first)


def _write(path: Path, data: dict) -> str | None:
    try:
        atomic_write(path, lambda fh: save_npz(fh, data))
    except OSError as exc:
        return f"checkpoint {path}: could not be written: {exc.strerror or exc}"
    return None


class Checkpoints:
    """The checkpoints of one run in ``directory`` (see the module docstring).

    ``digest`` is :func:`config_digest` of the run's configuration; ``field`` the PIV field
    (its ``restart_state``, ``checkpoint_written`` and ``resume`` hooks, if it has them);
    ``resume``: start from the last checkpoint in ``directory`` (it must be there).
    """

    def __init__(self, directory: str | os.PathLike, digest: str, field=None, resume: bool = False):
        self.directory = Path(directory)
        self.digest, self.field, self.resume = digest, field, resume
        self.previous = 0.0  # wall time of the runs before this one, s
        self.t0 = time.perf_counter()
        stateful = any(callable(getattr(field, e, None)) for e in ("commit", "rollback"))
        if stateful and not callable(getattr(field, "restart_state", None)):
            from granular_ms.providers.base import provider_label

            raise RestartError(f"{provider_label(field)}: keeps state between load steps and cannot "
                               "be checkpointed ([output] checkpoint)")

    def elapsed(self) -> float:
        """Wall time of the run so far, its earlier parts included, s."""
        return self.previous + time.perf_counter() - self.t0

    # ------------------------------------------------------------------ writing
    def save(self, solver, step: int) -> None:
        """Write the checkpoint of the accepted load step ``step`` (collective)."""
        comm, rank = solver.comm, solver.comm.rank
        where = self.directory / set_name(step)

        def make_directory():
            try:
                where.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise CheckpointWriteError(f"checkpoint {where}: cannot be created: {exc.strerror or exc}") from None

        on_root(comm, make_directory, f"creating {where}")
        data = {"format": np.array(FORMAT), "format_version": np.array(FORMAT_VERSION),
                "step": np.array(step), "rank": np.array(rank), "ranks": np.array(comm.size),
                "u": solver.u_committed, "gamma": solver.gamma, "queried_strain": solver.queried_strain,
                "points": solver.points.points,
                **{f"state/{k}": np.asarray(v) for k, v in solver.state.items()}}
        _agree(comm, _write(_rank_file(where, rank), data), CheckpointWriteError)
        provider = self.field.restart_state() if callable(getattr(self.field, "restart_state", None)) else None

        def write_run():
            from granular_ms.continuum import compat

            run = {"format": FORMAT, "format_version": FORMAT_VERSION, "step": int(step),
                   "ranks": comm.size, "config": self.digest, "dolfinx": compat.DOLFINX_VERSION,
                   "records": [dataclasses.asdict(r) for r in solver.records],
                   "global_gamma": float(solver.global_gamma), "provider": provider,
                   "elapsed": self.elapsed(), "state": list(solver.state)}
            try:
                atomic_write(where / RUN_JSON, lambda fh: fh.write(json.dumps(run, indent=1)), text=True)
                name_latest(self.directory, step)
            except OSError as exc:
                raise CheckpointWriteError(f"checkpoint {where}: could not be written: "
                                           f"{exc.strerror or exc}") from None
            remove_sets(self.directory, [step])

        on_root(comm, write_run, f"writing {where / RUN_JSON}")
        hook = getattr(self.field, "checkpoint_written", None)
        if callable(hook):
            hook()

    def save_fields(self, comm, step: int, values: dict[str, np.ndarray]) -> None:
        """Keep the values written to ``fields.xdmf`` at ``step`` (this rank's; collective)."""
        path = _fields_file(self.directory, step, comm.rank)
        data = {"names": np.array(list(values)), **{f"field/{k}": v for k, v in values.items()}}
        _agree(comm, _write(path, data), CheckpointWriteError)

    def load_fields(self, comm, step: int) -> dict[str, np.ndarray]:
        """The values :meth:`save_fields` kept for ``step`` (collective; checked)."""
        path = _fields_file(self.directory, step, comm.rank)
        error, values = None, {}
        try:
            with open_npz(path, f"checkpoint {path}", RestartError) as npz:
                for name in (str(n) for n in npz["names"]):
                    values[name] = finite(np.array(npz[f"field/{name}"]), npz.where, name, RestartError)
        except RestartError as exc:
            error = str(exc)
        _agree(comm, error, RestartError)
        return values

    # ------------------------------------------------------------------ reading
    def start(self, solver) -> int:
        """With ``resume``: give ``solver`` the state of the last checkpoint and return its step;
        otherwise 0 (collective)."""
        if not self.resume:
            return 0
        from granular_ms.continuum import compat
        from granular_ms.continuum.triaxial import StepRecord

        comm = solver.comm

        def read_run():
            try:
                run = inspect(self.directory, self.digest, comm.size, deep=False)
            except RestartError:
                raise
            except InputError as exc:  # any other unreadable input: a checkpoint that cannot be continued
                raise RestartError(str(exc)) from None
            if run["dolfinx"] != compat.DOLFINX_VERSION:
                raise RestartError(f"{self.directory / set_name(run['step']) / RUN_JSON}: written "
                                   f"with dolfinx {run['dolfinx']}; this is dolfinx {compat.DOLFINX_VERSION}")
            if sorted(run["state"]) != sorted(solver.state):
                raise RestartError(f"{self.directory / set_name(run['step']) / RUN_JSON}: the state "
                                   f"variables {run['state']} are not the law's ({', '.join(solver.state)})")
            return run

        run = on_root(comm, read_run, f"reading the checkpoint in {self.directory}")
        step = run["step"]
        path = _rank_file(self.directory / set_name(step), comm.rank)
        error, arrays = None, None
        try:
            arrays = _check_rank_file(path, step, comm.rank, comm.size, run["state"])
            if not np.array_equal(arrays["points"], solver.points.points):
                raise RestartError(f"checkpoint {path}: the quadrature points differ from this run's: "
                                   "another mesh or partition")
            if arrays["u"].shape != solver.u.x.array.shape:
                raise RestartError(f"checkpoint {path}: field 'u' has {arrays['u'].size} values, this "
                                   f"run's displacement {solver.u.x.array.size}: another mesh")
            for name, current in solver.state.items():
                a = arrays[f"state/{name}"]
                if a.shape != np.shape(current) or a.dtype != np.asarray(current).dtype:
                    raise RestartError(f"checkpoint {path}: field 'state/{name}' is {a.dtype} {a.shape}, "
                                       f"the law's {np.asarray(current).dtype} {np.shape(current)}")
        except RestartError as exc:
            error = str(exc)
        _agree(comm, error, RestartError)
        provider = run["provider"]
        error = None
        try:
            resume = getattr(self.field, "resume", None)
            if callable(resume):
                if provider is None:
                    raise RestartError(f"{self.directory}: the checkpoint keeps no state of the provider")
                resume(provider)
        except InputError as exc:
            error = str(exc)
        _agree(comm, error, RestartError)
        solver.u.x.array[:] = arrays["u"]
        solver.u_committed = arrays["u"].copy()
        solver.state = {name: arrays[f"state/{name}"] for name in solver.state}
        solver.gamma = arrays["gamma"]
        solver.queried_strain = arrays["queried_strain"]
        solver.global_gamma = float(run["global_gamma"])
        solver.records = [StepRecord(**r) for r in run["records"]]
        solver.points.set_stress(solver.sigma)
        self.previous = float(run["elapsed"])
        if comm.rank == 0:
            log.info("continuing from the checkpoint of step %d in %s", step, self.directory)
        return step

    def remove(self, comm) -> None:
        """The run is complete: its checkpoints go (rank 0)."""
        if comm.rank == 0:
            shutil.rmtree(self.directory, ignore_errors=True)


class CheckpointedFieldWriter:
    """A :class:`~granular_ms.continuum.output.FieldWriter` whose every step's values are kept
    in the checkpoints, so that a restarted run writes ``fields.xdmf`` anew as the
    uninterrupted run writes it (:meth:`replay`)."""

    def __init__(self, writer, checkpoints: Checkpoints):
        self.writer, self.checkpoints = writer, checkpoints

    def write(self, solver, step: int) -> None:
        values = self.writer.values(solver)
        self.checkpoints.save_fields(solver.comm, step, values)
        self.writer.write_values(values, step)

    def replay(self, solver, last: int) -> None:
        """Write the kept values of steps ``0 … last``."""
        for step in range(last + 1):
            self.writer.write_values(self.checkpoints.load_fields(solver.comm, step), step)


def plan(out: str | os.PathLike, digest: str, ranks: int, restart: bool = False,
         option: str = "--out") -> Path | None:
    """The unfinished run ``granular-ms triaxial`` continues into ``out``, or None (a new run);
    reads, never writes (rank 0). With ``restart`` it must be there and be of this
    configuration and rank count, or a :class:`RestartError` says why; without, the unfinished
    run of this configuration next to ``out`` is continued (as ``granular-ms dem triaxial``
    does) and another one is named in a warning and left as it is."""
    from granular_ms.staging import partial_path

    partial = partial_path(out)
    directory = partial / DIRECTORY
    if restart:
        if not (directory / LATEST).is_file():
            done = " (it holds a finished result)" if (Path(out) / "summary.json").is_file() else ""
            what = f"{partial} holds no checkpoint" if partial.is_dir() else f"no unfinished run in {partial}"
            raise RestartError(f"--restart: {what}: nothing to continue into {option} {out}{done}")
        inspect(directory, digest, ranks)
        return partial
    if not (directory / LATEST).is_file():
        return None
    try:
        inspect(directory, digest, ranks)
    except RestartError as exc:
        log.warning("the unfinished run in %s is not continued: %s", partial, exc)
        return None
    return partial


__all__ = ["CheckpointWriteError", "CheckpointedFieldWriter", "Checkpoints", "DIRECTORY", "FORMAT",
           "FORMAT_VERSION", "RestartError", "config_digest", "inspect", "plan"]
