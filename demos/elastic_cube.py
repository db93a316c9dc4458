"""Smoke demo: a linear-elastic cube under frictionless uniaxial compression, solved with dolfinx.

Run as ``mpirun -n 2 python demos/elastic_cube.py``. The top face is pushed down by
``delta`` with the bottom on rollers and the sides free, so the exact solution is the
homogeneous uniaxial state σ_zz = E ε_zz, u_x = -ν ε_zz x; the demo prints the computed
platen stress against it.
"""

import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

import dolfinx
import dolfinx.fem.petsc
from granular_ms.continuum import compat

E, nu, L, delta = 50e6, 0.3, 0.01, 1e-5  # Pa, -, m, m (top moves down by delta)
comm = MPI.COMM_WORLD
mesh = dolfinx.mesh.create_box(comm, [np.zeros(3), np.full(3, L)], [6, 6, 6], dolfinx.mesh.CellType.hexahedron)
V = compat.vector_space(mesh, 1)
lmbda, mu = E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))
u, v = ufl.TrialFunction(V), ufl.TestFunction(V)


def eps(w):
    return ufl.sym(ufl.grad(w))


def sigma(w):
    return lmbda * ufl.tr(eps(w)) * ufl.Identity(3) + 2 * mu * eps(w)


a = compat.form(ufl.inner(sigma(u), eps(v)) * ufl.dx)
L_form = compat.form(ufl.inner(dolfinx.fem.Constant(mesh, PETSc.ScalarType((0, 0, 0))), v) * ufl.dx)

bcs = []
for comp, where, value in [
    (2, lambda x: np.isclose(x[2], 0.0), 0.0),
    (2, lambda x: np.isclose(x[2], L), -delta),
    (0, lambda x: np.isclose(x[0], 0.0), 0.0),
    (1, lambda x: np.isclose(x[1], 0.0), 0.0),
]:
    Vc = V.sub(comp)
    dofs = dolfinx.fem.locate_dofs_geometrical((Vc, Vc.collapse()[0]), where)
    bcs.append(dolfinx.fem.dirichletbc(PETSc.ScalarType(value), dofs[0], Vc))

A = dolfinx.fem.petsc.assemble_matrix(a, bcs)
A.assemble()
b = dolfinx.fem.petsc.assemble_vector(L_form)
compat.apply_lifting(b, [a], [bcs], [], 1.0)
b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
compat.set_bc(b, bcs, None, 1.0)
uh = dolfinx.fem.Function(V)
ksp = PETSc.KSP().create(comm)
ksp.setOperators(A)
ksp.setType("preonly")
ksp.getPC().setType("lu")
ksp.getPC().setFactorSolverType("mumps")
ksp.solve(b, compat.petsc_vector(uh))
uh.x.scatter_forward()

szz = comm.allreduce(dolfinx.fem.assemble_scalar(compat.form(sigma(uh)[2, 2] * ufl.dx)), op=MPI.SUM) / L**3
exact = -E * delta / L
if comm.rank == 0:
    print(f"elastic cube on {comm.size} rank(s), {V.dofmap.index_map.size_global * 3} dofs, "
          f"dolfinx {dolfinx.__version__}")
    print(f"  mean sigma_zz = {szz:.6e} Pa, exact {exact:.6e} Pa, relative error {abs(szz / exact - 1):.2e}")
