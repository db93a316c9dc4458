"""Meshes of the continuum solver: volumes, boundary tags, cell quality, parallel distribution.

Runs serially and again under ``mpirun -n 2``. Reference values: the hexahedral O-grid cylinder
has, per ring, N = 4n nodes equally spaced in angle on the circle (n = ⌈πD/(4 size)⌉), so its
cross-section is the inscribed regular N-gon and its volume and areas are known exactly.
"""

import math

import numpy as np
import pytest
import ufl
from mpi4py import MPI

import dolfinx
import gmsh

from granular_ms.continuum import compat, meshes
from granular_ms.continuum.meshes import BOTTOM, LATERAL, TOP

pytestmark = pytest.mark.mpi

D, H = 0.011, 0.022  # the X-ray CT specimens: 11 mm × 22 mm
R = D / 2


def integral(tagged, measure) -> float:
    one = dolfinx.fem.Constant(tagged.mesh, 1.0)
    local = dolfinx.fem.assemble_scalar(compat.form(one * measure))
    return tagged.mesh.comm.allreduce(float(local), op=MPI.SUM)


def volume(tagged) -> float:
    return integral(tagged, ufl.dx(domain=tagged.mesh))


def areas(tagged) -> dict[int, float]:
    return {tag: integral(tagged, tagged.ds(tag)) for tag in (BOTTOM, TOP, LATERAL)}


def inscribed_polygon(size):
    """Area and perimeter of the O-grid's cross-section (regular N-gon in the circle)."""
    sides = 4 * max(2, math.ceil(0.5 * math.pi * R / size))
    return 0.5 * sides * R**2 * math.sin(2 * math.pi / sides), 2 * sides * R * math.sin(math.pi / sides)


_CACHE = {}


def cylinder(size, cell="hexahedron"):
    """Module-wide cache: each cylinder is meshed once per process (collectively)."""
    key = (size, cell)
    if key not in _CACHE:
        _CACHE[key] = meshes.cylinder(MPI.COMM_WORLD, D, H, size, cell=cell)
    return _CACHE[key]


# --------------------------------------------------------------------------- cylinders


@pytest.mark.parametrize("size", [0.0015, 0.00075])
def test_hex_cylinder_is_the_inscribed_polygonal_prism(size):
    tagged = cylinder(size)
    area, perimeter = inscribed_polygon(size)
    assert tagged.kind == "cylinder" and tagged.cell == "hexahedron"
    assert volume(tagged) == pytest.approx(area * H, rel=1e-12)
    a = areas(tagged)
    assert a[BOTTOM] == pytest.approx(area, rel=1e-12)
    assert a[TOP] == pytest.approx(area, rel=1e-12)
    assert a[LATERAL] == pytest.approx(perimeter * H, rel=1e-12)
    # polygonal approximation of the circle: 1.1 % at 1.5 mm (24-gon), 0.29 % at 0.75 mm (48-gon)
    assert volume(tagged) == pytest.approx(math.pi * R**2 * H, rel=0.012)
    assert a[LATERAL] == pytest.approx(math.pi * D * H, rel=0.003)


def test_hex_cylinder_volume_converges_quadratically():
    exact = math.pi * R**2 * H
    coarse, fine = [(exact - volume(cylinder(s))) / exact for s in (0.0015, 0.00075)]
    assert 0 < fine < coarse / 3.5  # halving the size quarters the deficit (24-gon → 48-gon)


@pytest.mark.parametrize("size", [0.0015, 0.00075])
def test_hex_cylinder_has_positive_jacobians_at_gauss_points(size):
    tagged = cylinder(size)
    mesh = tagged.mesh
    points, _ = compat.quadrature_points(mesh, 2)
    assert points.shape == (8, 3)  # the 2×2×2 Gauss rule of the bricks
    cells = np.arange(compat.num_owned_cells(mesh), dtype=np.int32)
    detj = compat.evaluate(compat.expression(ufl.JacobianDeterminant(mesh), points), mesh, cells)[..., 0]
    local_min = detj.min() if detj.size else np.inf
    assert mesh.comm.allreduce(local_min, op=MPI.MIN) > 0.0
    # every cell a true hexahedron: eight distinct nodes
    nodes = compat.geometry_dofs(mesh)
    assert nodes.shape[1] == 8
    assert all(len(set(row)) == 8 for row in nodes.tolist())


def test_tet_cylinder_volume_and_areas_converge():
    exact = math.pi * R**2 * H
    deficits = []
    for size in (0.002, 0.001):
        tagged = cylinder(size, "tetrahedron")
        assert tagged.cell == "tetrahedron"
        v = volume(tagged)
        a = areas(tagged)
        deficits.append((exact - v) / exact)
        assert a[BOTTOM] == pytest.approx(math.pi * R**2, rel=0.025)
        assert a[TOP] == pytest.approx(a[BOTTOM], rel=0.01)
        assert a[LATERAL] == pytest.approx(math.pi * D * H, rel=0.01)
        assert sum(a.values()) == pytest.approx(integral(tagged, ufl.ds(domain=tagged.mesh)), rel=1e-12)
    assert 0 < deficits[0] < 0.025
    assert 0 < deficits[1] < deficits[0] / 2.5


@pytest.mark.parametrize("dip, thickness", [(50.0, 0.003), (40.0, 0.002)])
def test_banded_cylinder_has_the_band_faces_as_element_faces(dip, thickness):
    """Every element lies wholly on one side of each band face; the band holds the slab's volume."""
    a = math.radians(dip)
    normal = np.array([math.sin(a) * math.cos(0.5), math.sin(a) * math.sin(0.5), math.cos(a)])
    point = np.array([0.0002, -0.0001, 0.5 * H])
    tagged = meshes.cylinder(MPI.COMM_WORLD, D, H, 0.002, "tetrahedron", band=(point, normal, thickness))
    mesh = tagged.mesh
    nodes = compat.geometry_dofs(mesh)[: compat.num_owned_cells(mesh)]
    x = mesh.geometry.x
    d = (x[nodes] - point) @ normal  # (cells, 4) signed distances to the mid-plane
    tol = 1e-9
    for face in (-0.5 * thickness, 0.5 * thickness):
        above, below = (d >= face - tol).all(axis=1), (d <= face + tol).all(axis=1)
        assert (above | below).all()
    inside = (np.abs(d) <= 0.5 * thickness + tol).all(axis=1)
    vol = np.abs(np.linalg.det(x[nodes[:, 1:]] - x[nodes[:, :1]])) / 6.0
    band_volume = MPI.COMM_WORLD.allreduce(float(vol[inside].sum()))
    # the band meets only the membrane: its section of the cylinder is an ellipse of area πR²/n_z
    assert band_volume == pytest.approx(thickness * math.pi * R**2 / normal[2], rel=0.03)
    assert volume(tagged) == pytest.approx(math.pi * R**2 * H, rel=0.02)
    a_ = areas(tagged)
    assert a_[BOTTOM] == pytest.approx(math.pi * R**2, rel=0.03)
    assert a_[TOP] == pytest.approx(math.pi * R**2, rel=0.03)
    with pytest.raises(ValueError, match="tetrahedron"):
        meshes.cylinder(MPI.COMM_WORLD, D, H, 0.002, "hexahedron", band=(point, normal, thickness))


# --------------------------------------------------------------------------- boxes and grids


@pytest.mark.parametrize("cell, per_brick", [("hexahedron", 1), ("tetrahedron", 6)])
def test_box_volume_and_tags_are_exact(comm, cell, per_brick):
    lx, ly, lz = 0.01, 0.02, 0.03
    tagged = meshes.box(comm, (lx, ly, lz), cells=(2, 3, 4), cell=cell, origin=(1.0, -2.0, 0.5))
    assert tagged.num_cells_global == 2 * 3 * 4 * per_brick
    assert volume(tagged) == pytest.approx(lx * ly * lz, rel=1e-12)
    a = areas(tagged)
    assert a[BOTTOM] == pytest.approx(lx * ly, rel=1e-12)
    assert a[TOP] == pytest.approx(lx * ly, rel=1e-12)
    assert a[LATERAL] == pytest.approx(2 * (lx + ly) * lz, rel=1e-12)
    for tag, z in ((BOTTOM, 0.5), (TOP, 0.53)):
        facets = tagged.facets(tag)
        if len(facets):
            mid = dolfinx.mesh.compute_midpoints(tagged.mesh, 2, facets)
            assert np.allclose(mid[:, 2], z, rtol=0, atol=1e-12)


def test_paper_cube_has_eight_bricks(comm):
    tagged = meshes.box(comm, (0.01, 0.01, 0.01))
    assert tagged.num_cells_global == 8 and tagged.cell == "hexahedron"
    assert volume(tagged) == pytest.approx(1e-6, rel=1e-12)


def test_grid_cells_follow_dolfinx_tensor_product_order():
    unit = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 1]])
    assert meshes.grid_cells((2, 2, 2)).tolist() == [list(range(8))]
    # node (i, j, k) is i + nx (j + ny k): the unit cube's corners in dolfinx's order
    numbers = unit[:, 0] + 2 * (unit[:, 1] + 2 * unit[:, 2])
    assert numbers.tolist() == list(range(8))
    cells = meshes.grid_cells((3, 2, 2))
    assert cells.tolist() == [[0, 1, 3, 4, 6, 7, 9, 10], [1, 2, 4, 5, 7, 8, 10, 11]]


X = np.array([0.0, 0.001, 0.0025, 0.004])  # non-uniform, like trimmed DIC centroids
Y = np.array([-0.002, 0.0, 0.001])
Z = np.array([0.0005, 0.0015, 0.003, 0.0035, 0.005])


def test_grid_nodes_are_exactly_the_given_points(comm):
    tagged = meshes.grid(comm, X, Y, Z)
    mesh = tagged.mesh
    assert tagged.num_cells_global == 3 * 2 * 4
    nodes = np.concatenate(comm.allgather(mesh.geometry.x))
    nodes = np.unique(nodes, axis=0)
    px, py, pz = np.meshgrid(X, Y, Z, indexing="ij")
    expected = np.unique(np.stack([px.ravel(), py.ravel(), pz.ravel()], axis=1), axis=0)
    assert np.array_equal(nodes, expected)  # bit for bit
    lengths = (X[-1] - X[0], Y[-1] - Y[0], Z[-1] - Z[0])
    assert volume(tagged) == pytest.approx(np.prod(lengths), rel=1e-12)
    a = areas(tagged)
    assert a[BOTTOM] == pytest.approx(lengths[0] * lengths[1], rel=1e-12)
    assert a[TOP] == pytest.approx(lengths[0] * lengths[1], rel=1e-12)
    assert a[LATERAL] == pytest.approx(2 * (lengths[0] + lengths[1]) * lengths[2], rel=1e-12)


def test_grid_original_cell_index_names_the_brick(comm):
    """Brick (i, j, k) has original index i + (nx−1)(j + (ny−1)k) on any number of ranks."""
    tagged = meshes.grid(comm, X, Y, Z)
    mesh = tagged.mesh
    owned = compat.num_owned_cells(mesh)
    centroids = mesh.geometry.x[compat.geometry_dofs(mesh)[:owned]].mean(axis=1)
    i, j, k = (np.searchsorted(axis, centroids[:, d]) - 1 for d, axis in enumerate((X, Y, Z)))
    expected = i + (len(X) - 1) * (j + (len(Y) - 1) * k)
    assert np.array_equal(compat.original_cell_index(mesh)[:owned], expected)
    # positively oriented bricks
    points, _ = compat.quadrature_points(mesh, 2)
    detj = compat.evaluate(compat.expression(ufl.JacobianDeterminant(mesh), points), mesh, np.arange(owned))
    assert np.all(detj > 0)


# --------------------------------------------------------------------------- parallel


TABLES = {
    "hex-cylinder": {"kind": "cylinder", "diameter": D, "height": H, "size": 0.002},
    "tet-cylinder": {"kind": "cylinder", "diameter": D, "height": H, "size": 0.002, "cell": "tetrahedron"},
    "box": {"kind": "box", "lengths": [0.01, 0.01, 0.02], "cells": [2, 2, 4], "cell": "tetrahedron"},
    "grid": {"kind": "grid", "x": X.tolist(), "y": Y.tolist(), "z": Z.tolist()},
}


@pytest.mark.parametrize("name", sorted(TABLES))
def test_same_mesh_on_one_rank_and_on_all(comm, name):
    alone = meshes.from_config(MPI.COMM_SELF, TABLES[name])
    shared = meshes.from_config(comm, TABLES[name])
    assert alone.num_cells_global == shared.num_cells_global
    assert volume(alone) == pytest.approx(volume(shared), rel=1e-12)
    one, all_ = areas(alone), areas(shared)
    for tag in (BOTTOM, TOP, LATERAL):
        assert one[tag] == pytest.approx(all_[tag], rel=1e-12)


def test_cylinder_can_be_built_on_another_rank(comm):
    last = meshes.cylinder(comm, D, H, 0.002, rank=comm.size - 1)
    first = meshes.cylinder(comm, D, H, 0.002, rank=0)
    assert last.num_cells_global == first.num_cells_global
    assert volume(last) == pytest.approx(volume(first), rel=1e-12)


# --------------------------------------------------------------------------- configuration and gmsh


def test_from_config_builds_each_kind(comm):
    tagged = meshes.from_config(comm, TABLES["hex-cylinder"])
    assert tagged.kind == "cylinder" and tagged.cell == "hexahedron"
    assert tagged.dimensions == {"diameter": D, "height": H, "size": 0.002}
    cube = meshes.from_config(comm, {"kind": "box", "lengths": [1.0, 1.0, 1.0]})
    assert cube.num_cells_global == 8
    assert meshes.from_config(comm, TABLES["grid"]).dimensions["nodes"] == (4, 3, 5)


@pytest.mark.parametrize(
    "table, words",
    [
        ({"kind": "sphere"}, ["'kind'", "sphere", "box, cylinder, grid"]),
        ({"diameter": 1.0}, ["'kind'", "box, cylinder, grid"]),
        ({"kind": "box", "lengths": [1, 1, 1], "nx": 2}, ["'nx'", "cell, cells, kind, lengths, origin"]),
        ({"kind": "cylinder", "diameter": 0.01, "size": 0.001}, ["'height'", "missing", "diameter, height"]),
        ({"kind": "cylinder", "diameter": 0.01, "height": 0.02, "size": 0.001, "cell": "prism"}, ["'cell'", "prism"]),
        ({"kind": "cylinder", "diameter": -0.01, "height": 0.02, "size": 0.001}, ["'diameter'", "positive"]),
        ({"kind": "box", "lengths": [1, 1, 1], "cells": [2, 2.5, 2]}, ["'cells[1]'", "2.5"]),
        ({"kind": "box", "lengths": [1, 1]}, ["'lengths'", "3 values"]),
        ({"kind": "grid", "x": [0, 1], "y": [0, 2, 1], "z": [0, 1]}, ["'y'", "increasing"]),
        ({"kind": "grid", "x": [0], "y": [0, 1], "z": [0, 1]}, ["'x'", "at least 2"]),
    ],
)
def test_from_config_errors_name_the_field(comm, table, words):
    with pytest.raises(ValueError) as info:
        meshes.from_config(comm, table)
    for word in words:
        assert word in str(info.value)


def test_gmsh_session_of_the_caller_is_left_open(comm):
    was_open = meshes._gmsh_is_initialized(gmsh)
    if not was_open:
        meshes.cylinder(comm, D, H, 0.003)
        assert not meshes._gmsh_is_initialized(gmsh)  # opened and closed by the factory
        gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("caller")
        gmsh.option.setNumber("Mesh.MeshSizeMax", 123.0)
        meshes.cylinder(comm, D, H, 0.003, cell="tetrahedron")
        assert meshes._gmsh_is_initialized(gmsh)
        assert gmsh.model.getCurrent() == "caller"
        assert "granular-ms-cylinder-tetrahedron" not in gmsh.model.list()
        assert gmsh.option.getNumber("Mesh.MeshSizeMax") == 123.0
    finally:
        if was_open:
            gmsh.model.remove()
        else:
            gmsh.finalize()


def test_write_xdmf_keeps_the_tags(comm, shared_tmp):
    tagged = meshes.box(comm, (0.01, 0.01, 0.02), cells=(1, 1, 2))
    path = shared_tmp / "box.xdmf"
    meshes.write_xdmf(tagged, path)
    with dolfinx.io.XDMFFile(comm, str(path), "r") as xdmf:
        mesh = xdmf.read_mesh(name="mesh")
        mesh.topology.create_connectivity(2, 3)
        tags = compat.read_meshtags(xdmf, mesh, "facet_tags")
    again = meshes.TaggedMesh(mesh, tags, "box", tagged.dimensions)
    assert areas(again) == pytest.approx(areas(tagged), rel=1e-12)
