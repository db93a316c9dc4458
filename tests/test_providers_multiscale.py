"""DEM- and LIGGGHTS-driven multiscale runs on the paper's box of 8 bricks.

Each run ends with the continuum triaxial solved to the last step, and at every quadrature point
the μ, β the solver used in the last step are those of the point's own unit cell: the octant of
the grain-scale sample that corresponds to the octant of the FE box holding the point's brick,
looked up at the point's γ. The expected values are rebuilt here independently (octant from the
brick centre, PIV histories straight from the snapshots).
"""

from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

import dolfinx  # noqa: F401 - a missing dolfinx fails the module here

from granular_ms import config, providers
from granular_ms.continuum import meshes
from granular_ms.continuum.triaxial import TriaxialSolver
from granular_ms.settings import Loading, Material, SolverOptions
from granular_ms.micro import load_snapshots, piv_histories
from granular_ms.multiscale import run_continuum_triaxial

DEM = {"n_particles": 200, "axial_strain": 0.03, "snapshot_spacing": 0.005,
       "inertial_number": 5e-3, "seed": 2, "block_steps": 500}
LENGTHS = (0.01, 0.01, 0.01)


class Recorder:
    """A PIV field that remembers the queries it answered."""

    def __init__(self, field):
        self.field, self.drive, self.queries = field, field.drive, []

    def __call__(self, query):
        self.queries.append(query)
        return self.field(query)


def expected_octant(centres, bounds):
    mid = 0.5 * (bounds[0] + bounds[1])
    i = (centres > mid).astype(int)
    return i[:, 0] + 2 * (i[:, 1] + 2 * i[:, 2])  # x fastest, as micro.cells.grid_cells


def solve_on_bricks(field, confining, steps=4, axial_strain=0.02, shear_modulus=2e7):
    tagged = meshes.box(MPI.COMM_WORLD, LENGTHS, (2, 2, 2))
    rec = Recorder(field)
    solver = TriaxialSolver(tagged, Material(shear_modulus, 0.3), Loading(confining, axial_strain, steps),
                            rec, SolverOptions())
    try:
        records = solver.run()
    finally:
        solver.close()
    return solver, records, rec


def check_bricks_follow_their_cells(solver, records, rec, histories, steps):
    comm = MPI.COMM_WORLD
    assert len(records) == steps + 1 and len(rec.queries) == steps
    last = rec.queries[-1]
    pts = solver.points
    cell = expected_octant(pts.cell_centres, last.bounds)
    assert np.allclose(last.bounds, [[0, 0, 0], LENGTHS])
    mu_exp = np.empty(pts.n)
    beta_exp = np.empty(pts.n)
    for k in range(8):
        sel = cell == k
        h = histories[f"cell_{k}"]
        mu_exp[sel] = h.mu_at(last.gamma[sel])
        beta_exp[sel] = h.beta_at(last.gamma[sel])
    np.testing.assert_allclose(solver.mu, mu_exp, rtol=1e-12)
    np.testing.assert_allclose(solver.beta, beta_exp, rtol=1e-12)
    # the look-up is not trivial: the points have strained, and the eight bricks differ
    assert comm.allreduce(float(last.gamma.min()), op=MPI.MIN) > 0
    per_brick = {}
    for k in np.unique(cell):
        per_brick[int(k)] = float(np.mean(solver.mu[cell == k]))
    gathered = {}
    for part in comm.allgather(per_brick):
        gathered.update(part)
    assert sorted(gathered) == list(range(8))
    values = np.array([gathered[k] for k in range(8)])
    assert np.ptp(values) > 1e-3 * np.abs(values).max()
    # μ changed during the run (it follows γ, not frozen at the first stage)
    first = rec.field(rec.queries[0])[0]
    assert comm.allreduce(float(np.abs(solver.mu - first).max()), op=MPI.MAX) > 0


@pytest.fixture(scope="module")
def dem_run(tmp_path_factory):
    comm = MPI.COMM_WORLD
    path = comm.bcast(str(tmp_path_factory.mktemp("dem_run")) if comm.rank == 0 else None)
    return path


@pytest.mark.mpi
def test_dem_driven_multiscale_on_eight_bricks(dem_run):
    # the provider runs the built-in DEM (rank 0) into `run`, then reads its snapshots
    field = providers.create("dem", run=dem_run + "/dem", triaxial=DEM, cells="octants")
    histories = piv_histories(load_snapshots(dem_run + "/dem"), "octants")
    steps = 4
    solver, records, rec = solve_on_bricks(field, confining=170e3, steps=steps)
    check_bricks_follow_their_cells(solver, records, rec, histories, steps)


@pytest.mark.mpi
def test_dem_provider_through_a_run_configuration(dem_run, shared_tmp):
    cfg = config.from_dict({
        "mesh": {"kind": "box", "lengths": list(LENGTHS), "cells": [2, 2, 2]},
        "material": {"shear_modulus": 2e7, "poisson": 0.3},
        "loading": {"confining": 170e3, "axial_strain": 0.01, "steps": 2},
        "provider": {"name": "dem", "run": dem_run + "/dem", "triaxial": DEM,
                     "cells": "octants", "mapping": "nearest"},
        "output": {"dir": str(shared_tmp / "out"), "xdmf": False},
    })
    summary = run_continuum_triaxial(cfg)
    assert summary["steps"] == 2 and summary["provider"]["name"] == "dem"


def test_liggghts_driven_multiscale_on_eight_bricks(tmp_path):
    from liggghts_case import run

    work = run(tmp_path / "liggghts", procs=1)
    field = providers.from_config({"name": "liggghts", "atoms": str(work / "atoms_*.dump"),
                                   "contacts": str(work / "contacts_*.dump"),
                                   "columns": "id force contactPoint", "cells": "octants"})
    from granular_ms.liggghts import read_snapshots

    histories = piv_histories(read_snapshots(work / "atoms_*.dump", work / "contacts_*.dump"),
                              "octants")
    steps = 4
    solver, records, rec = solve_on_bricks(field, confining=1e6, steps=steps, axial_strain=0.01,
                                           shear_modulus=5e7)
    check_bricks_follow_their_cells(solver, records, rec, histories, steps)
