"""Meshes of the continuum solver: gmsh cylinders, boxes of bricks, brick grids on given nodes.

Every factory returns a :class:`TaggedMesh`, an MPI-distributed dolfinx mesh with facet tags
:data:`BOTTOM` (exterior facets at z = z_min), :data:`TOP` (z = z_max) and :data:`LATERAL`
(every other exterior facet: the curved surface of a cylinder, the four sides of a box). The tags
are found geometrically from facet midpoints (:func:`tag_boundaries`), so that the triaxial
program uses the same tags on any mesh, including one read from a file.

Units are metres; z is the axial direction of the triaxial test.

- :func:`cylinder` -- gmsh specimen of given diameter and height, axis z, base at z = 0, centred
  on x = y = 0: a structured O-grid of true hexahedra (a central square block and four curved
  blocks, transfinite, recombined, extruded in layers), or tetrahedra from a triangulated disk
  extruded in layers.
- :func:`box` -- nx × ny × nz bricks (or 6 tetrahedra per brick); the paper's 8-brick DEM cube is
  ``box(comm, lengths, cells=(2, 2, 2))``.
- :func:`grid` -- trilinear bricks whose nodes are the tensor product of three 1D coordinate
  arrays (DIC cell centroids, possibly non-uniform).
- :func:`dic_bricks` -- the :func:`grid` on the largest box of DIC element centroids of a
  cropped specimen (the paper's Fig. 9 mesh).
- :func:`from_config` -- one of the above from a run-configuration table.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
from collections.abc import Mapping, Sequence
from typing import Any

import dolfinx
import dolfinx.common
import dolfinx.io
import dolfinx.mesh
import numpy as np
import ufl
from mpi4py import MPI

from granular_ms import interrupts
from granular_ms.continuum import compat

logger = logging.getLogger(__name__)

#: Facet tag of the bottom platen (z = z_min).
BOTTOM = 1
#: Facet tag of the top platen (z = z_max).
TOP = 2
#: Facet tag of the lateral surface (membrane): every other exterior facet.
LATERAL = 3
#: Name of each boundary tag.
BOUNDARY_NAMES = {BOTTOM: "bottom", TOP: "top", LATERAL: "lateral"}
#: Cell tag of the (single) gmsh volume.
SPECIMEN = 1

CELLS = ("hexahedron", "tetrahedron")
_DOLFINX_CELLS = {"hexahedron": dolfinx.mesh.CellType.hexahedron, "tetrahedron": dolfinx.mesh.CellType.tetrahedron}
_GMSH_HEXAHEDRON = 5  # gmsh element type of the 8-node hexahedron

#: Corners of the central square of the O-grid lie at this fraction of the radius.
OGRID_CORE = 0.6
#: Relative tolerance (of the bounding-box size) for a facet midpoint to lie on a platen.
PLATEN_TOLERANCE = 1e-8


@dataclasses.dataclass(frozen=True)
class TaggedMesh:
    """A distributed mesh with its boundary tags.

    ``kind`` is ``"cylinder"``, ``"box"`` or ``"grid"``; ``dimensions`` holds the nominal
    geometry in metres (``diameter`` and ``height`` of a cylinder; ``lengths`` and ``origin``
    of a box or grid, and for a grid ``nodes``, its number of nodes along x, y, z).
    """

    mesh: Any
    facet_tags: Any
    kind: str
    dimensions: dict[str, Any]

    @property
    def cell(self) -> str:
        """Cell type name, ``"hexahedron"`` or ``"tetrahedron"``."""
        return compat.cell_name(self.mesh)

    @property
    def ds(self):
        """Boundary measure over the facet tags: ``ds(BOTTOM)``, ``ds(TOP)``, ``ds(LATERAL)``."""
        return ufl.Measure("ds", domain=self.mesh, subdomain_data=self.facet_tags)

    def facets(self, tag: int) -> np.ndarray:
        """Local indices of the facets carrying ``tag`` (for ``locate_dofs_topological``)."""
        return np.asarray(self.facet_tags.indices[self.facet_tags.values == tag], dtype=np.int32)

    @property
    def num_cells_global(self) -> int:
        """Number of cells over all ranks."""
        return self.mesh.topology.index_map(self.mesh.topology.dim).size_global


# --------------------------------------------------------------------------- boundary tags


def tag_boundaries(mesh, tolerance: float = PLATEN_TOLERANCE):
    """Facet tags BOTTOM / TOP / LATERAL of the exterior facets of any mesh, by facet midpoint.

    A facet whose midpoint lies on the lowest (highest) z of the mesh, within ``tolerance``
    times the bounding-box size, is BOTTOM (TOP); every other exterior facet is LATERAL.
    """
    comm = mesh.comm
    tdim = mesh.topology.dim
    fdim = tdim - 1
    x = mesh.geometry.x
    lo = x.min(axis=0) if len(x) else np.full(3, np.inf)
    hi = x.max(axis=0) if len(x) else np.full(3, -np.inf)
    comm.Allreduce(MPI.IN_PLACE, lo, op=MPI.MIN)
    comm.Allreduce(MPI.IN_PLACE, hi, op=MPI.MAX)
    eps = tolerance * float(np.max(hi - lo))
    mesh.topology.create_connectivity(fdim, tdim)
    facets = np.asarray(dolfinx.mesh.exterior_facet_indices(mesh.topology), dtype=np.int32)
    values = np.full(len(facets), LATERAL, dtype=np.int32)
    if len(facets):
        z = dolfinx.mesh.compute_midpoints(mesh, fdim, facets)[:, 2]
        values[np.abs(z - lo[2]) <= eps] = BOTTOM
        values[np.abs(z - hi[2]) <= eps] = TOP
    tags = compat.meshtags(mesh, fdim, facets, values)
    tags.name = "facet_tags"
    return tags


def _tagged(mesh, kind: str, dimensions: dict[str, Any]) -> TaggedMesh:
    tagged = TaggedMesh(mesh, tag_boundaries(mesh), kind, dimensions)
    logger.info(
        "%s mesh %s: %d %s cells on %d rank(s)",
        kind,
        ", ".join(f"{k}={v}" for k, v in dimensions.items()),
        tagged.num_cells_global,
        tagged.cell,
        mesh.comm.size,
    )
    return tagged


# --------------------------------------------------------------------------- argument checks


def _positive(name: str, value) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"mesh field '{name}': expected a positive number, found {value!r}") from None
    if not (math.isfinite(number) and number > 0.0) or isinstance(value, bool):
        raise ValueError(f"mesh field '{name}': expected a positive number, found {value!r}")
    return number


def _triple(name: str, value, kind) -> tuple:
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)) or len(value) != 3:
        raise ValueError(f"mesh field '{name}': expected 3 values (x, y, z), found {value!r}")
    return tuple(kind(f"{name}[{i}]", v) for i, v in enumerate(value))


def _count(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"mesh field '{name}': expected a positive integer, found {value!r}")
    return int(value)


def _real(name: str, value) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"mesh field '{name}': expected a number, found {value!r}") from None
    if not math.isfinite(number) or isinstance(value, bool):
        raise ValueError(f"mesh field '{name}': expected a finite number, found {value!r}")
    return number


def _cell(value) -> str:
    if value not in CELLS:
        raise ValueError(f"mesh field 'cell': expected one of {', '.join(CELLS)}, found {value!r}")
    return value


def _axis(name: str, value) -> np.ndarray:
    try:
        coords = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"mesh field '{name}': expected an array of coordinates, found {value!r}") from None
    if coords.ndim != 1 or len(coords) < 2:
        raise ValueError(
            f"mesh field '{name}': expected at least 2 coordinates in a 1D array, found shape {coords.shape}"
        )
    if not np.all(np.isfinite(coords)) or not np.all(np.diff(coords) > 0):
        raise ValueError(f"mesh field '{name}': coordinates must be finite and strictly increasing")
    return coords


# --------------------------------------------------------------------------- gmsh


def _gmsh_is_initialized(gmsh) -> bool:
    if hasattr(gmsh, "isInitialized"):  # gmsh >= 4.10
        return bool(gmsh.isInitialized())
    try:  # older gmsh: a session always holds at least one model; a finalised one raises
        return len(gmsh.model.list()) > 0
    except Exception:  # gmsh raises a bare Exception
        return False


@contextlib.contextmanager
def _gmsh_model(name: str, options: dict[str, float]):
    """A fresh gmsh model with ``options`` set; a session opened here is closed here.

    A session the caller had already opened stays open, with its current model and the
    options touched here restored.
    """
    with interrupts.kept():  # gmsh would set SIGINT to the default action (see interrupts)
        import gmsh

        owned = not _gmsh_is_initialized(gmsh)
        if owned:
            gmsh.initialize(readConfigFiles=False)
    options = {"General.Terminal": 1 if logger.isEnabledFor(logging.DEBUG) else 0, **options}
    saved = {key: gmsh.option.getNumber(key) for key in options}
    previous = gmsh.model.getCurrent()
    try:
        for key, value in options.items():
            gmsh.option.setNumber(key, value)
        gmsh.model.add(name)
        yield gmsh
    finally:
        if owned:
            with interrupts.kept():
                gmsh.finalize()
        else:
            if gmsh.model.getCurrent() == name:
                gmsh.model.remove()
            if previous in gmsh.model.list():
                gmsh.model.setCurrent(previous)
            for key, value in saved.items():
                gmsh.option.setNumber(key, value)


def _ogrid_cylinder(gmsh, radius: float, height: float, size: float) -> list[int]:
    """Structured O-grid: central square + 4 curved blocks, extruded in layers; returns volumes."""
    geo = gmsh.model.geo
    n = max(2, math.ceil(0.5 * math.pi * radius / size))  # cells per quarter arc = per core side
    m = max(1, math.ceil((1.0 - OGRID_CORE) * radius / size))  # radial cells of the curved blocks
    layers = max(1, math.ceil(height / size))
    angles = 0.25 * math.pi + 0.5 * math.pi * np.arange(4)
    centre = geo.addPoint(0.0, 0.0, 0.0)
    inner = [geo.addPoint(OGRID_CORE * radius * math.cos(a), OGRID_CORE * radius * math.sin(a), 0.0) for a in angles]
    outer = [geo.addPoint(radius * math.cos(a), radius * math.sin(a), 0.0) for a in angles]
    sides = [geo.addLine(inner[i], inner[(i + 1) % 4]) for i in range(4)]
    arcs = [geo.addCircleArc(outer[i], centre, outer[(i + 1) % 4]) for i in range(4)]
    spokes = [geo.addLine(inner[i], outer[i]) for i in range(4)]
    # counter-clockwise loops, so that the extruded hexahedra are positively oriented
    surfaces = [geo.addPlaneSurface([geo.addCurveLoop(sides)])]
    for i in range(4):
        loop = geo.addCurveLoop([spokes[i], arcs[i], -spokes[(i + 1) % 4], -sides[i]])
        surfaces.append(geo.addPlaneSurface([loop]))
    for curve in sides + arcs:
        geo.mesh.setTransfiniteCurve(curve, n + 1)
    for curve in spokes:
        geo.mesh.setTransfiniteCurve(curve, m + 1)
    for surface in surfaces:
        geo.mesh.setTransfiniteSurface(surface)
        geo.mesh.setRecombine(2, surface)
    extruded = geo.extrude([(2, s) for s in surfaces], 0.0, 0.0, height, numElements=[layers], recombine=True)
    geo.synchronize()
    return [tag for dim, tag in extruded if dim == 3]


def _layered_tet_cylinder(gmsh, radius: float, height: float, size: float) -> list[int]:
    """Unstructured triangles on the disk, extruded in layers; gmsh splits each prism into 3
    tetrahedra. The lateral facets are then vertical, so that a constant confining traction
    and a homogeneous stress are compatible on the discrete boundary, as on the hexahedra."""
    occ = gmsh.model.occ
    disk = occ.addDisk(0.0, 0.0, 0.0, radius, radius)
    layers = max(1, math.ceil(height / size))
    extruded = occ.extrude([(2, disk)], 0.0, 0.0, height, numElements=[layers], recombine=False)
    occ.synchronize()
    return [tag for dim, tag in extruded if dim == 3]


def _banded_tet_cylinder(gmsh, radius: float, height: float, band) -> list[int]:
    """The cylinder cut by the two faces of a planar band (``(point, normal, thickness)``, m):
    three or more volumes whose shared faces are the band's, meshed together."""
    point, normal, thickness = band
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    if normal[2] < 0.0:
        normal = -normal
    occ = gmsh.model.occ
    cylinder_ = occ.addCylinder(0.0, 0.0, 0.0, 0.0, 0.0, height, radius)
    # the slab is clipped by a copy: intersecting it with the specimen's volume kept
    # (removeTool=False) meshes differently, and the slip band's runs depend on the mesh
    # (docs/dic-calibration.md §8)
    clip = occ.addCylinder(0.0, 0.0, 0.0, 0.0, 0.0, height, radius)
    reach = 4.0 * max(radius, height)  # a slab wider than the specimen in every direction
    slab = occ.addBox(-reach, -reach, -0.5 * thickness, 2.0 * reach, 2.0 * reach, thickness)
    axis = np.cross([0.0, 0.0, 1.0], normal)
    if np.linalg.norm(axis) > 1e-12:  # turn the slab's normal from z to the band's
        occ.rotate([(3, slab)], 0.0, 0.0, 0.0, *axis, math.acos(min(1.0, normal[2])))
    occ.translate([(3, slab)], *np.asarray(point, float))
    inside, _ = occ.intersect([(3, slab)], [(3, clip)])
    if not inside:
        raise ValueError(f"the band (point {list(point)}, normal {normal.tolist()}) misses the cylinder")
    occ.fragment([(3, cylinder_)], inside)
    occ.synchronize()
    return [tag for _, tag in gmsh.model.getEntities(3)]


def cylinder(
    comm, diameter: float, height: float, size: float, cell: str = "hexahedron", rank: int = 0,
    band=None,
) -> TaggedMesh:
    """Cylindrical specimen, axis z from z = 0 to ``height``, centred on x = y = 0.

    ``cell="hexahedron"``: a structured O-grid of trilinear hexahedra; with N = 4n boundary
    nodes per ring (n = ⌈πD/(4 size)⌉ ≥ 2), the cross-section is the regular N-gon inscribed in
    the circle, so the volume is (N/2)(D/2)² sin(2π/N) · height. ``cell="tetrahedron"``:
    an unstructured triangulation of the disk (size at most ``size``) extruded in layers and
    split into tetrahedra, so that the lateral facets are vertical. The gmsh model is built on
    ``rank`` and distributed over ``comm``; the facet tags come from :func:`tag_boundaries`, as
    for every mesh.

    ``band = (point, normal, thickness)`` (m; tetrahedra only): the two faces of a planar band
    are element faces, so that every element lies wholly in the band or wholly outside it (a
    slip-plane band law needs it, :mod:`granular_ms.continuum.plane_slip`). The disk is then
    not extruded, and the lateral facets are not vertical.
    """
    diameter = _positive("diameter", diameter)
    height = _positive("height", height)
    size = _positive("size", size)
    cell = _cell(cell)
    if not (isinstance(rank, (int, np.integer)) and 0 <= rank < comm.size):
        raise ValueError(f"rank: expected an integer in [0, {comm.size}), found {rank!r}")
    radius = 0.5 * diameter
    dimensions = {"diameter": diameter, "height": height, "size": size}
    if band is not None:
        if cell != "tetrahedron":
            raise ValueError("cylinder: a band needs cell='tetrahedron'")
        thickness = _positive("band thickness", band[2])
        dimensions["band"] = {"point": [float(v) for v in band[0]], "normal": [float(v) for v in band[1]],
                              "thickness": thickness}

    with dolfinx.common.Timer("granular-ms: mesh cylinder"):
        error = None
        model = None
        session = contextlib.ExitStack()
        if comm.rank == rank:
            options = {} if cell == "hexahedron" else {"Mesh.MeshSizeMax": size}
            try:
                gmsh = session.enter_context(_gmsh_model(f"granular-ms-cylinder-{cell}", options))
                if band is not None:
                    volumes = _banded_tet_cylinder(gmsh, radius, height, band)
                else:
                    volumes = (_ogrid_cylinder if cell == "hexahedron" else _layered_tet_cylinder)(
                        gmsh, radius, height, size
                    )
                gmsh.model.addPhysicalGroup(3, volumes, SPECIMEN)
                gmsh.model.mesh.generate(3)
                types = list(gmsh.model.mesh.getElementTypes(3))
                if cell == "hexahedron" and types != [_GMSH_HEXAHEDRON]:
                    raise RuntimeError(f"O-grid meshing produced gmsh element types {types}, expected only hexahedra")
                model = gmsh.model
            except Exception as exc:  # reported on every rank below
                error = f"{type(exc).__name__}: {exc}"
                session.close()
        error = comm.bcast(error, root=rank)
        if error is not None:
            raise RuntimeError(f"gmsh cylinder (D={diameter}, H={height}, size={size}, {cell}) failed: {error}")
        with session:
            mesh, _, _ = compat.model_to_mesh(model, comm, rank, gdim=3)
    return _tagged(mesh, "cylinder", dimensions)


# --------------------------------------------------------------------------- bricks


def box(
    comm,
    lengths: Sequence[float],
    cells: Sequence[int] = (2, 2, 2),
    cell: str = "hexahedron",
    origin: Sequence[float] = (0.0, 0.0, 0.0),
) -> TaggedMesh:
    """Box ``origin + [0, Lx] × [0, Ly] × [0, Lz]`` of ``nx × ny × nz`` bricks.

    ``cell="tetrahedron"`` splits each brick into 6 tetrahedra. The default ``cells=(2, 2, 2)``
    is the paper's 8-brick cube (one brick per DEM octant).
    """
    lengths = np.array(_triple("lengths", lengths, _positive))
    counts = list(_triple("cells", cells, _count))
    origin = np.array(_triple("origin", origin, _real))
    cell = _cell(cell)
    with dolfinx.common.Timer("granular-ms: mesh box"):
        mesh = dolfinx.mesh.create_box(comm, [origin, origin + lengths], counts, _DOLFINX_CELLS[cell])
    dimensions = {"lengths": tuple(lengths.tolist()), "origin": tuple(origin.tolist()), "cells": tuple(counts)}
    return _tagged(mesh, "box", dimensions)


def grid_cells(shape: tuple[int, int, int]) -> np.ndarray:
    """Hexahedra ``(num_cells, 8)`` of a node grid of ``shape = (nx, ny, nz)`` nodes.

    Node (i, j, k) has number ``i + nx·(j + ny·k)``; cell (i, j, k) has number
    ``i + (nx−1)·(j + (ny−1)·k)`` (the cell order of :func:`granular_ms.micro.cells.grid_cells`
    too) and its nodes in dolfinx's tensor-product order (x fastest, then y, then z).
    """
    nx, ny, nz = shape
    i, j, k = (a.ravel() for a in np.meshgrid(np.arange(nx - 1), np.arange(ny - 1), np.arange(nz - 1), indexing="ij"))
    order = np.lexsort((i, j, k))  # cell number i + (nx-1)(j + (ny-1)k)
    i, j, k = i[order], j[order], k[order]
    corners = [(di, dj, dk) for dk in (0, 1) for dj in (0, 1) for di in (0, 1)]
    return np.stack([(i + di) + nx * ((j + dj) + ny * (k + dk)) for di, dj, dk in corners], axis=1).astype(np.int64)


def grid(comm, x: Sequence[float], y: Sequence[float], z: Sequence[float], rank: int = 0) -> TaggedMesh:
    """Trilinear bricks whose nodes are exactly the points ``x × y × z`` (1D arrays, metres).

    The arrays may be non-uniform but must be strictly increasing, with at least 2 entries
    each; every rank passes the same arrays, the mesh is built on ``rank`` and distributed.
    The original cell index (:func:`compat.original_cell_index`) of brick (i, j, k), the one
    between ``x[i]..x[i+1]``, ``y[j]..y[j+1]``, ``z[k]..z[k+1]``, is ``i + (nx−1)·(j + (ny−1)·k)``
    with ``nx = len(x)``, ``ny = len(y)``.
    """
    axes = [_axis(name, values) for name, values in zip("xyz", (x, y, z))]
    shape = tuple(len(a) for a in axes)
    with dolfinx.common.Timer("granular-ms: mesh grid"):
        if comm.rank == rank:
            px, py, pz = np.meshgrid(*axes, indexing="ij")
            points = np.stack([px.ravel(order="F"), py.ravel(order="F"), pz.ravel(order="F")], axis=1)
            topology = grid_cells(shape)
        else:
            points = np.empty((0, 3), dtype=np.float64)
            topology = np.empty((0, 8), dtype=np.int64)
        mesh = compat.create_mesh(comm, topology, points, "hexahedron")
    lo = np.array([a[0] for a in axes])
    hi = np.array([a[-1] for a in axes])
    dimensions = {"lengths": tuple((hi - lo).tolist()), "origin": tuple(lo.tolist()), "nodes": shape}
    return _tagged(mesh, "grid", dimensions)


def dic_bricks(comm, centres: np.ndarray, rank: int = 0) -> TaggedMesh:
    """The paper's Fig. 9 mesh: trilinear bricks whose nodes are DIC element centroids.

    ``centres`` ``(E, 3)`` are the centroids of the kept DIC elements (m, on a regular lattice,
    possibly with holes where elements were dropped). The cropping is a cylinder; a hole
    inside it (the elements dropped on a bad node) is part of the specimen and of the mesh,
    since the PIV field is looked up by location and a brick needs no DIC data of its own: a
    lattice point counts when its vertical column holds a kept centroid below it and one above
    it (or is one). Counting only the kept centroids, each bad node cuts the box: on the default
    manufactured set its 12 bad nodes left 4 × 4 × 4 bricks of a region 18 bricks tall. The
    mesh is the :func:`grid` on the largest box of lattice points, centred on the axis
    x = y = 0, whose every point counts: all z levels between the lowest and the highest one
    that are complete over that square. Every rank passes the same centres.
    """
    c = np.asarray(centres, float)
    if c.ndim != 2 or c.shape[1] != 3 or c.shape[0] < 8:
        raise ValueError(f"dic_bricks: need (E >= 8, 3) element centres, found shape {c.shape}")
    axes, index = [], []
    for d in range(3):
        step = np.min(np.diff(np.unique(np.round(c[:, d], 12)))) if np.unique(c[:, d]).size > 1 else 1.0
        i = np.round((c[:, d] - c[:, d].min()) / step).astype(int)
        axes.append(c[:, d].min() + step * np.arange(i.max() + 1))
        index.append(i)
    occupied = np.zeros([len(a) for a in axes], dtype=bool)
    occupied[index[0], index[1], index[2]] = True
    # a point between kept centroids of its column lies inside the cropped cylinder
    below = np.maximum.accumulate(occupied, axis=2)
    above = np.maximum.accumulate(occupied[:, :, ::-1], axis=2)[:, :, ::-1]
    occupied = below & above
    ic = [int(np.argmin(np.abs(axes[d]))) for d in range(2)]  # the lattice column nearest the axis
    best = None
    for h in range(1, max(occupied.shape[:2])):
        lo, hi = [ic[d] - h // 2 for d in range(2)], [ic[d] - h // 2 + h for d in range(2)]
        if min(lo) < 0 or hi[0] >= occupied.shape[0] or hi[1] >= occupied.shape[1]:
            break
        full = occupied[lo[0]:hi[0] + 1, lo[1]:hi[1] + 1].all(axis=(0, 1))
        levels = np.flatnonzero(full)
        if levels.size < 2:
            break
        # the longest run of consecutive complete levels
        runs = np.split(levels, np.flatnonzero(np.diff(levels) > 1) + 1)
        run = max(runs, key=len)
        if len(run) < 2:
            break
        best = (lo, hi, run[0], run[-1])
    if best is None:
        raise ValueError("dic_bricks: the element centres hold no complete box of 2 x 2 x 2 points")
    lo, hi, k0, k1 = best
    return grid(comm, axes[0][lo[0]:hi[0] + 1], axes[1][lo[1]:hi[1] + 1], axes[2][k0:k1 + 1], rank)


# --------------------------------------------------------------------------- configuration

#: Fields of each mesh kind in a configuration table: (required, optional).
FIELDS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "box": (("lengths",), ("cell", "cells", "origin")),
    "cylinder": (("diameter", "height", "size"), ("cell",)),
    "grid": (("x", "y", "z"), ()),
}
_FACTORIES = {"box": box, "cylinder": cylinder, "grid": grid}


def from_config(comm, table: Mapping[str, Any]) -> TaggedMesh:
    """A mesh from a configuration table, e.g. ``{"kind": "cylinder", "diameter": 0.011,
    "height": 0.022, "size": 0.0015, "cell": "hexahedron"}``, ``{"kind": "box", "lengths":
    [0.01, 0.01, 0.01], "cells": [2, 2, 2]}`` or ``{"kind": "grid", "x": [...], "y": [...],
    "z": [...]}``. Unknown kinds or fields, and missing fields, raise ``ValueError``.
    """
    if not isinstance(table, Mapping):
        raise ValueError(f"mesh: expected a table with a 'kind', found {type(table).__name__}")
    kinds = ", ".join(sorted(FIELDS))
    if "kind" not in table:
        raise ValueError(f"mesh: missing field 'kind' (one of {kinds})")
    kind = table["kind"]
    if kind not in FIELDS:
        raise ValueError(f"mesh field 'kind': unknown kind {kind!r}; known kinds: {kinds}")
    required, optional = FIELDS[kind]
    fields = {key: value for key, value in table.items() if key != "kind"}
    allowed = ", ".join(sorted(("kind",) + required + optional))
    for key in fields:
        if key not in required and key not in optional:
            raise ValueError(f"mesh field {key!r} is not known for kind {kind!r}; allowed fields: {allowed}")
    for key in required:
        if key not in fields:
            raise ValueError(f"mesh field {key!r} is missing for kind {kind!r}; allowed fields: {allowed}")
    return _FACTORIES[kind](comm, **fields)


def write_xdmf(tagged: TaggedMesh, path) -> None:
    """Write the mesh and its facet tags (named ``facet_tags``) to an XDMF file, e.g. for ParaView."""
    with dolfinx.io.XDMFFile(tagged.mesh.comm, str(path), "w") as xdmf:
        xdmf.write_mesh(tagged.mesh)
        compat.write_meshtags(xdmf, tagged.facet_tags, tagged.mesh)


__all__ = [
    "BOTTOM",
    "BOUNDARY_NAMES",
    "CELLS",
    "FIELDS",
    "LATERAL",
    "OGRID_CORE",
    "PLATEN_TOLERANCE",
    "SPECIMEN",
    "TOP",
    "TaggedMesh",
    "box",
    "cylinder",
    "dic_bricks",
    "from_config",
    "grid",
    "grid_cells",
    "tag_boundaries",
    "write_xdmf",
]
