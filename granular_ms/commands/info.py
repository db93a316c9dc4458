"""``granular-ms info``: versions of the numerical stack, MPI size, LIGGGHTS location."""

from __future__ import annotations

import importlib
import json
import shutil
import sys

from granular_ms import __version__

#: Modules whose versions are reported, in order.
MODULES = ("dolfinx", "basix", "ufl", "petsc4py", "mpi4py", "gmsh", "numpy", "scipy", "numba")


def _version(name: str) -> str | None:
    try:
        mod = importlib.import_module(name)
    except ImportError:
        return None
    if name == "gmsh":
        return getattr(mod, "__version__", None) or getattr(mod, "GMSH_API_VERSION", None)
    return getattr(mod, "__version__", None)


def mpi_library(version: str) -> str:
    """The first line of an MPI library version string, as printable text: Open MPI 5 ends the
    string with a NUL character, which would otherwise reach the table and the JSON."""
    lines = version.replace("\0", "").strip().splitlines()
    return lines[0].strip() if lines else ""


def collect() -> dict:
    """Return the environment facts as a JSON-serialisable dict."""
    facts = {"granular_ms": __version__, "python": sys.version.split()[0]}
    facts.update({name: _version(name) for name in MODULES})
    try:
        from mpi4py import MPI

        facts["mpi_size"] = MPI.COMM_WORLD.size
        facts["mpi_library"] = mpi_library(MPI.Get_library_version())
    except ImportError:
        facts["mpi_size"] = 1
        facts["mpi_library"] = None
    try:
        from petsc4py import PETSc

        facts["petsc"] = ".".join(str(v) for v in PETSc.Sys.getVersion())
        facts["petsc_scalar"] = "complex" if PETSc.ScalarType().dtype.kind == "c" else "real"
    except ImportError:
        facts["petsc"] = None
    facts["liggghts"] = shutil.which("liggghts")
    try:
        with open("/etc/debian_version") as f:
            facts["debian"] = f.read().strip()
    except OSError:
        facts["debian"] = None
    return facts


def run(args) -> int:
    facts = collect()
    if args.json:
        print(json.dumps(facts, indent=2))
    else:
        width = max(map(len, facts))
        for key, value in facts.items():
            print(f"{key:<{width}}  {value if value is not None else '-'}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("info", help="print versions of dolfinx, PETSc, MPI, ... and where liggghts is")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=run)
