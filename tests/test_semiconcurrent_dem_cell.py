"""The periodic DEM cell in the farm (granular_ms.semiconcurrent.dem_cell): it is a GrainCell,
the farm's answers are those of the same cell driven directly, and a cell that does not reach
equilibrium is reverted to its accepted state."""

from __future__ import annotations

import numpy as np

from granular_ms import tensors
from granular_ms.dem.periodic import load_cell
from granular_ms.dem.periodic_loading import CellSettings, deviatoric_increment
from granular_ms.semiconcurrent.cell import GrainCell
from granular_ms.semiconcurrent.dem_cell import DemGrainCell
from granular_ms.semiconcurrent.farm import Farm

P = -100e3
STEP = np.diag([0.5, 0.5, -1.0]) * 1e-3  # ε_s = 1e-3
N = 150


def _make(i, **kw):
    return DemGrainCell.prepared(i, P, particles=N, seed=3, **kw)


def test_the_farm_answers_what_the_cell_answers_driven_directly(tmp_path):
    farm = Farm(lambda i, p: _make(i, checkpoint=tmp_path / f"cell_{i}.npz"))  # p is P here
    direct = {i: _make(i) for i in (4, 9)}
    assert all(isinstance(c, GrainCell) for c in direct.values())
    assert direct[4].cost == N / 300
    for k in range(2):
        got = farm.drive({i: (tensors.to_mandel(STEP), P) for i in (4, 9)})
        for i, cell in direct.items():
            r = deviatoric_increment(cell.cell, STEP, P)
            assert got[i] == (r["mu"], r["beta"])  # bit for bit: the cell depends on its seed only
            assert r["mu"] > 0 and abs(r["p"] / P - 1) <= 0.01
    assert farm.cells[4].accepted_increments == 2
    assert not np.array_equal(farm.cells[4].cell.h, farm.cells[9].cell.h)  # seeded per element
    saved, info = load_cell(tmp_path / "cell_4.npz")  # checkpointed at each accepted step
    assert info["accepted_increments"] == 2 and info["settings"]["block_steps"] == 200
    assert np.array_equal(saved.s, farm.cells[4].cell.s)


def test_a_cell_without_equilibrium_is_reverted_to_its_accepted_state():
    # no relaxation allowed and an unbalanced-force limit no moving packing meets: no equilibrium
    settings = CellSettings(max_relax_steps=0, unbalanced_tolerance=1e-9)
    farm = Farm(lambda i, p: _make(i, settings=settings), max_halvings=1)
    start = _make(1, settings=settings).cell.state_dict()
    got = farm.drive({1: (tensors.to_mandel(STEP), P)})
    assert got == {}  # no answer yet: the continuum keeps its fallback
    report = farm.reports[-1]
    assert report["element"] == 1 and report["parts"] == 2 and not report["converged"]
    assert "no quasi-static equilibrium" in report["info"]["reason"]
    after = farm.cells[1].cell.state_dict()
    for name in ("h", "s", "vel", "spring", "pair_i", "servo"):
        assert np.array_equal(after[name], start[name]), name
    assert after["scalars"]["step_count"] == start["scalars"]["step_count"]


def test_a_tensile_target_is_no_equilibrium():
    cell = _make(2)
    answer = cell.advance(tensors.to_mandel(STEP), 1e3)
    assert not answer.converged and "compressive" in answer.info["reason"]
