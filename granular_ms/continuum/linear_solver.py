"""Linear solvers for the Newton iterations: MUMPS LU, or GMRES with algebraic multigrid.

The Jacobian of the nonassociative model is nonsymmetric (unless μ = β), so CG is never used.
For the iterative solvers the rigid-body modes are attached as the near-nullspace, which is
what makes smoothed-aggregation multigrid work for elasticity.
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
