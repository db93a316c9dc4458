"""Live grain cells: element ids independent of the partition, hot elements, the farm (placement
by cost, answers independent of the rank count, retries in smaller increments) and the live
provider in a real continuum run, with a closed-form test cell (tests/analytic_cell.py)."""

import numpy as np
import pytest
from mpi4py import MPI

from granular_ms import tensors
from granular_ms.continuum import meshes
from granular_ms.continuum.triaxial import TriaxialSolver
from granular_ms.errors import InputError
from granular_ms.providers.constant import ConstantField
from granular_ms.providers.live_cells import LiveCellField
from granular_ms.semiconcurrent import elements
from granular_ms.semiconcurrent.farm import Farm
from granular_ms.semiconcurrent.hot import HotElements
from granular_ms.settings import Loading, Material

from analytic_cell import AnalyticCell, friction, peak

pytestmark = pytest.mark.mpi
COMM = MPI.COMM_WORLD
BOUNDS = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])


def grid_centres(n=4):
    c = (np.arange(n) + 0.5) / n
    z, y, x = np.meshgrid(c, c, c, indexing="ij")
    return np.column_stack([x.ravel(), y.ravel(), z.ravel()])


def mine(items):
    """This rank's share of ``items`` (every size-th, from the rank's index)."""
    return items[COMM.rank::COMM.size]


def test_element_ids_do_not_depend_on_the_partition_or_the_last_bits():
    centres = grid_centres()
    serial = elements.group(np.repeat(centres, 3, axis=0), BOUNDS)  # 3 points per element
    assert serial.count == 64 and np.array_equal(serial.ids, np.arange(64))
    assert np.allclose(serial.mean(np.repeat(np.arange(64.0), 3)), np.arange(64.0)[np.argsort(
        np.lexsort(centres.T[::-1]))])
    # this rank's elements (interleaved, in reverse order, centres moved by 1e-15): same ids
    local = mine(np.arange(64))[::-1]
    moved = centres[local] + 1e-15
    el = elements.group(np.repeat(moved, 2, axis=0), BOUNDS, COMM)
    assert el.count == 64
    expected = {int(serial.ids[k]): tuple(serial.centres[k]) for k in range(64)}
    for i, c in zip(el.ids, el.centres):
        assert np.allclose(expected[int(i)], c, atol=1e-12)
    assert sorted(np.concatenate(COMM.allgather(el.ids)).tolist()) == list(range(64))
    assert np.array_equal(el.spread(el.ids)[::2], el.ids[el.of_point[::2]])


def test_hot_elements_by_region_and_by_a_latched_gamma_threshold():
    ids, centres = np.arange(4), np.array([[0.1, 0, 0], [0.6, 0, 0], [0.9, 0, 0], [0.4, 0, 0]])
    region = HotElements("region", region=[[0.3, -1, -1], [0.7, 1, 1]])
    assert region.select(ids, centres, np.zeros(4)).tolist() == [False, True, False, True]
    latch = HotElements("gamma", threshold=0.05)
    assert latch.select(ids, centres, np.array([0.0, 0.06, 0.01, 0.0])).tolist() == [False, True, False, False]
    # γ of element 1 falls back below the threshold (a new mean): it stays hot
    assert latch.select(ids, centres, np.array([0.07, 0.01, 0.01, 0.0])).tolist() == [True, True, False, False]
    assert latch.latched == [0, 1]
    again = HotElements("gamma", threshold=0.05)  # from a checkpoint: the latched ones stay hot
    again.restore(latch.latched)
    assert again.select(ids, centres, np.zeros(4)).tolist() == [True, True, False, False]
    assert HotElements().select(ids, centres, np.zeros(4)).all()
    for bad in (dict(rule="some"), dict(rule="region"), dict(rule="gamma"),
                dict(rule="gamma", threshold=float("nan")), dict(rule="region", region=[[1, 1, 1], [0, 0, 0]])):
        with pytest.raises(InputError):
            HotElements(**bad)


def drive_of(i, k):
    """A deviatoric (triaxial compression) increment per element and step, and a mean stress."""
    d = (1.0 + 0.1 * (i % 5)) * 2e-3 * (1 + 0.5 * k)
    return tensors.to_mandel(np.diag([0.5 * d, 0.5 * d, -d])), -100e3 * (1 + 0.01 * i)


def run_farm(ids_here, steps=4, comm=COMM, **cell):
    made = {}

    def make(i, p):
        made[i] = AnalyticCell(i, **cell)
        return made[i]

    farm = Farm(make, comm)
    history = []
    for k in range(steps):
        history.append(farm.drive({i: drive_of(i, k) for i in ids_here}))
    return farm, history, made


def test_the_answers_do_not_depend_on_the_rank_count():
    ids = list(range(10))
    _, serial, _ = run_farm(ids, comm=None)
    # the same requests split over the ranks (every rank asks for its own elements)
    farm, parallel, made = run_farm(mine(ids))
    for s, p in zip(serial, parallel):
        assert p == {i: s[i] for i in mine(ids)}  # bit for bit
    # each answer is the closed form of the element's own drive
    for i, (mu, beta) in serial[-1].items():
        gamma = sum(float(tensors.deviatoric_strain(drive_of(i, k)[0])) for k in range(4))
        assert mu == pytest.approx(friction(gamma, peak(i)), rel=1e-12)
    assert all(made[i].drives[0][1] == drive_of(i, 0)[1] for i in made)  # the servo's target
    assert set(farm.owner) == set(ids) and len(farm.cells) == len(made)


def test_cells_are_placed_by_cost_whatever_the_partition():
    costs = {i: 1.0 + (i % 3) * 4.0 for i in range(12)}  # 1, 5, 9, 1, 5, 9, ...
    farm = Farm(lambda i, p: AnalyticCell(i, cost=costs[i]), COMM)
    here = list(range(12)) if COMM.rank == 0 else []  # every hot element on rank 0
    farm.drive({i: drive_of(i, 0) for i in here})
    load = [sum(costs[i] for i, r in farm.owner.items() if r == rank) for rank in range(COMM.size)]
    assert np.allclose(farm.load, load)
    assert max(load) - min(load) <= max(costs.values())  # no rank idles while another works
    if COMM.size > 1:
        assert len({r for r in farm.owner.values()}) == COMM.size


def test_a_cell_without_equilibrium_is_retried_in_parts_then_keeps_its_last_answer():
    # increments of ε_s 2e-3 .. 3.9e-3: cells accept 2.5e-3, so the larger ones go in halves
    farm, history, made = run_farm(list(range(4)), steps=2, comm=None, max_step=2.5e-3)
    retried = [r for r in farm.reports if r["converged"]]
    assert retried and all(r["parts"] >= 2 for r in retried)
    assert all(i in history[-1] for i in range(4))
    # halves give the same γ as one increment would: μ is the closed form
    for i in range(4):
        gamma = sum(float(tensors.deviatoric_strain(drive_of(i, k)[0])) for k in range(2))
        assert history[-1][i][0] == pytest.approx(friction(gamma, peak(i)), rel=1e-12)
    # a cell that never converges keeps its last answer and is reported
    farm, history, made = run_farm([0], steps=1, comm=None)
    before = history[-1][0]
    made[0].max_step = 0.0
    after = farm.drive({0: drive_of(0, 1)})
    assert after[0] == before and made[0].gamma == made[0].accepted
    assert farm.reports[-1]["converged"] is False and farm.reports[-1]["parts"] == 2 ** farm.max_halvings


def test_the_live_provider_drives_the_cells_of_a_continuum_run():
    tagged = meshes.cylinder(COMM, 0.011, 0.022, size=0.004, cell="hexahedron")
    cells = {}

    def make(i, p):
        cells[i] = AnalyticCell(i)
        return cells[i]

    field = LiveCellField(make, ConstantField(1.4, 0.1), HotElements("region", region=[[-1, -1, 0.0], [1, 1, 0.011]]))
    solver = TriaxialSolver(tagged, Material(2.6e6, 0.3), Loading(100e3, 0.02, 4), field)
    try:
        records = solver.run()
        mu, centres, sigma = solver.mu.copy(), solver.points.cell_centres.copy(), solver.sigma.copy()
        bounds = solver.query(5).bounds
    finally:
        solver.close()
    assert field.comm is solver.comm and field.commits == 4 and len(records) == 5
    n_hot = COMM.allreduce(len(field.hot_ids))
    n_all = COMM.allreduce(len(np.unique(centres, axis=0)))
    assert 0 < n_hot < n_all  # the lower half of the cylinder
    lower = centres[:, 2] <= 0.011
    assert np.all(mu[~lower] == 1.4)  # outside the region: the fallback
    # in the region: the cell's friction after the drives of steps 1-3 (step 4 uses them)
    expected = {}
    for i, cell in cells.items():
        gamma = sum(float(tensors.deviatoric_strain(d)) for d, _ in cell.drives)
        assert len(cell.drives) == 3 and gamma > 0
        assert all(p < 0 for _, p in cell.drives)  # compression: the element's mean stress
        expected[i] = friction(gamma, cell.mu_peak)
    expected = {k: v for d in COMM.allgather(expected) for k, v in d.items()}
    el = elements.group(centres, bounds, COMM)
    for k, i in enumerate(el.ids):
        at = el.of_point == k
        if int(i) in expected:
            assert np.allclose(mu[at], expected[int(i)], rtol=1e-12)
        else:
            assert np.all(mu[at] == 1.4)
    assert np.isfinite(sigma).all()


def test_a_cells_drive_on_its_grid_is_the_same_for_inputs_a_few_ulps_apart():
    from granular_ms.semiconcurrent.elements import DRIVE_BITS, on_grid

    rng = np.random.default_rng(5)
    drive = rng.normal(size=(200, 6)) * 10.0 ** rng.uniform(-6, -2, size=(200, 1))
    drive[7] = 0.0
    near = drive * (1 + rng.uniform(-4, 4, size=drive.shape) * np.finfo(float).eps)
    a, b = on_grid(drive), on_grid(near)
    largest = np.max(np.abs(drive), axis=1, keepdims=True)
    assert np.all(np.abs(a - drive) <= largest * 2.0 ** -DRIVE_BITS)  # within half a grid step of 2^-15
    assert np.count_nonzero(a != b) <= 1  # the odd value on a grid point's boundary, if any
    assert np.all(a[7] == 0.0)
    assert np.array_equal(on_grid(drive * 2.0**-3), a * 2.0**-3)  # powers of two scale exactly
    p = np.array([-170e3, -1.7e5 * (1 + 2 * np.finfo(float).eps), 0.0])
    assert on_grid(p)[0] == on_grid(p)[1] and on_grid(p)[2] == 0.0
