"""Linear solvers for the Newton iterations: MUMPS LU, or GMRES with algebraic multigrid.

The Jacobian of the nonassociative model is nonsymmetric (unless μ = β), so CG is never used.
For the iterative solvers the rigid-body modes are attached as the near-nullspace, which is
what makes smoothed-aggregation multigrid work for elasticity.

:class:`JacobianSolver` is the solve of one Newton iteration. With an iterative solver it
keeps the preconditioner while the Jacobian stays close to the one it was set up for, or while
a kept preconditioner still solves in about the iterations a new one took (setting multigrid up
costs as much as solving), and it stops at the tolerance the Newton iteration asks for. A
direct solver factorises every new Jacobian.
"""

from __future__ import annotations

import math

import numpy as np
from petsc4py import PETSc

#: Accepted names of the ``[solver] linear`` option.
LINEAR_SOLVERS = ("mumps", "gamg", "hypre", "auto")

#: Above this many global dofs, ``auto`` switches from MUMPS to GMRES + GAMG. Measured with
#: benchmarks/fem_triaxial.py: at 29k dofs a Newton iteration takes 8.4 s with MUMPS and
#: 1.8 s with GAMG on one core, so the direct solver only pays on small meshes.
AUTO_DIRECT_LIMIT = 20_000


#: An iterative solver keeps its preconditioner while the Jacobian differs from the one it was
#: set up for by at most this relative change (Frobenius norm); within a load step the
#: Jacobians of the Newton iterations after the first plastic one differ by a few per cent.
PC_REUSE_CHANGE = 0.1

#: Up to this relative change, a kept preconditioner is tried first, with an iteration cap of
#: PC_TRIAL_FACTOR × the iterations per digit of the solve right after its set-up; a trial
#: that does not converge within the cap is solved again with a new set-up. (A preconditioner
#: set up on a plastic Jacobian serves the elastic predictor of the next step as well as a new
#: one, about 35 % away; one set up on an elastic Jacobian does not serve a plastic one.)
PC_TRIAL_CHANGE = 0.5
PC_TRIAL_FACTOR = 2.0


def rigid_body_modes(V) -> PETSc.NullSpace:
    """The six rigid-body modes of a 3D vector space, orthonormalised, as a PETSc nullspace."""
    index_map = V.dofmap.index_map
    bs = V.dofmap.index_map_bs
    n_owned = index_map.size_local
    x = V.tabulate_dof_coordinates()[:n_owned]
    basis = []
    for k in range(6):
        vec = PETSc.Vec().createMPI((n_owned * bs, PETSc.DECIDE), bsize=bs, comm=V.mesh.comm)
        a = np.zeros((n_owned, bs))
        if k < 3:
            a[:, k] = 1.0
        else:  # rotations about x, y, z
            i, j = [(1, 2), (2, 0), (0, 1)][k - 3]
            a[:, i], a[:, j] = -x[:, j], x[:, i]
        vec.setArray(a.reshape(-1))
        basis.append(vec)
    # modified Gram–Schmidt (the near-nullspace must be orthonormal)
    for k, v in enumerate(basis):
        for w in basis[:k]:
            v.axpy(-v.dot(w), w)
        v.normalize()
    return PETSc.NullSpace().create(vectors=basis, comm=V.mesh.comm)


def choose(name: str, num_dofs: int) -> str:
    if name not in LINEAR_SOLVERS:
        raise ValueError(f"[solver] linear = {name!r}; expected one of {', '.join(LINEAR_SOLVERS)}")
    if name == "auto":
        return "mumps" if num_dofs <= AUTO_DIRECT_LIMIT else "gamg"
    return name


def create(A: PETSc.Mat, V, name: str = "mumps", rtol: float = 1e-10, prefix: str = "gms_") -> tuple[PETSc.KSP, str]:
    """A KSP for the Jacobian ``A`` on the displacement space ``V``, and the solver actually chosen.

    ``name`` is one of :data:`LINEAR_SOLVERS`; ``auto`` picks MUMPS for small problems.
    """
    name = choose(name, V.dofmap.index_map.size_global * V.dofmap.index_map_bs)
    ksp = PETSc.KSP().create(V.mesh.comm)
    ksp.setOptionsPrefix(prefix)
    ksp.setOperators(A)
    pc = ksp.getPC()
    if name == "mumps":
        ksp.setType("preonly")
        pc.setType("lu")
        pc.setFactorSolverType("mumps")
    else:
        A.setNearNullSpace(rigid_body_modes(V))
        ksp.setType("gmres")
        ksp.setGMRESRestart(200)
        ksp.setTolerances(rtol=rtol, atol=1e-50, max_it=2000)
        if name == "gamg":
            pc.setType("gamg")
            opts = PETSc.Options()
            opts[f"{prefix}mg_levels_ksp_type"] = "chebyshev"
            opts[f"{prefix}mg_levels_pc_type"] = "jacobi"
        else:
            pc.setType("hypre")
            pc.setHYPREType("boomeramg")
    ksp.setFromOptions()
    return ksp, name


class JacobianSolver:
    """The linear solve of a Newton iteration: ``ksp`` on the matrix ``A``.

    ``name`` is the solver :func:`create` chose. For an iterative solver, :meth:`solve` takes
    the relative tolerance of the iteration (the solver's own rtol when None, never tighter)
    and, with the relative change of ``A`` from the matrix of the last set-up,

    - up to :data:`PC_REUSE_CHANGE`: keeps the preconditioner;
    - up to :data:`PC_TRIAL_CHANGE`: tries the kept one within an iteration cap
      (:data:`PC_TRIAL_FACTOR` × the set-up solve's iterations per digit × the digits asked);
    - beyond, or when a solve with a kept one fails or hits the cap: sets up a new one.

    The KSP is left with its own tolerances and without the reuse flag after a solve.
    ``setups``, ``reuses`` and ``failed_trials`` count the decisions, ``iterations`` the
    Krylov iterations of every solve (failed trials included).
    """

    def __init__(self, ksp: PETSc.KSP, A: PETSc.Mat, name: str):
        self.ksp, self.A, self.name = ksp, A, name
        self.iterative = name != "mumps"
        self.rtol, _, _, self.max_it = ksp.getTolerances()
        self.rate = None  # iterations per digit of the solve right after the last set-up
        self._reference = None  # a copy of the matrix the preconditioner was set up for
        self._difference = None
        self._reference_norm = 0.0
        self.setups = self.reuses = self.failed_trials = self.iterations = 0

    def change(self) -> float:
        """Relative change of ``A`` from the matrix of the last preconditioner set-up (inf if none)."""
        if self._reference is None or self._reference_norm == 0.0:
            return float("inf")
        same = PETSc.Mat.Structure.SAME_NONZERO_PATTERN
        self.A.copy(self._difference, structure=same)
        self._difference.axpy(-1.0, self._reference, structure=same)
        return self._difference.norm() / self._reference_norm

    def _remember(self) -> None:
        same = PETSc.Mat.Structure.SAME_NONZERO_PATTERN
        if self._reference is None:
            self._reference = self.A.duplicate(copy=True)
            self._difference = self.A.duplicate()
        else:
            self.A.copy(self._reference, structure=same)
        self._reference_norm = self._reference.norm()

    def _tolerances(self, rtol: float, max_it: int) -> None:
        _, atol, dtol, _ = self.ksp.getTolerances()
        self.ksp.setTolerances(rtol=rtol, atol=atol, divtol=dtol, max_it=max_it)

    def _solve(self, b, x, rtol: float, max_it: int, reuse: bool) -> int:
        self._tolerances(rtol, max_it)
        self.ksp.getPC().setReusePreconditioner(reuse)
        self.ksp.solve(b, x)
        self.iterations += self.ksp.getIterationNumber()
        return self.ksp.getConvergedReason()

    def solve(self, b: PETSc.Vec, x: PETSc.Vec, rtol: float | None = None) -> int:
        """Solve ``A x = b``; returns the KSP's converged reason (< 0: failed)."""
        if not self.iterative:
            self.ksp.solve(b, x)
            return self.ksp.getConvergedReason()
        rtol = self.rtol if rtol is None else max(self.rtol, rtol)
        digits = max(1.0, -math.log10(rtol))
        change = self.change()
        try:
            if change <= PC_TRIAL_CHANGE and self.rate is not None:
                cap = self.max_it
                if change > PC_REUSE_CHANGE:
                    cap = min(cap, int(math.ceil(PC_TRIAL_FACTOR * self.rate * digits)) + 5)
                reason = self._solve(b, x, rtol, cap, reuse=True)
                if reason > 0:
                    self.reuses += 1
                    return reason
                self.failed_trials += 1
            reason = self._solve(b, x, rtol, self.max_it, reuse=False)
            self.setups += 1
            self.rate = max(self.ksp.getIterationNumber(), 1) / digits
            self._remember()
            return reason
        finally:
            self.ksp.getPC().setReusePreconditioner(False)
            self._tolerances(self.rtol, self.max_it)

    def destroy(self) -> None:
        for m in (self._reference, self._difference):
            if m is not None:
                m.destroy()
        self._reference = self._difference = None
