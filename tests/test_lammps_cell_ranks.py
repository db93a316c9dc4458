"""The LAMMPS cell's checkpoint (LammpsCell.save/load) and the cell on more ranks than one.

Serially: a cell loaded from its checkpoint goes on bit for bit; ``ranks_per_cell`` is checked
in a run configuration. The same checkpoint loaded on all the run's ranks (2 under
``mpirun -n 2``, ``-m mpi``), alone and as a farm's cell chosen by ``ranks_per_cell`` = that
count, answers as on one rank, to the tolerances stated below."""

import numpy as np
import pytest
from mpi4py import MPI

from granular_ms import config
from granular_ms.errors import InputError
from granular_ms.providers import registry
from granular_ms.semiconcurrent.farm import Farm
from granular_ms.semiconcurrent.lammps_cell import lammps_available
from granular_ms.tensors import to_mandel

AVAILABLE, WHY = lammps_available()
needs_lammps = pytest.mark.skipif(not AVAILABLE, reason=WHY)
COMM = MPI.COMM_WORLD
P = -100e3
STEP = to_mandel(np.diag([0.5, 0.5, -1.0]) * 2e-3)  # ε_s = 0.2 %


def saved_cell(directory):
    """A 60-grain packing made on rank 0 alone, one increment accepted, saved (its path on every rank)."""
    from granular_ms.semiconcurrent.lammps_cell import LammpsCell, LammpsCellSettings

    path = directory / "cell.npz"
    if COMM.rank == 0:
        with LammpsCell(LammpsCellSettings(n_particles=60, mean_stress=P), seed=3) as cell:
            cell.advance(STEP, P)
            cell.accept()
            cell.save(path)
    COMM.Barrier()
    return path


def drive(cell, n=2):
    out = []
    for _ in range(n):
        a = cell.advance(STEP, P)
        cell.accept()
        out.append(a)
    return out


@needs_lammps
@pytest.mark.parametrize("damping", ["reference", "pair"])
def test_a_cell_loaded_from_its_checkpoint_goes_on_bit_for_bit(tmp_path, damping):
    from granular_ms.semiconcurrent.lammps_cell import LammpsCell, LammpsCellSettings

    with LammpsCell(LammpsCellSettings(n_particles=60, mean_stress=P, pair_damping=damping), seed=4) as cell:
        drive(cell, 1)
        cell.save(tmp_path / "c.npz")
        whole = drive(cell)
        box = cell.box()
    with LammpsCell.load(tmp_path / "c.npz") as again:
        restarted = drive(again)
        assert np.array_equal(again.box(), box)
    for a, b in zip(whole, restarted):
        assert (a.mu, a.eps_v, a.eps_s, a.converged, a.info) == (b.mu, b.eps_v, b.eps_s, b.converged, b.info)


def test_ranks_per_cell_is_checked(tmp_path):
    base = ('[mesh]\nkind = "box"\nlengths = [0.01, 0.01, 0.02]\ncells = [1, 1, 1]\n'
            '[material]\nshear_modulus = 2.6e6\npoisson = 0.3\n[loading]\nconfining = 100e3\n'
            'axial_strain = 0.02\nsteps = 2\n[provider]\nname = "live"\n{extra}\n'
            '[provider.fallback]\nname = "constant"\nmu = 0.9\nbeta = 0.1\n')
    path = tmp_path / f"run{COMM.rank}.toml"
    path.write_text(base.format(extra='engine = "lammps"\nranks_per_cell = 2'))
    assert config.load(path).provider["ranks_per_cell"] == 2
    path.write_text(base.format(extra='engine = "lammps"\npair_damping = "pair"'))
    assert config.load(path).provider["pair_damping"] == "pair"
    for extra, message in (('ranks_per_cell = 2', 'needs engine = "lammps"'),
                           ('engine = "lammps"\nranks_per_cell = 0', "ranks_per_cell"),
                           ('pair_damping = "pair"', 'pair_damping.*needs engine = "lammps"'),
                           ('engine = "lammps"\npair_damping = "tsuji"', "pair_damping")):
        path.write_text(base.format(extra=extra))
        with pytest.raises(config.ConfigError, match=message):
            config.load(path)
    with pytest.raises(ValueError, match="needs engine = 'lammps'"):
        registry.from_config({"name": "live", "ranks_per_cell": 2, "fallback": {"name": "constant", "mu": 1.0,
                                                                                "beta": 0.0}})
    with pytest.raises(ValueError, match="pair_damping = 'pair' needs engine = 'lammps'"):
        registry.from_config({"name": "live", "pair_damping": "pair", "fallback": {"name": "constant", "mu": 1.0,
                                                                                  "beta": 0.0}})
    with pytest.raises(InputError, match="multiple"):
        Farm(lambda i, p: None, MPI.COMM_SELF, ranks_per_cell=2)


@needs_lammps
@pytest.mark.mpi
def test_a_cell_on_all_ranks_answers_as_on_one(shared_tmp):
    """The same accepted state on one rank and on all ranks of the run (2 under ``mpirun -n 2``):
    LAMMPS splits the box between the ranks, so the forces are summed in another order and the
    runs part by round-off, which the grains' collisions amplify. Over two increments of
    ε_s = 0.2 % (about 4000 steps) μ and β agree to 1e-6 (relative, and absolute for β), and
    the step counts are the same. Serially the cell and the farm's group are one rank, and the
    answers are those of the one-rank cell."""
    from granular_ms.semiconcurrent.lammps_cell import LammpsCell

    ranks = COMM.size
    path = saved_cell(shared_tmp)
    shared = LammpsCell.load(path, comm=COMM)
    assert shared.lmp.extract_setting("world_size") == ranks
    on_all = drive(shared)
    shared.close()
    # the farm: ranks_per_cell = all ranks puts the cell on every rank; rank 0 asks for it
    farm = Farm(lambda i, p, comm=None: LammpsCell.load(path, comm=comm), COMM, ranks_per_cell=ranks)
    assert farm.groups == 1
    assert (1 if farm.cell_comm is None else farm.cell_comm.size) == ranks  # one rank: no sub-communicator
    got = [farm.drive({7: (STEP, P)} if COMM.rank == 0 else {}) for _ in range(2)]
    farm.cells[7].close()
    if COMM.rank == 0:
        with LammpsCell.load(path) as one:
            on_one = drive(one)
        for a, b, g in zip(on_one, on_all, got):
            assert b.mu == pytest.approx(a.mu, rel=1e-6)
            assert b.eps_v / b.eps_s == pytest.approx(a.eps_v / a.eps_s, abs=1e-6)
            assert b.info["steps"] == a.info["steps"]
            assert g[7] == (b.mu, b.eps_v / b.eps_s)  # the farm's cell is the all-rank cell
    else:
        assert got == [{}, {}]
