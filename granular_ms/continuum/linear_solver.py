"""Linear solvers for the Newton iterations: MUMPS LU, or GMRES with algebraic multigrid.

The Jacobian of the nonassociative model is nonsymmetric (unless μ = β), so CG is never used.
For the iterative solvers the rigid-body modes are attached as the near-nullspace, which is
what makes smoothed-aggregation multigrid work for elasticity.

:class:`JacobianSolver` is the solve of one Newton iteration. With an iterative solver it
keeps the preconditioner while the Jacobian stays within :data:`PC_REUSE_CHANGE` of the one it
was set up for (setting multigrid up costs as much as solving), and it stops at the tolerance
the Newton iteration asks for. A direct solver factorises every new Jacobian.
"""

from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from granular_ms.continuum import compat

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
    and reuses the preconditioner while ``A`` stays within :data:`PC_REUSE_CHANGE` of the
    matrix it was set up for; a solve that fails with a kept preconditioner is repeated with a
    new one. The KSP is left with its own tolerances and without the reuse flag after a solve.
    ``setups`` and ``reuses`` count the preconditioner decisions.
    """

    def __init__(self, ksp: PETSc.KSP, A: PETSc.Mat, name: str):
        self.ksp, self.A, self.name = ksp, A, name
        self.iterative = name != "mumps"
        self.rtol = ksp.getTolerances()[0]
        self._reference = None  # a copy of the matrix the preconditioner was set up for
        self._difference = None
        self._reference_norm = 0.0
        self.setups = self.reuses = 0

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

    def _tolerance(self, rtol: float) -> None:
        _, atol, dtol, max_it = self.ksp.getTolerances()
        self.ksp.setTolerances(rtol=rtol, atol=atol, divtol=dtol, max_it=max_it)

    def solve(self, b: PETSc.Vec, x: PETSc.Vec, rtol: float | None = None) -> int:
        """Solve ``A x = b``; returns the KSP's converged reason (< 0: failed)."""
        if not self.iterative:
            self.ksp.solve(b, x)
            return self.ksp.getConvergedReason()
        pc = self.ksp.getPC()
        reuse = self.change() <= PC_REUSE_CHANGE
        self._tolerance(self.rtol if rtol is None else max(self.rtol, rtol))
        try:
            pc.setReusePreconditioner(reuse)
            self.ksp.solve(b, x)
            reason = self.ksp.getConvergedReason()
            if reason < 0 and reuse:  # the kept preconditioner was not good enough: a new one
                reuse = False
                pc.setReusePreconditioner(False)
                self.ksp.solve(b, x)
                reason = self.ksp.getConvergedReason()
        finally:
            pc.setReusePreconditioner(False)
            self._tolerance(self.rtol)
        if reuse:
            self.reuses += 1
        else:
            self.setups += 1
            self._remember()
        return reason

    def destroy(self) -> None:
        for m in (self._reference, self._difference):
            if m is not None:
                m.destroy()
        self._reference = self._difference = None
