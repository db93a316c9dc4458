"""Glue: a run configuration → mesh, PIV field (provider) → continuum triaxial → output files."""

from __future__ import annotations

import logging
import time
from pathlib import Path

from mpi4py import MPI

from granular_ms import providers
from granular_ms.config import RunConfig
from granular_ms.continuum import meshes, output
from granular_ms.continuum.triaxial import TriaxialSolver, summarise

logger = logging.getLogger(__name__)


def run_triaxial(config: RunConfig, comm=MPI.COMM_WORLD, out_dir: str | Path | None = None) -> dict:
    """Run the continuum triaxial of ``config``; writes ``curves.csv``, ``summary.json`` and
    ``fields.xdmf`` to ``out_dir`` (default: the configuration's output directory).

    Returns the summary dictionary (the content of ``summary.json``).
    """
    out = Path(out_dir if out_dir is not None else config.output_dir)
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    comm.Barrier()
    t0 = time.perf_counter()
    field = providers.from_config(config.provider)
    tagged = meshes.from_config(comm, config.mesh)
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
    finally:
        output.write_curves(out / "curves.csv", solver.records, comm)
    summary = summarise(solver, time.perf_counter() - t0)
    summary["provider"] = config.provider
    summary["mesh"] = config.mesh
    summary["residuals"] = [r.residuals for r in solver.records[1:]]
    output.write_json(out / "summary.json", summary, comm)
    solver.close()
    return summary
