"""The live provider from a run configuration: ``[provider] name = "live"`` with DEM periodic
cells in the hot elements and a fallback provider elsewhere, through ``granular-ms triaxial``
serially and on 2 ranks, and its configuration checks."""

import csv

import numpy as np
import pytest
from mpi4py import MPI

from granular_ms import config
from granular_ms.continuum import meshes
from granular_ms.continuum.triaxial import TriaxialSolver
from granular_ms.providers import registry
from granular_ms.settings import Loading, Material

from cli_cases import assert_clean_error, assert_success, live_box, run_cli

CONFIG = live_box(lengths=[0.01, 0.01, 0.02], cells=[2, 2, 2], axial_strain=0.02, steps=4,
                  provider=('hot = "region"\nregion_min = [0.0, 0.0, 0.0]\n'
                            "region_max = [0.005, 0.005, 0.01]\nparticles = 100\n"),
                  output="xdmf = false\n")


def _curves(path):
    with open(path, newline="") as fh:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(fh)]


@pytest.mark.parametrize("engine", ["builtin", "lammps"])
def test_the_triaxial_command_runs_live_cells_alike_on_one_and_two_ranks(tmp_path, engine):
    (tmp_path / "live.toml").write_text(CONFIG.replace('name = "live"', f'name = "live"\nengine = "{engine}"'))
    for ranks in (1, 2):
        assert_success(run_cli(["triaxial", "live.toml", "--out", f"run{ranks}"], cwd=tmp_path, ranks=ranks))
    one, two = _curves(tmp_path / "run1" / "curves.csv"), _curves(tmp_path / "run2" / "curves.csv")
    assert len(one) == len(two) == 5
    for a, b in zip(one, two):
        # q in Pa: at the isotropic start it is the round-off of the averaged stress (3e-11 Pa)
        assert b["q"] == pytest.approx(a["q"], rel=1e-9, abs=1e-6)
        assert b["eps_v"] == pytest.approx(a["eps_v"], rel=1e-9, abs=1e-15)
    # the last step is plastic in the hot element: the curve leaves the elastic line
    elastic = one[1]["q"] / one[1]["eps_s"]
    assert one[-1]["q"] < 0.99 * elastic * one[-1]["eps_s"]


@pytest.mark.mpi
def test_the_hot_element_takes_its_cells_answer_and_the_others_the_fallback(tmp_path):
    path = tmp_path / "live.toml"
    if MPI.COMM_WORLD.rank == 0:
        path.write_text(CONFIG)
    path = MPI.COMM_WORLD.bcast(str(path))
    cfg = config.load(path)
    field = registry.from_config(cfg.provider)
    tagged = meshes.box(MPI.COMM_WORLD, (0.01, 0.01, 0.02), (2, 2, 2))
    solver = TriaxialSolver(tagged, Material(2.6e6, 0.3), Loading(100e3, 0.02, 4), field)
    try:
        solver.run()
        mu, beta, centres = solver.mu.copy(), solver.beta.copy(), solver.points.cell_centres
    finally:
        solver.close()
    answers = {k: v for d in MPI.COMM_WORLD.allgather(field.farm.answers) for k, v in d.items()}
    assert list(answers) == [0]  # element 0: the brick at the origin, the only one in the region
    hot = np.all(centres < [0.005, 0.005, 0.01], axis=1)
    assert np.all(mu[~hot] == 0.9) and np.all(beta[~hot] == 0.1)
    assert np.all(mu[hot] == answers[0][0]) and np.all(beta[hot] == answers[0][1])
    assert 0.3 < answers[0][0] < 1.6 and -1.0 < answers[0][1] < 1.0  # a sheared dense packing
    cells = MPI.COMM_WORLD.allgather({i: c.accepted_increments for i, c in field.farm.cells.items()})
    assert sum(len(c) for c in cells) == 1 and [n for c in cells for n in c.values()] == [3]


@pytest.mark.parametrize("edit, needles", [
    (("[provider.fallback]\nname = \"constant\"\nmu = 0.9\nbeta = 0.1\n", ""), ("[provider] fallback", "missing")),
    (('name = "constant"\nmu = 0.9', 'name = "constant"\nmu = 3.5'), ("[provider.fallback] mu",)),
    (('name = "constant"\nmu = 0.9\nbeta = 0.1', 'name = "live"'), ("[provider.fallback] name", "live itself")),
    (("region_min = [0.0, 0.0, 0.0]\n", ""), ("[provider] region_min", "hot = 'region' needs it")),
    (("particles = 100", "particles = 5"), ("[provider] particles",)),
    (('hot = "region"', 'hot = "some"'), ("[provider] hot",)),
    (("region_max = [0.005, 0.005, 0.01]", "region_max = [0.005, -0.005, 0.01]"), ("[provider] region_max",)),
])
def test_bad_live_configurations_are_refused(tmp_path, edit, needles):
    (tmp_path / "bad.toml").write_text(CONFIG.replace(*edit))
    res = run_cli(["triaxial", "bad.toml", "--out", "out"], cwd=tmp_path)
    assert_clean_error(res, 2, "bad.toml", *needles)
    assert not (tmp_path / "out").exists()
