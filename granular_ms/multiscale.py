"""The run pipeline: a run configuration → mesh, PIV field (provider) → continuum triaxial → output
files (:func:`run_continuum`)."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path

from mpi4py import MPI

from granular_ms import providers
from granular_ms.config import ConfigError, RunConfig
from granular_ms.continuum import meshes, output
from granular_ms.continuum.triaxial import TriaxialSolver, summarise
from granular_ms.errors import GranularMSError
from granular_ms.workflows.parallel import on_root

logger = logging.getLogger(__name__)


def _from_table(config: RunConfig, table: str, build):
    """``build()``, with an error about the table's content re-raised naming the file."""
    try:
        return build()
    except GranularMSError:
        raise
    except (ValueError, KeyError, TypeError, OSError, RuntimeError) as exc:
        if isinstance(exc, OSError) and exc.filename:
            text = f"{exc.filename}: {exc.strerror}"
        else:
            text = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        raise ConfigError(f"{config.source}: [{table}] {text}") from exc


@dataclass
class ContinuumRun:
    """What :func:`run_continuum` returns: the content of ``summary.json`` and the step records."""

    summary: dict
    records: list


def run_continuum(config: RunConfig, comm=MPI.COMM_WORLD, out_dir: str | Path | None = None, *,
                  field=None, mesh=None, writer=None, law=None, checkpoint: bool | None = None,
                  restart: bool = False) -> ContinuumRun:
    """The one run of the continuum: configuration → solver → run → summary → outputs, the
    solver closed whatever happens. ``granular-ms triaxial`` and both multiscale workflows
    call it.

    The PIV field and the mesh are built from ``config.provider`` and ``config.mesh`` unless
    given (``field``, ``mesh``: a :class:`~granular_ms.continuum.meshes.TaggedMesh`; the tables
    then only describe them in the summary). ``writer`` gets ``write(solver, step)`` after
    every step, in place of ``fields.xdmf``; ``law`` replaces the default Drucker–Prager
    :class:`~granular_ms.continuum.law.MaterialLaw`. Writes ``curves.csv`` and ``summary.json`` (and
    ``fields.xdmf`` with ``config.write_xdmf``) to ``out_dir`` (default: the configuration's
    output directory; None there too: no files). Collective over ``comm``.

    ``checkpoint`` (default ``config.checkpoint``) writes a checkpoint after every load step in
    ``out_dir/restart`` (:mod:`granular_ms.continuum.checkpoint`; removed once the run is
    complete); ``restart`` continues the run checkpointed there, to the same results as the
    uninterrupted run (a live provider's cells are then checkpointed too: in its
    ``checkpoint`` directory, or ``restart/cells``).
    """
    out = Path(out_dir) if out_dir is not None else config.output_dir
    if out is not None:
        out = Path(out)
        on_root(comm, lambda: out.mkdir(parents=True, exist_ok=True), f"creating {out}")
    t0 = time.perf_counter()
    if field is None:
        field = _from_table(config, "provider", lambda: providers.from_config(config.provider))
    cells_dir = getattr(field, "checkpoint", None)  # the live provider's cells: in the output directory
    if cells_dir is not None and out is not None and not Path(cells_dir).is_absolute():
        field.checkpoint = out / cells_dir
    checkpoints = None
    if checkpoint is None:
        checkpoint = config.checkpoint
    if checkpoint or restart:
        from granular_ms.continuum import checkpoint as ck

        if out is None:
            raise ConfigError(f"{config.source}: [output] checkpoint needs an output directory")
        if callable(getattr(field, "restart_state", None)) and getattr(field, "checkpoint", False) is None:
            field.checkpoint = out / ck.DIRECTORY / "cells"
        checkpoints = ck.Checkpoints(out / ck.DIRECTORY, ck.config_digest(config), field, resume=restart)
    tagged = mesh if mesh is not None else _from_table(config, "mesh", lambda: meshes.from_config(comm, config.mesh))
    solver = TriaxialSolver(tagged, config.material, config.loading, field, config.solver, law=law)
    try:
        if comm.rank == 0:
            logger.info("triaxial: %d dofs on %d rank(s), %s, provider %r, linear solver %s",
                        solver.num_dofs, comm.size, tagged.kind, config.provider.get("name"),
                        solver.linear_solver_name)
        try:
            if writer is None and config.write_xdmf and out is not None:
                with output.FieldWriter(out / "fields.xdmf", tagged.mesh) as xdmf:
                    if checkpoints is not None:
                        xdmf = ck.CheckpointedFieldWriter(xdmf, checkpoints)
                    solver.run(xdmf, checkpoints)
            else:
                solver.run(writer, checkpoints)
        except GranularMSError:
            raise
        except ValueError as exc:  # a value of the configuration (e.g. the provider's β) the model refuses
            raise ConfigError(f"{config.source}: {exc}") from exc
        summary = summarise(solver, time.perf_counter() - t0 if checkpoints is None else checkpoints.elapsed())
    finally:
        solver.close()
    summary["provider"] = config.provider
    summary["mesh"] = config.mesh
    summary["residuals"] = [r.residuals for r in solver.records[1:]]
    if out is not None:
        output.write_curves(out / "curves.csv", solver.records, comm)
        output.write_json(out / "summary.json", summary, comm)
    if checkpoints is not None:
        checkpoints.remove(comm)
    return ContinuumRun(summary, solver.records)


def run_continuum_triaxial(config: RunConfig, comm=MPI.COMM_WORLD, out_dir: str | Path | None = None) -> dict:
    """Run the continuum triaxial of ``config`` (:func:`run_continuum`); returns the summary
    dictionary (the content of ``summary.json``)."""
    return run_continuum(config, comm, out_dir).summary
