"""Checkpoints of the live provider's cells: every accepted step writes the cells' accepted
states and the farm's; a field restored from them and driven by the same queries answers what
the uninterrupted field answers, bit for bit (built-in cells, serially and on 2 ranks; LAMMPS
cells serially, see docs/semi-concurrent.md for what is reproduced)."""

import json

import numpy as np
import pytest
from mpi4py import MPI

from granular_ms import tensors
from granular_ms.providers.base import PointQuery
from granular_ms.providers.constant import ConstantField
from granular_ms.providers.live_cells import LiveCellField
from granular_ms.semiconcurrent.dem_cell import DemGrainCell
from granular_ms.semiconcurrent.lammps_cell import lammps_available

from cli_cases import assert_success, live_box, run_cli

COMM = MPI.COMM_WORLD
P = -100e3
BOUNDS = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 2.0]])
CENTRES = np.array([[0.5, 0.5, 0.5], [0.5, 0.5, 1.5]])  # two elements, two points each
STEPS = 4


def query(k: int) -> PointQuery:
    """This rank's points at the start of step ``k`` (1, 2, ...): each element strained by
    axisymmetric compression, ε_s = 2e-3 per step, a little more in the upper one."""
    mine = np.arange(len(CENTRES))[COMM.rank::COMM.size]
    centres = np.repeat(CENTRES[mine], 2, axis=0)
    rate = np.repeat(1.0 + 0.25 * mine, 2)
    step = tensors.to_mandel(np.diag([0.5, 0.5, -1.0]) * 2e-3)
    inc = (rate[:, None] * step[None, :]) if k > 1 else np.zeros((len(centres), 6))
    strain = (k - 1) * rate[:, None] * step[None, :]
    stress = np.tile(tensors.to_mandel(np.eye(3) * P), (len(centres), 1))
    gamma = (k - 1) * 2e-3 * rate
    return PointQuery(centres.copy(), centres.copy(), gamma, float(gamma.mean()) if len(gamma) else 0.0, k,
                      BOUNDS, strain, inc, stress)


def make_builtin(i, p):
    return DemGrainCell.prepared(i, p, particles=60, seed=5)


def field(make, load, checkpoint=None):
    f = LiveCellField(make, ConstantField(0.9, 0.1), checkpoint=checkpoint, load_cell=load)
    f.comm = COMM
    return f


def steps(f, first, last):
    out = []
    for k in range(first, last + 1):
        out.append(tuple(np.array(a) for a in f(query(k))))
        f.commit()
    return out


def check_restart(make, load, directory):
    whole = steps(field(make, load), 1, STEPS)
    first = field(make, load, checkpoint=directory)
    steps(first, 1, 2)
    latest = json.loads((directory / "latest.json").read_text())
    assert latest == {"step": 2, "directory": "step_000002"}
    assert sorted(p.name for p in directory.iterdir()) == ["latest.json", "step_000002"]  # the older set is gone
    restored = field(make, load)
    restored.restore(directory)
    again = steps(restored, 3, STEPS)
    for (mu_a, beta_a), (mu_b, beta_b) in zip(whole[2:], again):
        assert np.array_equal(mu_a, mu_b) and np.array_equal(beta_a, beta_b)  # bit for bit
    assert restored.commits == STEPS
    assert not np.array_equal(whole[-1][0], np.full_like(whole[-1][0], 0.9))  # the cells answered
    return whole


@pytest.mark.mpi
def test_builtin_cells_restarted_from_the_checkpoint_go_on_bit_for_bit(shared_tmp):
    whole = check_restart(make_builtin, DemGrainCell.load, shared_tmp / "cells")
    mu = whole[-1][0]
    assert np.all((mu > 0.3) & (mu < 1.5))


@pytest.mark.mpi
def test_cells_in_the_small_strain_measure_with_a_beta_window_go_on_bit_for_bit(shared_tmp):
    # the wrappers (semiconcurrent/measure.py) keep state of their own: the cell's strain in
    # the continuum's measure, the window's last increments; both are written beside the cell
    from granular_ms.semiconcurrent.engines import cell_loader, cell_maker

    options = {"strain_measure": "small", "beta_window": 3}
    make = cell_maker("builtin", particles=60, seed=5, **options)
    check_restart(make, cell_loader("builtin", **options), shared_tmp / "wrapped")
    names = {p.name for p in (shared_tmp / "wrapped" / "step_000002").iterdir()}
    assert {"cell_000000.small_strain.json", "cell_000000.beta_window.json"} <= names


AVAILABLE, WHY = lammps_available()


@pytest.mark.skipif(not AVAILABLE, reason=WHY)
def test_lammps_cells_restarted_from_the_checkpoint_go_on_bit_for_bit(tmp_path):
    from granular_ms.semiconcurrent.lammps_cell import LammpsCell, LammpsCellSettings

    def make(i, p):
        return LammpsCell(LammpsCellSettings(n_particles=60, mean_stress=p), seed=10 + i)

    check_restart(make, LammpsCell.load, tmp_path / "cells")


RUN = live_box(lengths=[0.01, 0.01, 0.01], cells=[1, 1, 1], axial_strain=0.01, steps=3,
               provider='particles = 60\ncheckpoint = "cells"\n', output="xdmf = false\n")


def test_a_run_checkpoints_its_cells_in_its_output_directory(tmp_path):
    """``checkpoint = "cells"``: the set of the last accepted step in OUT/cells."""

    (tmp_path / "live.toml").write_text(RUN)
    assert_success(run_cli(["triaxial", "live.toml", "--out", "run"], cwd=tmp_path))
    cells = tmp_path / "run" / "cells"
    assert json.loads((cells / "latest.json").read_text()) == {"step": 3, "directory": "step_000003"}
    farm = json.loads((cells / "step_000003" / "farm.json").read_text())
    assert farm["owner"] == {"0": 0} and farm["extra"]["commits"] == 3
    cell = DemGrainCell.load(cells / "step_000003" / "cell_000000.npz")
    assert cell.accepted_increments == 2  # driven at the queries of steps 2 and 3
    assert cell.cell.n == 60


@pytest.mark.mpi
def test_a_farm_restored_on_another_rank_count_places_the_cells_again(shared_tmp):
    """Written by a farm on every rank, read by a farm of one process on each rank: every
    cell is placed again (on the only group) and answers what it answers uninterrupted."""
    from granular_ms.semiconcurrent.farm import Farm

    step = tensors.to_mandel(np.diag([0.5, 0.5, -1.0]) * 2e-3)
    ids = [3, 8]
    whole = Farm(make_builtin, COMM)
    mine = {i: (step, P) for i in ids[COMM.rank::COMM.size]}
    whole.drive(mine)
    whole.save(shared_tmp / "farm", 1)
    expected = whole.drive(mine)
    again = Farm(make_builtin)  # one process: its own placement
    got = again.restore(shared_tmp / "farm", DemGrainCell.load)
    assert got == {"step": 1, "extra": {}}
    assert sorted(again.cells) == ids and again.owner == {3: 0, 8: 0}
    answers = again.drive({i: (step, P) for i in ids})
    assert {i: answers[i] for i in mine} == expected  # bit for bit
