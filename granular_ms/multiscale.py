"""Glue: a run configuration → mesh, PIV field (provider) → continuum triaxial → output files."""

from __future__ import annotations

import logging
import time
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


def run_triaxial(config: RunConfig, comm=MPI.COMM_WORLD, out_dir: str | Path | None = None) -> dict:
    """Run the continuum triaxial of ``config``; writes ``curves.csv``, ``summary.json`` and
    ``fields.xdmf`` to ``out_dir`` (default: the configuration's output directory).

    Returns the summary dictionary (the content of ``summary.json``).
    """
    out = Path(out_dir if out_dir is not None else config.output_dir)
    on_root(comm, lambda: out.mkdir(parents=True, exist_ok=True), f"creating {out}")
    t0 = time.perf_counter()
    field = _from_table(config, "provider", lambda: providers.from_config(config.provider))
    tagged = _from_table(config, "mesh", lambda: meshes.from_config(comm, config.mesh))
    solver = TriaxialSolver(tagged, config.material, config.loading, field, config.solver)
    if comm.rank == 0:
        logger.info("triaxial: %d dofs on %d rank(s), %s, provider %r, linear solver %s",
                    solver.num_dofs, comm.size, tagged.kind, config.provider["name"], solver.linear_solver_name)
    try:
        if config.write_xdmf:
            with output.FieldWriter(out / "fields.xdmf", tagged.mesh) as writer:
                solver.run(writer)
        else:
            solver.run()
    except GranularMSError:
        raise
    except ValueError as exc:  # a value of the configuration (e.g. the provider's β) the model refuses
        raise ConfigError(f"{config.source}: {exc}") from exc
    finally:
        output.write_curves(out / "curves.csv", solver.records, comm)
    summary = summarise(solver, time.perf_counter() - t0)
    summary["provider"] = config.provider
    summary["mesh"] = config.mesh
    summary["residuals"] = [r.residuals for r in solver.records[1:]]
    output.write_json(out / "summary.json", summary, comm)
    solver.close()
    return summary
