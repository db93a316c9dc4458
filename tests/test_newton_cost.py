"""What keeps a Newton iteration cheap: an unchanged Jacobian is not reassembled (bit for bit
the same run), and an iterative solver keeps its preconditioner while the Jacobian changes
little and stops at the tolerance the Newton iteration needs (the same iterations)."""

import numpy as np
import pytest
from mpi4py import MPI

from granular_ms.continuum import compat, linear_solver, meshes, triaxial
from granular_ms.continuum.triaxial import TriaxialSolver
from granular_ms.providers.constant import ConstantField
from granular_ms.settings import Loading, Material, SolverOptions

pytestmark = pytest.mark.mpi

LOADING = Loading(100e3, 0.05, 10)  # steps 1-5 elastic, then on the cone


def run(options=SolverOptions(), always_assemble=False):
    tagged = meshes.cylinder(MPI.COMM_WORLD, 0.011, 0.022, size=0.004, cell="hexahedron")
    solver = TriaxialSolver(tagged, Material(2.6e6, 0.3), LOADING, ConstantField(1.2, 0.2), options)
    assemblies = []
    assemble = solver._assemble_jacobian

    def counted(tangent):
        state = solver.A.stateGet()
        if always_assemble:
            solver._assembled = None
        assemble(tangent)
        assemblies.append(solver.A.stateGet() != state)

    solver._assemble_jacobian = counted
    try:
        records = solver.run()
    finally:
        linear = solver.linear
        rtol = solver.ksp.getTolerances()[0]
        solver.close()
    return records, assemblies, linear, rtol


def test_an_unchanged_jacobian_is_kept_and_the_run_is_the_same():
    kept, assemblies, _, _ = run()
    assert sum(assemblies) < len(assemblies)  # the elastic steps reuse the first Jacobian
    assert not any(assemblies[1:5])
    every, assemblies, _, _ = run(always_assemble=True)
    assert all(assemblies)
    if MPI.COMM_WORLD.size == 1:  # bit for bit
        for a, b in zip(kept, every):
            assert (a.q, a.p, a.eps_v, a.reaction, a.residuals) == (b.q, b.p, b.eps_v, b.reaction, b.residuals)
    else:  # MUMPS's parallel factorisation is not bitwise reproducible from run to run
        for a, b in zip(kept[1:], every[1:]):
            assert a.q == pytest.approx(b.q, rel=1e-12) and a.p == pytest.approx(b.p, rel=1e-12)
            assert a.newton_iterations == b.newton_iterations


def test_gamg_keeps_its_preconditioner_within_a_step_and_stops_at_the_tolerance_newton_needs(monkeypatch):
    direct, _, _, _ = run()
    gamg, _, linear, rtol = run(SolverOptions(linear="gamg"))
    solves = sum(r.newton_iterations for r in gamg)
    assert linear.setups + linear.reuses == solves
    assert linear.reuses > linear.setups >= 1
    assert rtol == pytest.approx(1e-10)  # the KSP keeps its own tolerance between solves
    # the elastic steps converge in their one iteration; a plastic step needs at most one
    # iteration more than with exact solves (the first plastic step, whose exact Newton
    # converges faster than quadratically), and the Krylov iterations are fewer than with
    # every solve taken to the Newton tolerance
    assert all(0 <= g.newton_iterations - d.newton_iterations <= 1 for d, g in zip(direct, gamg))
    assert all(d.newton_iterations == g.newton_iterations == 1 for d, g in zip(direct[1:6], gamg[1:6]))
    monkeypatch.setattr(triaxial, "QUADRATIC_FORCING", 0.0)
    tight, _, tight_linear, _ = run(SolverOptions(linear="gamg"))
    assert [r.newton_iterations for r in tight] == [r.newton_iterations for r in direct]
    assert linear.iterations < 0.85 * tight_linear.iterations
    for a, b in zip(direct[1:], gamg[1:]):
        assert b.q == pytest.approx(a.q, rel=1e-8) and b.eps_v == pytest.approx(a.eps_v, rel=1e-6, abs=1e-12)
        assert b.residuals[-1][-1] <= 1e-9


def test_a_kept_preconditioner_that_fails_is_set_up_again():
    tagged = meshes.cylinder(MPI.COMM_WORLD, 0.011, 0.022, size=0.004, cell="hexahedron")
    V = compat.vector_space(tagged.mesh, 1)
    solver = TriaxialSolver(tagged, Material(2.6e6, 0.3), LOADING, ConstantField(1.2, 0.2),
                            SolverOptions(linear="gamg"))
    try:
        A = solver.A
        compat.assemble_matrix_into(A, solver.J, solver.bcs)
        ksp, name = linear_solver.create(A, V, "gamg", prefix="gms_test_")
        lin = linear_solver.JacobianSolver(ksp, A, name)
        b, x = solver.b.duplicate(), solver.b.duplicate()
        x.set(1e-6)
        A.mult(x, b)
        assert lin.solve(b, x) > 0 and (lin.setups, lin.reuses) == (1, 0)
        assert lin.solve(b, x) > 0 and (lin.setups, lin.reuses) == (1, 1)  # same matrix: kept
        A.scale(1.25)  # 20 % away: the kept preconditioner is tried first
        assert linear_solver.PC_REUSE_CHANGE < lin.change() < linear_solver.PC_TRIAL_CHANGE
        assert lin.solve(b, x) > 0
        # it serves (Debian 12's PETSc, GMRES does not see a scale) or, when the trial needs
        # more than its iteration budget (seen with Debian 13's on 2 ranks), it is set up again
        assert (lin.setups, lin.reuses, lin.failed_trials) in ((1, 2, 0), (2, 1, 1))
        s0, r0, f0 = lin.setups, lin.reuses, lin.failed_trials
        # the same matrix again: 20 % from the set-up one, or the set-up one itself
        rate, lin.rate = lin.rate, 0.01  # a trial capped at 6 iterations
        lin.solve(b, x)
        if (s0, f0) == (1, 0) and lin.failed_trials == f0 + 1:  # the trial fails: set up again
            assert (lin.setups, lin.reuses) == (s0 + 1, r0)
            assert lin.rate == pytest.approx(rate, rel=0.5)  # measured again on the new set-up
        elif (s0, f0) == (1, 0):
            # the trial reaches 1e-10 within its cap (Debian 13's PETSc on 2 ranks: 5 iterations,
            # as its kept solve of the scaled matrix took): kept
            assert (lin.setups, lin.reuses, lin.failed_trials) == (s0, r0 + 1, f0)
            assert ksp.getIterationNumber() <= 6
        else:  # the set-up matrix itself: kept without a trial
            assert (lin.setups, lin.reuses, lin.failed_trials) == (s0, r0 + 1, f0)
        s0, r0, f0 = lin.setups, lin.reuses, lin.failed_trials
        A.scale(3.0)  # far beyond PC_TRIAL_CHANGE: a new set-up straight away
        assert lin.change() > linear_solver.PC_TRIAL_CHANGE
        assert lin.solve(b, x) > 0 and (lin.setups, lin.reuses, lin.failed_trials) == (s0 + 1, r0, f0)
        lin.max_it = 1  # a kept preconditioner cannot reach 1e-10 in one iteration
        lin.solve(b, x)
        assert (lin.setups, lin.reuses, lin.failed_trials) == (s0 + 2, r0, f0 + 1)  # tried again with a new one
        assert ksp.getTolerances()[0] == pytest.approx(1e-10) and ksp.getTolerances()[3] == 1
        lin.destroy()
        ksp.destroy()
    finally:
        solver.close()


def test_a_direct_solver_ignores_the_tolerance_and_factorises_every_new_matrix():
    _, _, linear, _ = run(SolverOptions(linear="mumps"))
    assert not linear.iterative and linear.setups == linear.reuses == 0
    assert linear.change() == np.inf  # nothing is kept for comparison
