"""Memory and time of a run, estimated before anything is built, so that an impossible run is
refused in a second instead of taking the machine's memory until the kernel kills it.

**Continuum.** :func:`continuum_size` counts the cells, vertices and displacement dofs of a mesh
table from the same formulas the mesh factories use, without building the mesh:

- hexahedral cylinder (the O-grid of :func:`granular_ms.continuum.meshes.cylinder`):
  n = max(2, ⌈πR/(2h)⌉) cells per quarter arc, m = max(1, ⌈0.4R/h⌉) radial cells of the curved
  blocks, L = ⌈H/h⌉ layers: (n² + 4nm)·L cells and ((n+1)² + 4nm)·(L+1) vertices (exact);
- tetrahedral cylinder (disk triangulated by gmsh, extruded, 3 tetrahedra per prism): T ≈
  2.34 A/h² + 0.76 P/h triangles per layer (A, P the disk's area and perimeter; fitted to gmsh
  5-4-... on this machine, within 20 % from h = D/3 to D/16, exact in the vertex/edge algebra);
- box and grid: exact from the cell counts.

Degree-2 displacements count vertices plus edges (tetrahedra) or the half-spacing node grid
(hexahedra). :func:`continuum_resources` turns dofs into peak resident memory and wall time per
Newton iteration, with the power laws below, fitted to ``benchmarks/problem_size.py`` on this
machine (Debian 12, dolfinx 0.5.2, PETSc 3.18, one rank, 2 load steps of the constant-PIV
triaxial of an 11 × 22 mm cylinder):

    ==========  ==========  ======================================  ========================
    solver      dofs        measured peak memory − 91 MB (MB)        fit (MB)
    ==========  ==========  ======================================  ========================
    MUMPS       756 – 25k   69, 109, 112, 176, 240, 414, 393         65 + 5.0e-4 · N^(4/3)
    GAMG        4.7k – 57k  74, 106, 122, 165, 170, 344              50 + 5.2e-3 · N
    ==========  ==========  ======================================  ========================

  (MUMPS at N = 756, 4656, 4896, 11523, 14352, 24012, 25017; GAMG at 4656, 11523, 14352,
  25017, 24012, 56544; hexahedra P1 and tetrahedra P2 alike.) The N^(4/3) of MUMPS is the fill
  of a nested-dissection LU factor of a 3D mesh. Wall time per Newton iteration (assembly,
  return map, factorisation or GMRES solve), with the machine shared and hence ±50 %:
  MUMPS 0.9 s at 4.7k dofs, 8.9 s at 24k (≈ 8.0e-6 · N^1.38 s); GAMG 0.65 s at 4.7k, 2.0 s at
  24k, 6.4 s at 57k (≈ 1.1e-4 · N s). A run is estimated at
  :data:`ITERATIONS_PER_STEP` iterations per load step.

On N ranks the memory is the total over the ranks (each rank also holds the interpreter and the
libraries, :data:`BASE_MB`) and the time divides by about N.

**DEM.** :func:`dem_resources`: memory ≈ :data:`DEM_BASE_MB` + :data:`DEM_BYTES_PER_PARTICLE` per
sphere (state arrays, neighbour list with skin, contact springs and snapshots in memory), and time
from the particle steps per second of the engine (:data:`DEM_PARTICLE_STEPS_PER_S`, measured with
``granular-ms dem triaxial`` on this machine) times the step count of the protocol's estimate.

:func:`check_resources` compares an estimate with ``MemAvailable`` of ``/proc/meminfo`` and raises
:class:`~granular_ms.errors.InputError` when the run cannot fit, or would take more than
:data:`MAX_SECONDS` (30 days); ``granular-ms triaxial`` and ``granular-ms dem triaxial`` skip
the check with ``--no-size-check``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Mapping
from typing import Any

from granular_ms.errors import InputError

#: O-grid constants of the hexahedral cylinder (as in :mod:`granular_ms.continuum.meshes`).
OGRID_CORE = 0.6
#: Triangles per layer of the tetrahedral cylinder: a·A/h² + b·P/h (fitted, see the docstring).
TET_AREA_COEFFICIENT = 2.34
TET_PERIMETER_COEFFICIENT = 0.76


@dataclass(frozen=True)
class MeshSize:
    """Counts of a mesh before it is built: cells, vertices and displacement dofs (3 per node)."""

    kind: str
    cell: str
    degree: int
    cells: int
    vertices: int
    dofs: int


def _ceil(x: float) -> int:
    """⌈x⌉, capped at 1e30 so that a vanishing element size gives a huge count, not inf."""
    return math.ceil(min(x, 1e30)) if math.isfinite(x) else 10 ** 30


def _tet_edges(vertices_2d: int, edges_2d: int, layers: int) -> int:
    # horizontal edges on every level, vertical edges and one diagonal per side face per layer
    return edges_2d * (layers + 1) + vertices_2d * layers + edges_2d * layers


def _cylinder(diameter: float, height: float, size: float, cell: str, degree: int) -> tuple[int, int, int]:
    size = max(size, 1e-12 * min(diameter, height))  # below that, "too many" is all there is to say
    radius = 0.5 * diameter
    layers = max(1, _ceil(height / size))
    if cell == "hexahedron":
        n = max(2, _ceil(0.5 * math.pi * radius / size))
        m = max(1, _ceil((1.0 - OGRID_CORE) * radius / size))
        cells = (n * n + 4 * n * m) * layers
        vertices = ((n + 1) ** 2 + 4 * n * m) * (layers + 1)
        if degree == 1:
            return cells, vertices, vertices
        n2, m2 = 2 * n, 2 * m
        return cells, vertices, ((n2 + 1) ** 2 + 4 * n2 * m2) * (2 * layers + 1)
    boundary = max(3, _ceil(math.pi * diameter / size))
    triangles = max(boundary, _ceil(TET_AREA_COEFFICIENT * math.pi * (radius / size) ** 2
                                    + TET_PERIMETER_COEFFICIENT * math.pi * diameter / size))
    vertices_2d = triangles // 2 + boundary // 2 + 1  # Euler's formula of a triangulated disk
    edges_2d = (3 * triangles + boundary) // 2
    vertices = vertices_2d * (layers + 1)
    nodes = vertices if degree == 1 else vertices + _tet_edges(vertices_2d, edges_2d, layers)
    return 3 * triangles * layers, vertices, nodes


def _box(counts: tuple[int, int, int], cell: str, degree: int) -> tuple[int, int, int]:
    nx, ny, nz = counts
    vertices = (nx + 1) * (ny + 1) * (nz + 1)
    if cell == "hexahedron":
        cells = nx * ny * nz
        nodes = vertices if degree == 1 else (2 * nx + 1) * (2 * ny + 1) * (2 * nz + 1)
        return cells, vertices, nodes
    edges = nx * (ny + 1) * (nz + 1) + (nx + 1) * ny * (nz + 1) + (nx + 1) * (ny + 1) * nz
    faces = nx * ny * (nz + 1) + nx * (ny + 1) * nz + (nx + 1) * ny * nz
    edges += faces + nx * ny * nz  # one diagonal per face and one through each brick
    return 6 * nx * ny * nz, vertices, vertices if degree == 1 else vertices + edges


def continuum_size(mesh: Mapping[str, Any], degree: int | None = None) -> MeshSize:
    """Cells, vertices and dofs of a (validated) ``[mesh]`` table, without building the mesh.

    ``degree`` is the displacement degree (default: 1 on hexahedra, 2 on tetrahedra).
    """
    kind = mesh["kind"]
    cell = mesh.get("cell", "hexahedron")
    if kind == "grid":
        cell = "hexahedron"
    k = degree or (2 if cell == "tetrahedron" else 1)
    if kind == "cylinder":
        cells, vertices, nodes = _cylinder(float(mesh["diameter"]), float(mesh["height"]),
                                           float(mesh["size"]), cell, k)
    elif kind == "box":
        cells, vertices, nodes = _box(tuple(int(c) for c in mesh.get("cells", (2, 2, 2))), cell, k)
    elif kind == "grid":
        counts = tuple(len(mesh[a]) - 1 for a in "xyz")
        cells, vertices, nodes = _box(counts, "hexahedron", k)
    else:
        raise ValueError(f"mesh kind {kind!r} has no size estimate")
    return MeshSize(kind, cell, k, cells, vertices, 3 * nodes)


# --------------------------------------------------------------------------- measured figures

#: Resident memory of one rank after the imports (interpreter, dolfinx, PETSc, numba), MB.
BASE_MB = 91.0
#: Peak memory above BASE_MB: c + a · dofs^b MB, per linear solver (fitted, see the docstring).
MEMORY_LAW = {"mumps": (65.0, 5.0e-4, 4.0 / 3.0), "gamg": (50.0, 5.2e-3, 1.0)}
#: Wall time per Newton iteration on one rank: c + a · dofs^b s, per linear solver.
TIME_LAW = {"mumps": (0.0, 8.0e-6, 1.38), "gamg": (0.0, 1.1e-4, 1.0)}
#: Newton iterations per load step assumed for the time estimate (3–5 measured).
ITERATIONS_PER_STEP = 4
#: Above this many dofs ``linear = "auto"`` uses GAMG (as :mod:`granular_ms.continuum.linear_solver`).
AUTO_DIRECT_LIMIT = 20_000


@dataclass(frozen=True)
class Resources:
    """Estimated peak resident memory (MB, all ranks together) and wall time (s) of a run."""

    what: str
    memory_mb: float
    time_s: float

    def describe(self) -> str:
        return f"{self.what}: about {_megabytes(self.memory_mb)} and {_duration(self.time_s)}"


def _megabytes(mb: float) -> str:
    for unit, scale in (("TB", 2 ** 20), ("GB", 2 ** 10)):
        if mb >= 10 * scale:
            return f"{mb / scale:,.3g} {unit}" if mb < 1e6 * scale else f"{mb / scale:.2e} {unit}"
    return f"{mb:,.0f} MB"


def _number(n: int) -> str:
    return f"{n:,}" if n < 10 ** 12 else f"{float(n):.3g}"


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.1f} h"
    if seconds < 1e3 * 86400:
        return f"{seconds / 86400:.1f} days"
    return f"{seconds / (365.25 * 86400):.2g} years"


def _power(law: tuple[float, float, float], x: float) -> float:
    c, a, b = law
    return c + a * float(min(x, 10 ** 30)) ** b  # capped: a mesh of 1e30 dofs is refused anyway


def solver_family(linear: str, dofs: int) -> str:
    """``"mumps"`` or ``"gamg"`` (hypre is counted as GAMG): what the memory law is taken for."""
    if linear == "auto":
        return "gamg" if dofs > AUTO_DIRECT_LIMIT else "mumps"
    return "mumps" if linear == "mumps" else "gamg"


def continuum_resources(size: MeshSize, steps: int, linear: str = "mumps", ranks: int = 1) -> Resources:
    """Memory and time of a continuum triaxial of ``steps`` load steps on ``ranks`` ranks."""
    family = solver_family(linear, size.dofs)
    memory = ranks * BASE_MB + _power(MEMORY_LAW[family], size.dofs)
    per_iteration = _power(TIME_LAW[family], size.dofs) / max(1, ranks)
    what = f"{size.kind} of {_number(size.cells)} {size.cell} cells, {_number(size.dofs)} dofs ({family})"
    return Resources(what, memory, steps * ITERATIONS_PER_STEP * per_iteration)


#: Memory of the DEM process without particles, MB (interpreter, numpy, numba), and per
#: particle, bytes: 470 B were measured on loose packings of 8000 → 64000 spheres; a dense
#: packing holds about three times more contact pairs, hence the margin.
DEM_BASE_MB = 128.0
DEM_BYTES_PER_PARTICLE = 2048.0
#: Particle steps per second of the built-in DEM on one core of this machine: 4.9e6 on loose
#: packings of 8000 and 64000 spheres, 2.2e6 for a whole 120-sphere triaxial (dense, small).
DEM_PARTICLE_STEPS_PER_S = 2.0e6
#: Consolidation steps of the triaxial protocol: 36 000 measured for 120 spheres; taken to grow
#: with the sample's width in diameters, n^(1/3).
DEM_CONSOLIDATION_STEPS = 36_000


def dem_resources(particles: int, steps: float) -> Resources:
    """Memory and time of a DEM run of ``particles`` spheres over ``steps`` time steps."""
    memory = DEM_BASE_MB + particles * DEM_BYTES_PER_PARTICLE / 2 ** 20
    return Resources(f"DEM of {_number(particles)} spheres, about {_number(round(steps))} steps", memory,
                     particles * steps / DEM_PARTICLE_STEPS_PER_S)


def dem_triaxial_resources(config) -> Resources:
    """Memory and time of a :class:`~granular_ms.dem.triaxial.TriaxialConfig` run: the
    consolidation steps (see :data:`DEM_CONSOLIDATION_STEPS`) plus the shearing steps
    ε_a / (ε̇ Δt), with ε̇ from the inertial number and Δt from the stiffness scaling."""
    n = config.n_particles
    r_min = 0.5 * config.d50 * (1.0 - config.spread if config.distribution == "uniform" else 0.5)
    m_min = config.density * 4.0 / 3.0 * math.pi * r_min ** 3
    dt = config.dt_factor * math.sqrt(m_min / (config.kappa * config.confining * config.d50))
    shear = config.axial_strain / (config.strain_rate() * dt)
    return dem_resources(n, DEM_CONSOLIDATION_STEPS * (n / 120.0) ** (1.0 / 3.0) + shear)


# --------------------------------------------------------------------------- the check


def available_memory_mb(meminfo: str = "/proc/meminfo") -> float | None:
    """``MemAvailable`` in MB, or None where the kernel does not say."""
    try:
        with open(meminfo) as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


#: A run estimated to take longer than this (s) is refused as well: 30 days.
MAX_SECONDS = 30 * 86400.0


def check_resources(resources: Resources, where: str, available_mb: float | None = None,
                    max_seconds: float = MAX_SECONDS) -> None:
    """Raise :class:`InputError` when ``resources`` needs more memory than is available
    (``available_mb``, default MemAvailable) or more time than ``max_seconds``.

    ``where`` starts the message (the configuration file and key, or the option).
    """
    available = available_memory_mb() if available_mb is None else available_mb
    if available is not None and resources.memory_mb > available:
        raise InputError(f"{where}: {resources.describe()}, but only {_megabytes(available)} are "
                         "available; make the problem smaller or pass --no-size-check")
    if resources.time_s > max_seconds:
        raise InputError(f"{where}: {resources.describe()}, more than {_duration(max_seconds)}; "
                         "make the problem smaller or pass --no-size-check")


__all__ = ["MeshSize", "Resources", "available_memory_mb", "check_resources", "continuum_resources",
           "continuum_size", "dem_resources", "dem_triaxial_resources", "solver_family"]
