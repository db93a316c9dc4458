"""The live-provider seam: what a query carries, the communicator, commit and rollback.

A stateful provider counts the solver's events through a run whose steps are too large for the
allowed Newton iterations, so that some are cut: every accepted step or sub-step is one commit,
every cut one rollback. Offline providers (a plain function, a frozen dataclass) run unchanged.
"""

from dataclasses import dataclass

import numpy as np
import pytest
from mpi4py import MPI

from granular_ms.continuum import meshes
from granular_ms.continuum.triaxial import TriaxialSolver
from granular_ms.providers.base import LiveField, PIVField, give_comm
from granular_ms.settings import Loading, Material, SolverOptions
from granular_ms.tensors import IDENTITY_MANDEL

pytestmark = pytest.mark.mpi

SIGMA_C, MU, BETA = 100e3, 1.2, 0.2


class CountingField:
    """Constant μ, β; remembers the queries and counts commits and rollbacks."""

    drive = "global"
    comm = None

    def __init__(self):
        self.queries, self.commits, self.rollbacks, self.events = [], 0, 0, []

    def __call__(self, query):
        self.queries.append(query)
        self.events.append(("query", query.stage))
        n = len(query.points)
        return np.full(n, MU), np.full(n, BETA)

    def commit(self):
        self.commits += 1
        self.events.append(("commit",))

    def rollback(self):
        self.rollbacks += 1
        self.events.append(("rollback",))


def cylinder():
    return meshes.cylinder(MPI.COMM_WORLD, 0.011, 0.022, size=0.004, cell="hexahedron")


def test_commits_and_rollbacks_follow_the_accepted_and_cut_steps():
    field = CountingField()
    assert isinstance(field, LiveField) and isinstance(field, PIVField)
    loading = Loading(SIGMA_C, 0.04, 4)  # step 4 on the cone needs 4 Newton iterations: cut
    solver = TriaxialSolver(cylinder(), Material(2.6e6, 0.3), loading, field, SolverOptions(max_iterations=3))
    try:
        records = solver.run()
    finally:
        solver.close()
    assert field.comm is solver.comm  # given before the first query
    cuts = sum(r.cuts for r in records[1:])
    assert cuts >= 1, "the run was meant to cut a step"
    assert field.rollbacks == cuts
    assert field.commits == loading.steps + cuts  # each cut turns one attempt into two sub-steps
    assert [q.stage for q in field.queries] == list(range(1, loading.steps + 1))  # once per step
    # every step's events: one query, then as many commits as accepted sub-steps
    steps = " ".join(e[0] for e in field.events).split("query")[1:]
    assert [s.split().count("commit") for s in steps] == [1 + r.cuts for r in records[1:]]
    assert [s.split().count("rollback") for s in steps] == [r.cuts for r in records[1:]]
    # a query's increment is the whole step since the previous query, cut or not
    for before, after in zip(field.queries, field.queries[1:]):
        assert np.allclose(after.strain - before.strain, after.strain_increment, rtol=0, atol=1e-15)


def test_a_query_carries_the_accepted_strain_its_increment_and_the_stress():
    field = CountingField()
    solver = TriaxialSolver(cylinder(), Material(2.6e6, 0.3), Loading(SIGMA_C, 0.02, 3), field)
    try:
        solver.run()
        final = solver.eps.copy(), solver.sigma.copy()
    finally:
        solver.close()
    first, second, third = field.queries
    n = solver.points.n
    assert np.array_equal(first.strain, np.zeros((n, 6)))
    assert np.array_equal(first.strain_increment, np.zeros((n, 6)))
    assert np.array_equal(first.stress, np.tile(-SIGMA_C * IDENTITY_MANDEL, (n, 1)))
    for before, after in ((first, second), (second, third)):  # one accepted step in between
        assert np.allclose(after.strain - before.strain, after.strain_increment, rtol=0, atol=1e-15)
        assert np.abs(after.strain_increment[:, 2]).min() > 0  # axial shortening everywhere
        assert not np.shares_memory(after.strain, before.strain)  # the query's own copies
    assert not np.array_equal(third.stress, second.stress)
    assert final[0].shape == third.strain.shape and final[1].shape == third.stress.shape


@dataclass(frozen=True)
class FrozenLive:
    drive: str = "global"
    comm: object = None

    def __call__(self, query):
        n = len(query.points)
        return np.full(n, MU), np.full(n, BETA)


def test_offline_providers_run_unchanged():
    def plain(query):  # a plain callable: no drive, no hooks, no comm
        n = len(query.points)
        return np.full(n, MU), np.full(n, BETA)

    results = []
    for field in (plain, FrozenLive()):
        solver = TriaxialSolver(cylinder(), Material(2.6e6, 0.3), Loading(SIGMA_C, 0.05, 5), field)
        try:
            results.append([r.q for r in solver.run()])
        finally:
            solver.close()
    if MPI.COMM_WORLD.size == 1:
        assert results[0] == results[1]  # the same solve, bit for bit
    else:  # MUMPS on several ranks is not bitwise: the same to the Newton tolerance
        assert results[0] == pytest.approx(results[1], rel=SolverOptions().rtol)
    assert results[0][-1] == pytest.approx(200e3, rel=5e-3)


def test_give_comm_sets_only_a_declared_empty_comm():
    comm = MPI.COMM_WORLD
    frozen = FrozenLive()
    give_comm(frozen, comm)
    assert frozen.comm is comm

    class Own:
        def __init__(self):
            self.comm = MPI.COMM_SELF

    own = Own()
    give_comm(own, comm)
    assert own.comm is MPI.COMM_SELF  # a provider's own communicator is kept

    def plain(query):
        return None

    give_comm(plain, comm)
    assert not hasattr(plain, "comm")
