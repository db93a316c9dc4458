"""The one place that knows how dolfinx versions differ (Debian 12: 0.5.2, Debian 13: 0.9.0).

Every difference is decided by *feature detection* — does the module have this factory, does
the method take that argument — never by comparing version strings, so that the call sites in
the rest of :mod:`granular_ms.continuum` stay legal on both and on later releases.

Array conventions: quadrature values are handled as ``(num_cells, num_points, value_size)``
arrays, cell by cell in local cell numbering, with points in the order of
:func:`quadrature_points`.
"""

from __future__ import annotations

import functools
import inspect
import os
import time
from pathlib import Path

import basix
import dolfinx
import dolfinx.fem
import dolfinx.jit
import dolfinx.fem.petsc  # must be imported explicitly on 0.9
import dolfinx.io
import dolfinx.mesh
import numpy as np
import ufl

from granular_ms import interrupts

# PT-Scotch, dolfinx's mesh partitioner on Debian, partitions with threads, and then differently
# from call to call: the same mesh on the same ranks got one of several partitions, so that two
# runs differed in round-off and a checkpoint's state did not fit the mesh of the run continuing
# it (granular_ms.continuum.checkpoint). With one thread the partition is a function of the mesh
# and the rank count (Scotch reads the variable at every partitioning, so setting it here, after
# dolfinx is loaded, is in time). A value the user set is kept.
os.environ.setdefault("SCOTCH_PTHREAD_NUMBER", "1")

try:  # basix >= 0.7 carries the UFL elements; 0.5 has basix.ufl_wrapper and ufl's own elements
    import basix.ufl as _basix_ufl

    _HAS_BASIX_UFL = hasattr(_basix_ufl, "quadrature_element")
except ImportError:  # pragma: no cover - depends on the installed release
    _basix_ufl = None
    _HAS_BASIX_UFL = False

#: Installed dolfinx version, for reports only (never used to choose a code path).
DOLFINX_VERSION = dolfinx.__version__

#: Quadrature scheme used everywhere; the same name in measures and quadrature elements.
QUADRATURE_SCHEME = "default"


def _parameters(func) -> tuple[str, ...]:
    try:
        return tuple(inspect.signature(func).parameters)
    except (TypeError, ValueError):  # compiled methods without a signature
        return ()


# --------------------------------------------------------------------------- just-in-time compilation


def _jit_options() -> dict:
    get = getattr(dolfinx.jit, "get_options", None) or dolfinx.jit.get_parameters
    return get()


def _clear_dead_compiles() -> int:
    """Mark as failed (``.c.failed``, as FFCx does) the C files in the JIT cache that have no
    ``.c.cached`` marker and are older than the JIT timeout: compiles of processes that were
    killed (``mpirun`` ends its ranks 0.5 s after it is interrupted), which a later run would
    wait for and then fail on ("JIT compilation timed out"). Returns how many."""
    options = _jit_options()
    cache, timeout = Path(str(options["cache_dir"])).expanduser(), float(options["timeout"])
    cleared = 0
    for c_file in cache.glob("*.c") if cache.is_dir() else ():
        try:
            if (not c_file.with_suffix(".c.cached").exists()
                    and time.time() - c_file.stat().st_mtime > timeout):
                os.replace(c_file, c_file.with_suffix(".c.failed"))
                cleared += 1
        except OSError:  # another process got there first
            pass
    return cleared


_cleared = False


def _held(compile_here):
    """dolfinx's JIT on one process (FFCx; under MPI on rank 0 first), with an interrupt held
    until it is over, since FFCx marks a compile as failed on an ``Exception`` only: an
    interrupt in the middle of one left its C file behind, and the next run waited for it and
    failed. Compiles left by killed processes are cleared once per process, and again when FFCx
    has waited its timeout for one (a rerun just after ``mpirun`` was interrupted), which is
    then compiled anew."""

    @functools.wraps(compile_here)
    def held(*args, **kwargs):
        global _cleared
        with interrupts.deferred():
            if not _cleared:
                _cleared = True
                _clear_dead_compiles()
            try:
                return compile_here(*args, **kwargs)
            except TimeoutError:
                if not _clear_dead_compiles():
                    raise
            return compile_here(*args, **kwargs)

    held.granular_ms_held = True
    return held


_compile_here = getattr(dolfinx.jit.ffcx_jit, "__wrapped__", None)  # inside dolfinx's MPI wrapper
if hasattr(dolfinx.jit, "mpi_jit_decorator") and not hasattr(_compile_here, "granular_ms_held"):
    dolfinx.jit.ffcx_jit = dolfinx.jit.mpi_jit_decorator(_held(_compile_here))


# --------------------------------------------------------------------------- function spaces


def function_space(mesh, family: str, degree: int, shape: tuple[int, ...] = ()):
    """A Lagrange-type space of scalars (``shape=()``), vectors ``(n,)`` or tensors ``(n, m)``."""
    shape = tuple(shape)
    if hasattr(dolfinx.fem, "functionspace"):
        element = (family, degree, shape) if shape else (family, degree)
        return dolfinx.fem.functionspace(mesh, element)
    if not shape:
        return dolfinx.fem.FunctionSpace(mesh, (family, degree))
    if len(shape) == 1:
        return dolfinx.fem.VectorFunctionSpace(mesh, (family, degree), dim=shape[0])
    return dolfinx.fem.TensorFunctionSpace(mesh, (family, degree), shape=shape)


def vector_space(mesh, degree: int = 1, family: str = "Lagrange"):
    """Displacement-type space with ``gdim`` components."""
    return function_space(mesh, family, degree, (mesh.geometry.dim,))


def cell_name(mesh) -> str:
    """Name of the mesh's cell type, e.g. ``"hexahedron"``."""
    return mesh.topology.cell_type.name


def quadrature_space(mesh, degree: int, shape: tuple[int, ...] = ()):
    """Quadrature space of the default scheme of ``degree``, values of ``shape`` (``()`` or ``(n,)``)."""
    shape = tuple(shape)
    if _HAS_BASIX_UFL:
        element = _basix_ufl.quadrature_element(cell_name(mesh), shape, QUADRATURE_SCHEME, degree)
        return dolfinx.fem.functionspace(mesh, element)
    cell = mesh.ufl_cell()
    if not shape:
        element = ufl.FiniteElement("Quadrature", cell, degree, quad_scheme=QUADRATURE_SCHEME)
    elif len(shape) == 1:
        element = ufl.VectorElement("Quadrature", cell, degree, dim=shape[0], quad_scheme=QUADRATURE_SCHEME)
    else:
        raise ValueError(f"quadrature values of shape {shape} are not supported; use a vector (Mandel) shape")
    return dolfinx.fem.FunctionSpace(mesh, element)


def quadrature_measure(mesh, degree: int):
    """``dx`` with the quadrature rule that :func:`quadrature_space` of ``degree`` uses."""
    return ufl.Measure(
        "dx", domain=mesh, metadata={"quadrature_degree": degree, "quadrature_rule": QUADRATURE_SCHEME}
    )


@functools.lru_cache(maxsize=None)
def _reference_quadrature(name: str, degree: int) -> tuple[np.ndarray, np.ndarray]:
    points, weights = basix.make_quadrature(getattr(basix.CellType, name), degree)
    return np.asarray(points, dtype=float), np.asarray(weights, dtype=float)


def quadrature_points(mesh, degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Reference points ``(num_points, tdim)`` and weights ``(num_points,)`` of the default rule."""
    points, weights = _reference_quadrature(cell_name(mesh), degree)
    return points.copy(), weights.copy()


# --------------------------------------------------------------------------- expressions


def expression(ufl_expr, points: np.ndarray):
    """Compile ``ufl_expr`` for evaluation at reference ``points`` ``(num_points, tdim)``."""
    return dolfinx.fem.Expression(ufl_expr, np.asarray(points, dtype=float))


_EVAL_TAKES_MESH = "mesh" in _parameters(dolfinx.fem.Expression.eval)


def evaluate(expr, mesh, cells: np.ndarray) -> np.ndarray:
    """Evaluate a compiled expression on ``cells``; returns ``(num_cells, num_points, value_size)``."""
    cells = np.asarray(cells, dtype=np.int32)
    values = expr.eval(mesh, cells) if _EVAL_TAKES_MESH else expr.eval(cells)
    num_points = expr.X().shape[0] if callable(getattr(expr, "X", None)) else expr.X.shape[0]
    if len(cells) == 0:  # a rank without cells: -1 cannot be inferred from an empty array
        return np.zeros((0, num_points, int(np.prod(expr.ufl_expression.ufl_shape, dtype=int))))
    return np.asarray(values).reshape(len(cells), num_points, -1)


# --------------------------------------------------------------------------- dofmaps and values


def _as_2d(dofmap_list, num_per_cell: int) -> np.ndarray:
    if isinstance(dofmap_list, np.ndarray):
        return dofmap_list.reshape(-1, num_per_cell)
    return dofmap_list.array.reshape(-1, num_per_cell)


def cell_dofs(V) -> np.ndarray:
    """Block dofs of every local cell (owned then ghost), ``(num_cells, dofs_per_cell)``."""
    return _as_2d(V.dofmap.list, V.dofmap.dof_layout.num_dofs)


def geometry_dofs(mesh) -> np.ndarray:
    """Geometry node indices per local cell, ``(num_cells, nodes_per_cell)``."""
    dm = mesh.geometry.dofmap
    if isinstance(dm, np.ndarray):
        return dm
    return dm.array.reshape(dm.num_nodes, -1)


def num_owned_cells(mesh) -> int:
    """Number of cells owned by this rank (ghosts excluded)."""
    return mesh.topology.index_map(mesh.topology.dim).size_local


def original_cell_index(mesh) -> np.ndarray:
    """Input (gmsh/generator) index of each local cell: a rank-independent key."""
    return np.asarray(mesh.topology.original_cell_index, dtype=np.int64)


def set_quadrature_values(f, values: np.ndarray, cells: np.ndarray | None = None) -> None:
    """Write ``values`` ``(num_cells, num_points, bs)`` into the quadrature function ``f``.

    ``cells`` defaults to the owned cells; ghost values are then filled by a forward scatter.
    """
    V = f.function_space
    bs = V.dofmap.index_map_bs
    if cells is None:
        cells = np.arange(num_owned_cells(V.mesh), dtype=np.int32)
    dofs = cell_dofs(V)[cells]  # (num_cells, num_points)
    values = np.asarray(values, dtype=float).reshape(len(cells), dofs.shape[1], bs)
    f.x.array[(bs * dofs)[..., None] + np.arange(bs)] = values
    f.x.scatter_forward()


def get_quadrature_values(f, cells: np.ndarray | None = None) -> np.ndarray:
    """Read a quadrature function as ``(num_cells, num_points, bs)`` (owned cells by default)."""
    V = f.function_space
    bs = V.dofmap.index_map_bs
    if cells is None:
        cells = np.arange(num_owned_cells(V.mesh), dtype=np.int32)
    dofs = cell_dofs(V)[cells]
    return f.x.array[(bs * dofs)[..., None] + np.arange(bs)].copy()


# --------------------------------------------------------------------------- PETSc and forms


def petsc_vector(f):
    """The PETSc ``Vec`` that shares memory with ``f.x``."""
    x = f.x
    return x.petsc_vec if hasattr(x, "petsc_vec") else f.vector


_FORM_PARAMS = _parameters(dolfinx.fem.form)
_FORM_OPTIONS_KEY = "form_compiler_options" if "form_compiler_options" in _FORM_PARAMS else "form_compiler_params"
_JIT_OPTIONS_KEY = "jit_options" if "jit_options" in _FORM_PARAMS else "jit_params"


def form(ufl_form, form_compiler_options: dict | None = None, jit_options: dict | None = None):
    """Compile a UFL form; the option dictionaries are passed under whichever names this dolfinx uses."""
    kwargs = {}
    if form_compiler_options:
        kwargs[_FORM_OPTIONS_KEY] = form_compiler_options
    if jit_options:
        kwargs[_JIT_OPTIONS_KEY] = jit_options
    return dolfinx.fem.form(ufl_form, **kwargs)


def apply_lifting(b, a_forms, bcs, x0, scale: float) -> None:
    """``b -= scale · A (g − x0)`` for each form; positional so that ``scale``/``alpha`` both work."""
    dolfinx.fem.petsc.apply_lifting(b, a_forms, bcs, x0, scale)


def set_bc(b, bcs, x0, scale: float) -> None:
    """``b[bc dofs] = scale · (g − x0)``; positional for the same reason as :func:`apply_lifting`."""
    dolfinx.fem.petsc.set_bc(b, bcs, x0, scale)


# --------------------------------------------------------------------------- meshes and I/O


def model_to_mesh(model, comm, rank: int = 0, gdim: int = 3):
    """Distribute the gmsh ``model`` held on ``rank``: returns ``(mesh, cell_tags, facet_tags)``."""
    import dolfinx.io.gmshio  # not imported by dolfinx.io itself

    data = dolfinx.io.gmshio.model_to_mesh(model, comm, rank, gdim=gdim)
    if hasattr(data, "mesh"):  # a named MeshData record
        return data.mesh, data.cell_tags, data.facet_tags
    return data[0], data[1], data[2]


_CREATE_MESH_PARAMS = _parameters(dolfinx.mesh.create_mesh)
# the coordinate element is ``domain`` (a ufl.Mesh) on 0.5 and ``e`` (ufl.Mesh or basix element) later
_CREATE_MESH_ELEMENT_KEY = "domain" if "domain" in _CREATE_MESH_PARAMS else "e"


def coordinate_domain(cell_name: str, gdim: int = 3, degree: int = 1):
    """UFL domain of a Lagrange coordinate element of ``degree`` on ``cell_name`` in ``gdim`` dimensions."""
    if _basix_ufl is not None and hasattr(_basix_ufl, "element"):
        element = _basix_ufl.element("Lagrange", cell_name, degree, shape=(gdim,))
    else:
        element = ufl.VectorElement("Lagrange", ufl.Cell(cell_name, geometric_dimension=gdim), degree, dim=gdim)
    return ufl.Mesh(element)


def create_mesh(comm, cells: np.ndarray, x: np.ndarray, cell_name: str, degree: int = 1):
    """Distribute a mesh given by node ``x`` ``(num_nodes, gdim)`` and ``cells`` ``(num_cells, nodes_per_cell)``.

    Node numbers in ``cells`` are global indices into the ``x`` of all ranks together (usually
    one rank passes everything and the others empty arrays of the same number of columns);
    nodes per cell follow dolfinx's ordering (tensor-product order for hexahedra).
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    cells = np.ascontiguousarray(cells, dtype=np.int64)
    kwargs = {"cells": cells, "x": x, _CREATE_MESH_ELEMENT_KEY: coordinate_domain(cell_name, x.shape[1], degree)}
    return dolfinx.mesh.create_mesh(comm, **kwargs)


def write_meshtags(xdmf, tags, mesh) -> None:
    """Write mesh tags to an open ``XDMFFile`` (the geometry argument is required on newer dolfinx)."""
    if "x" in _parameters(xdmf.write_meshtags):
        xdmf.write_meshtags(tags, mesh.geometry)
    else:
        xdmf.write_meshtags(tags)


def read_meshtags(xdmf, mesh, name: str):
    """Read the mesh tags called ``name`` from an open ``XDMFFile``."""
    return xdmf.read_meshtags(mesh, name)


def meshtags(mesh, dim: int, entities: np.ndarray, values: np.ndarray):
    """Mesh tags of ``dim``-entities (sorted as dolfinx requires)."""
    entities = np.asarray(entities, dtype=np.int32)
    values = np.asarray(values, dtype=np.int32)
    order = np.argsort(entities)
    return dolfinx.mesh.meshtags(mesh, dim, entities[order], values[order])


__all__ = [
    "DOLFINX_VERSION",
    "QUADRATURE_SCHEME",
    "apply_lifting",
    "assemble_matrix_into",
    "assemble_vector_into",
    "cell_dofs",
    "cell_name",
    "coordinate_domain",
    "create_matrix",
    "create_mesh",
    "create_vector",
    "evaluate",
    "expression",
    "form",
    "function_space",
    "geometry_dofs",
    "get_quadrature_values",
    "meshtags",
    "model_to_mesh",
    "num_owned_cells",
    "original_cell_index",
    "petsc_vector",
    "quadrature_measure",
    "quadrature_points",
    "quadrature_space",
    "read_meshtags",
    "set_bc",
    "set_quadrature_values",
    "vector_space",
    "write_meshtags",
]


def create_vector(linear_form):
    """A PETSc vector laid out for assembling ``linear_form``."""
    return dolfinx.fem.petsc.create_vector(linear_form)


def create_matrix(bilinear_form):
    """A PETSc matrix laid out for assembling ``bilinear_form``."""
    return dolfinx.fem.petsc.create_matrix(bilinear_form)


def assemble_matrix_into(A, bilinear_form, bcs) -> None:
    """Zero ``A`` and assemble ``bilinear_form`` into it (unit diagonal on Dirichlet rows)."""
    A.zeroEntries()
    dolfinx.fem.petsc.assemble_matrix(A, bilinear_form, bcs)
    A.assemble()


def assemble_vector_into(b, linear_form) -> None:
    """Zero ``b`` and assemble ``linear_form`` into it (no ghost accumulation yet)."""
    with b.localForm() as local:
        local.set(0.0)
    dolfinx.fem.petsc.assemble_vector(b, linear_form)
