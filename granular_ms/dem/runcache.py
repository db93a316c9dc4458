"""The cache of built-in DEM runs: :func:`ensure_run`, the one call that makes a directory hold
the triaxial run of given settings.

``granular-ms dem triaxial``, the ``dem`` provider (``[provider.triaxial]``) and the DEM
multiscale demo (its ``OUT/dem``) all call it, so a run directory means the same to each:

1. ``out`` holds the finished run of these settings (``run.json``: ``completed``, ``config``):
   it is reused, nothing is written;
2. the unfinished run of these settings is kept next to ``out`` (``.NAME.partial``, left by an
   interrupted or failed run) or checkpointed in ``out``: it is continued (bit-identical to an
   uninterrupted run);
3. ``out`` holds a run of other settings (a checkpoint or a ``run.json``): an
   :class:`~granular_ms.errors.InputError` naming the settings that differ, unless
   ``overwrite``; nothing is touched before that decision;
4. otherwise a new run.

``restart`` continues whatever run is checkpointed there (the partial one first), with the
settings of its checkpoint, which is checked before anything is written. The run is written
as a unit (:func:`granular_ms.staging.staged`): ``out`` changes only when it succeeds, and a
failed or interrupted run keeps its work in ``.NAME.partial`` for the next call. Collective
over ``comm``: the DEM is serial and runs on rank 0 while the other ranks wait.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

from granular_ms.dem.triaxial import CHECKPOINT, CHECKPOINT_SECONDS, RUN_JSON, TriaxialConfig, TriaxialRun
from granular_ms.errors import InputError

log = logging.getLogger(__name__)


def settings_of(directory: Path) -> dict | None:
    """The settings of the run checkpointed in ``directory``, or None (none, or unreadable)."""
    from granular_ms.dem.checkpoint import load_checkpoint

    if not (directory / CHECKPOINT).is_file():
        return None
    try:
        return load_checkpoint(directory / CHECKPOINT)[1].get("config")
    except Exception as exc:  # any unreadable checkpoint: run anew, say why
        log.warning("%s: %s; it is not continued", directory / CHECKPOINT, exc)
        return None


def finished(directory: Path) -> dict | None:
    """``run.json`` of the finished run in ``directory``, or None; an edited or damaged
    ``run.json`` is an error naming it rather than half-trusted."""
    info = directory / RUN_JSON
    if not info.exists():
        return None
    from granular_ms.jsonfile import read_json

    data = read_json(info, ("completed", "config"))
    return data if data.get("completed") else None


@dataclasses.dataclass(frozen=True)
class Plan:
    """What :func:`ensure_run` does: reuse ``reused`` (run.json), or run from ``seed`` (None:
    a new run) with ``config``; ``why`` says which, for the log."""

    config: TriaxialConfig | None
    seed: Path | None = None
    reused: dict | None = None
    why: str = "a new run"


def plan(out: Path, config: TriaxialConfig | None, *, restart: bool = False,
         overwrite: bool = False, option: str = "--out",
         hint: str = "--restart continues it, --overwrite replaces it") -> Plan:
    """The decision of :func:`ensure_run` (see the module docstring); reads, never writes."""
    from granular_ms.dem.checkpoint import CheckpointError
    from granular_ms.staging import partial_path

    partial = partial_path(out)
    if restart:
        for place in (partial, out):
            if (place / CHECKPOINT).is_file():
                run = TriaxialRun.resume(place)  # a damaged checkpoint is named where it is
                return Plan(run.config, place, why=f"continuing the run in {place}")
        raise CheckpointError(f"--restart: no such file {out / CHECKPOINT} (and no unfinished "
                              f"run in {partial})")
    wanted = config.to_dict()
    done = finished(out)
    if done is not None and done["config"] == wanted:
        return Plan(config, reused=done, why=f"reusing the finished run with the same settings in {out}")
    for place in (partial, out):
        if settings_of(place) == wanted:
            return Plan(config, place, why=f"continuing the run with the same settings in {place}")
    if not overwrite and ((out / CHECKPOINT).exists() or done is not None):
        other = (done or {}).get("config") or settings_of(out) or {}
        differ = sorted(k for k, v in wanted.items() if other.get(k) != v) if other else []
        which = f" ({', '.join(differ)})" if differ else f" ({CHECKPOINT})"
        raise InputError(f"{option} {out}: holds a DEM run with other settings{which}; {hint}")
    return Plan(config)


def ensure_run(out: str | Path, config: TriaxialConfig | None = None, *, comm=None,
               restart: bool = False, overwrite: bool = False, option: str = "--out",
               hint: str = "--restart continues it, --overwrite replaces it",
               progress: bool = False, checkpoint_seconds: float = CHECKPOINT_SECONDS,
               stop_after_steps: int | None = None) -> dict:
    """Make ``out`` hold the run of ``config`` (see the module docstring); collective.

    Returns the run's summary (``run.json``) with ``"cached"``: true when it was reused.
    ``config`` is None only with ``restart``. ``option`` and ``hint`` go into the messages
    (the option that named ``out``, what the user can do about a run of other settings).
    """
    from granular_ms.staging import staged
    from granular_ms.workflows.parallel import on_root

    out = Path(out)
    if config is None and not restart:
        raise ValueError("ensure_run: settings are needed unless the run is restarted")
    decision = on_root(comm, lambda: plan(out, config, restart=restart, overwrite=overwrite,
                                          option=option, hint=hint), f"checking {option} {out}")
    if comm is None or comm.rank == 0:
        log.info("DEM triaxial into %s: %s", out, decision.why)
    if decision.reused is not None:
        return {**decision.reused, "cached": True}

    def work(stage: Path) -> dict:
        if decision.seed is not None:
            run = TriaxialRun.resume(stage, progress=progress, checkpoint_seconds=checkpoint_seconds)
        else:
            run = TriaxialRun(decision.config, stage, progress=progress,
                              checkpoint_seconds=checkpoint_seconds)
        return run.run(stop_after_steps=stop_after_steps)

    # an interrupted or failed run keeps its work next to `out`, to be continued
    with staged(out, comm=comm, option=option, seed=decision.seed, keep_partial=True) as stage:
        summary = on_root(comm, lambda: work(stage), "the DEM run")
    return {**summary, "cached": False}


__all__ = ["Plan", "ensure_run", "finished", "plan", "settings_of"]
