"""The dolfinx compatibility layer, exercised on real meshes (serial and under mpirun -n 2)."""

import numpy as np
import pytest
import ufl
from mpi4py import MPI

import dolfinx
import dolfinx.fem.petsc
from petsc4py import PETSc

from granular_ms.continuum import compat

pytestmark = pytest.mark.mpi

CELLS = {
    "hexahedron": dolfinx.mesh.CellType.hexahedron,
    "tetrahedron": dolfinx.mesh.CellType.tetrahedron,
}


def box(cell="hexahedron", n=(3, 2, 2)):
    return dolfinx.mesh.create_box(
        MPI.COMM_WORLD, [np.array([0.0, 0.0, 0.0]), np.array([2.0, 1.0, 0.5])], list(n), CELLS[cell]
    )


def allsum(x):
    return MPI.COMM_WORLD.allreduce(float(x), op=MPI.SUM)


@pytest.mark.parametrize("shape, bs", [((), 1), ((3,), 3), ((3, 3), 9)])
def test_function_space_shapes(shape, bs):
    V = compat.function_space(box(), "DG", 0, shape)
    assert V.dofmap.index_map_bs == bs
    assert compat.vector_space(box(), 1).dofmap.index_map_bs == 3


@pytest.mark.parametrize("cell, degree, npts, volume", [("hexahedron", 2, 8, 1.0), ("tetrahedron", 2, 4, 1 / 6)])
def test_quadrature_points_and_space(cell, degree, npts, volume):
    mesh = box(cell)
    points, weights = compat.quadrature_points(mesh, degree)
    assert points.shape == (npts, 3)
    assert weights.sum() == pytest.approx(volume, rel=1e-14)
    Q = compat.quadrature_space(mesh, degree, (6,))
    assert Q.dofmap.index_map_bs == 6
    assert compat.cell_dofs(Q).shape[1] == npts


@pytest.mark.parametrize("cell", ["hexahedron", "tetrahedron"])
def test_quadrature_values_match_form_compiler(cell):
    """Values written through the dofmap at evaluated points integrate like the UFL expression."""
    degree = 2
    mesh = box(cell)
    x = ufl.SpatialCoordinate(mesh)
    points, weights = compat.quadrature_points(mesh, degree)
    owned = np.arange(compat.num_owned_cells(mesh), dtype=np.int32)
    xq = compat.evaluate(compat.expression(x, points), mesh, owned)  # (cells, points, 3)
    detj = compat.evaluate(compat.expression(abs(ufl.JacobianDeterminant(mesh)), points), mesh, owned)[..., 0]

    def f(y):  # degree 2: integrated exactly
        return 1.0 + y[..., 0] * y[..., 1] + y[..., 2] ** 2

    dx = compat.quadrature_measure(mesh, degree)
    exact = allsum(dolfinx.fem.assemble_scalar(compat.form((1.0 + x[0] * x[1] + x[2] ** 2) * dx)))
    # on [0,2]x[0,1]x[0,0.5]: ∫1 = 1, ∫xy = 2·0.5·0.5 = 0.5, ∫z² = 2·1·0.5³/3
    assert exact == pytest.approx(1.0 + 0.5 + 0.5**3 * 2 / 3, rel=1e-12)
    by_hand = allsum(np.sum(weights * detj * f(xq)))
    assert by_hand == pytest.approx(exact, rel=1e-12)

    Q = compat.quadrature_space(mesh, degree, (6,))
    g = dolfinx.fem.Function(Q)
    values = np.zeros(xq.shape[:2] + (6,))
    values[..., 4] = f(xq)
    compat.set_quadrature_values(g, values)
    assert np.array_equal(compat.get_quadrature_values(g), values)
    through_ffcx = allsum(dolfinx.fem.assemble_scalar(compat.form(g[4] * dx)))
    assert through_ffcx == pytest.approx(exact, rel=1e-12)


def test_petsc_vector_shares_memory():
    u = dolfinx.fem.Function(compat.vector_space(box(), 1))
    vec = compat.petsc_vector(u)
    vec.set(3.0)
    assert np.all(u.x.array[: vec.getLocalSize()] == 3.0)


def test_form_options_and_lifting_solve_linear_field_exactly():
    """Poisson with a linear exact solution: P1 reproduces it, so lifting and set_bc are right."""
    mesh = box("tetrahedron", (4, 3, 2))
    V = compat.function_space(mesh, "Lagrange", 1)

    def exact(x):
        return 1.0 + x[0] + 2.0 * x[1] - 3.0 * x[2]

    g = dolfinx.fem.Function(V)
    g.interpolate(exact)
    mesh.topology.create_connectivity(2, 3)
    facets = dolfinx.mesh.exterior_facet_indices(mesh.topology)
    dofs = dolfinx.fem.locate_dofs_topological(V, 2, facets)
    bc = dolfinx.fem.dirichletbc(g, dofs)
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    a = compat.form(ufl.inner(ufl.grad(u), ufl.grad(v)) * ufl.dx, jit_options={"cffi_extra_compile_args": ["-O1"]})
    L = compat.form(dolfinx.fem.Constant(mesh, PETSc.ScalarType(0.0)) * v * ufl.dx)
    A = dolfinx.fem.petsc.assemble_matrix(a, [bc])
    A.assemble()
    b = dolfinx.fem.petsc.assemble_vector(L)
    compat.apply_lifting(b, [a], [[bc]], [], 1.0)
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    compat.set_bc(b, [bc], None, 1.0)
    uh = dolfinx.fem.Function(V)
    ksp = PETSc.KSP().create(mesh.comm)
    ksp.setOperators(A)
    ksp.setType("preonly")
    ksp.getPC().setType("lu")
    ksp.getPC().setFactorSolverType("mumps")
    ksp.solve(b, compat.petsc_vector(uh))
    uh.x.scatter_forward()
    err = np.max(np.abs(uh.x.array - g.x.array))
    assert MPI.COMM_WORLD.allreduce(err, op=MPI.MAX) < 1e-10
    ksp.destroy()
    A.destroy()
    b.destroy()


def test_gmsh_model_to_mesh_and_meshtags_roundtrip(shared_tmp):
    import gmsh
    comm = MPI.COMM_WORLD
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    if comm.rank == 0:
        gmsh.model.add("box")
        gmsh.model.occ.addBox(0, 0, 0, 1.0, 2.0, 3.0)
        gmsh.model.occ.synchronize()
        gmsh.model.addPhysicalGroup(3, [1], 1)
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.8)
        gmsh.model.mesh.generate(3)
    mesh, cell_tags, _ = compat.model_to_mesh(gmsh.model, comm, 0, gdim=3)
    gmsh.finalize()
    one = dolfinx.fem.Constant(mesh, PETSc.ScalarType(1.0))
    volume = allsum(dolfinx.fem.assemble_scalar(compat.form(one * ufl.dx(domain=mesh))))
    assert volume == pytest.approx(6.0, rel=1e-12)
    assert compat.original_cell_index(mesh).shape[0] >= compat.num_owned_cells(mesh)

    mesh.topology.create_connectivity(2, 3)
    facets = dolfinx.mesh.locate_entities_boundary(mesh, 2, lambda x: np.isclose(x[2], 3.0))
    tags = compat.meshtags(mesh, 2, facets, np.full(len(facets), 7))
    path = str(shared_tmp / "tags.xdmf")
    with dolfinx.io.XDMFFile(comm, path, "w") as xdmf:
        xdmf.write_mesh(mesh)
        tags.name = "top"
        compat.write_meshtags(xdmf, tags, mesh)
    with dolfinx.io.XDMFFile(comm, path, "r") as xdmf:
        mesh2 = xdmf.read_mesh(name="mesh")
        mesh2.topology.create_connectivity(2, 3)
        tags2 = compat.read_meshtags(xdmf, mesh2, "top")
    assert allsum(np.sum(tags2.values == 7)) >= 1
    top_area = dolfinx.fem.assemble_scalar(
        compat.form(one * ufl.Measure("ds", domain=mesh, subdomain_data=tags)(7))
    )
    assert allsum(top_area) == pytest.approx(2.0, rel=1e-12)


def test_geometry_dofs_cover_cells():
    mesh = box()
    g = compat.geometry_dofs(mesh)
    assert g.shape[1] == 8
    assert g.shape[0] >= compat.num_owned_cells(mesh)


@pytest.mark.parametrize(
    "cell, x, cells, volume",
    [
        (
            "hexahedron",  # two unit bricks along x; node (i, j, k) is i + 3 (j + 2 k)
            [[i, j, k] for k in (0, 1) for j in (0, 1) for i in (0, 1, 2)],
            [[0, 1, 3, 4, 6, 7, 9, 10], [1, 2, 4, 5, 7, 8, 10, 11]],
            2.0,
        ),
        ("tetrahedron", [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], [[0, 1, 2, 3]], 1 / 6),
    ],
)
def test_create_mesh_from_arrays_on_rank_zero(cell, x, cells, volume):
    """Rank 0 passes all nodes and cells, the others empty arrays; orientation is kept (det J = 1)."""
    comm = MPI.COMM_WORLD
    x, cells = np.array(x, dtype=float), np.array(cells, dtype=np.int64)
    if comm.rank != 0:
        x, cells = x[:0], cells[:0]
    domain = compat.coordinate_domain(cell)
    assert domain.ufl_cell().cellname() == cell and domain.geometric_dimension() == 3
    mesh = compat.create_mesh(comm, cells, x, cell)
    assert compat.cell_name(mesh) == cell
    assert mesh.topology.index_map(3).size_global == comm.bcast(len(cells), root=0)
    one = dolfinx.fem.Constant(mesh, PETSc.ScalarType(1.0))
    measured = allsum(dolfinx.fem.assemble_scalar(compat.form(one * ufl.dx(domain=mesh))))
    assert measured == pytest.approx(volume, rel=1e-14)
    points, _ = compat.quadrature_points(mesh, 1)
    owned = np.arange(compat.num_owned_cells(mesh), dtype=np.int32)
    detj = compat.evaluate(compat.expression(ufl.JacobianDeterminant(mesh), points), mesh, owned)
    assert np.allclose(detj, 1.0, rtol=0, atol=1e-13)
    nodes = np.unique(np.concatenate(comm.allgather(mesh.geometry.x)), axis=0)
    assert np.array_equal(nodes, np.unique(comm.bcast(x, root=0), axis=0))
