"""Run outputs: ``curves.csv``, ``summary.json`` and ``fields.xdmf`` (for ParaView).

Files are written by rank 0 (CSV, JSON) or collectively (XDMF). Quadrature data go to the
XDMF file as cell means (DG0), the displacement as a P1 field.
"""

from __future__ import annotations

import contextlib
import csv
import ctypes
import json
import logging
import os
import re
from pathlib import Path

import numpy as np

import dolfinx
from granular_ms import tensors
from granular_ms.atomic import atomic_write
from granular_ms.continuum import compat
from granular_ms.csvformat import csv_number
from granular_ms.errors import ComputationError


def write_curves(path: str | Path, records, comm) -> None:
    """``step, eps_a, eps_v, eps_s, p, q, reaction`` per step: SI, tension positive."""
    from granular_ms.continuum.triaxial import CURVE_COLUMNS

    if comm.rank != 0:
        return

    def rows(f):
        w = csv.writer(f)
        w.writerow(CURVE_COLUMNS)
        for r in records:
            w.writerow([r.step] + [csv_number(getattr(r, c)) for c in CURVE_COLUMNS[1:]])

    atomic_write(path, rows, text=True)


def write_json(path: str | Path, data: dict, comm) -> None:
    if comm.rank != 0:
        return
    atomic_write(path, lambda f: f.write(json.dumps(data, indent=2, default=_jsonable) + "\n"), text=True)


def _jsonable(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"{type(x).__name__} is not JSON serialisable")


def _loaded_hdf5() -> str | None:
    """Path of the HDF5 library this process has loaded (the one dolfinx links), if any."""
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                path = line.split()[-1]
                if re.fullmatch(r"libhdf5(_openmpi|_mpich)?\.so(\.\d+)*", os.path.basename(path)):
                    return path
    except OSError:  # not Linux: the stack stays on
        pass
    return None


_hdf5_quiet = False


def quiet_hdf5_errors() -> None:
    """Stop HDF5 from printing its error stack to stderr (``H5Eset_auto2``), unless logging is
    at DEBUG level (``-v``). A failed write is reported once, as a ComputationError naming the
    file; under MPI the stacks of every rank, written piecemeal, would otherwise bury that line
    and could split it."""
    global _hdf5_quiet
    if _hdf5_quiet or logging.getLogger("granular_ms").isEnabledFor(logging.DEBUG):
        return
    path = _loaded_hdf5()
    if path is None:
        return
    try:
        set_auto = ctypes.CDLL(path).H5Eset_auto2
    except (OSError, AttributeError):
        return
    set_auto.argtypes = [ctypes.c_int64, ctypes.c_void_p, ctypes.c_void_p]  # hid_t is 64-bit
    set_auto.restype = ctypes.c_int
    set_auto(0, None, None)  # H5E_DEFAULT: the library's default error stack
    _hdf5_quiet = True


def _full(path: str) -> bool:
    """True if the file system holding ``path`` has (almost) no space left for its user."""
    try:
        st = os.statvfs(os.path.dirname(os.path.abspath(path)))
    except OSError:
        return False
    return st.f_bavail * st.f_frsize < 64 * 1024


def _keep_alive(obj) -> None:
    """Never destroy ``obj`` (one more reference that is never released)."""
    import ctypes

    ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))


class FieldWriter:
    """Time series of u, σ, ε_s, γ and the material law's output fields (μ, β for
    Drucker–Prager) in one XDMF file; use as a context manager.

    The per-point fields are the solver's :meth:`~granular_ms.continuum.triaxial.TriaxialSolver.point_fields`,
    written as cell means (DG0): scalars as scalars, Mandel 6-vectors as 3 × 3 tensors, other
    shapes as vectors. A failure of the HDF5 layer (e.g. a full disk) is raised as a
    :class:`~granular_ms.errors.ComputationError` naming the file.
    """

    def __init__(self, path: str | Path, mesh):
        quiet_hdf5_errors()
        self.mesh = mesh
        self.path = str(path)
        with self._io("create"):
            self.xdmf = dolfinx.io.XDMFFile(mesh.comm, self.path, "w")
            self.xdmf.write_mesh(mesh)
        self.u1 = dolfinx.fem.Function(compat.vector_space(mesh, 1), name="u")
        self.sigma = dolfinx.fem.Function(compat.function_space(mesh, "DG", 0, (3, 3)), name="stress")
        self.fields: dict[str, object] = {}  # made at the first write, from the solver's law

    def _function(self, name: str, shape: tuple):
        """The DG0 function of field ``name`` whose per-point values have shape ``shape``."""
        if name not in self.fields:
            if shape == (6,):  # a Mandel vector: a symmetric tensor
                shape = (3, 3)
            self.fields[name] = dolfinx.fem.Function(compat.function_space(self.mesh, "DG", 0, shape), name=name)
        return self.fields[name]

    def write(self, solver, step: int) -> None:
        self.write_values(self.values(solver), step)

    def values(self, solver) -> dict[str, np.ndarray]:
        """What :meth:`write_values` writes for the solver's current state: this rank's arrays
        of the written functions, in their order (``u``, ``stress``, then the point fields),
        with each point field's value shape as ``shape/<name>``."""
        pts = solver.points
        self.u1.interpolate(solver.u)
        self._set(self.sigma, pts.cell_means(tensors.from_mandel(solver.sigma).reshape(-1, 9)))
        out = {"u": self.u1.x.array.copy(), "stress": self.sigma.x.array.copy()}
        for name, values in solver.point_fields().items():
            values = np.asarray(values, dtype=float)
            shape = values.shape[1:]
            f = self._function(name, shape)
            if shape == (6,):
                values = tensors.from_mandel(values).reshape(-1, 9)
            self._set(f, pts.cell_means(values.reshape(len(values), -1)))
            out[name] = f.x.array.copy()
            out[f"shape/{name}"] = np.array(shape, dtype=np.int64)
        return out

    def write_values(self, values: dict[str, np.ndarray], step: int) -> None:
        """Write the functions of :meth:`values` at time ``step``."""
        self.u1.x.array[:] = values["u"]
        self.sigma.x.array[:] = values["stress"]
        for name, array in values.items():
            if name in ("u", "stress") or name.startswith("shape/"):
                continue
            self._function(name, tuple(int(d) for d in values[f"shape/{name}"])).x.array[:] = array
        t = float(step)
        with self._io("write"):
            self.xdmf.write_function(self.u1, t)
            self.xdmf.write_function(self.sigma, t)
            for f in self.fields.values():
                self.xdmf.write_function(f, t)

    def _set(self, f, cell_values):
        compat.set_quadrature_values(f, cell_values[:, None, :])

    @contextlib.contextmanager
    def _io(self, what: str):
        try:
            yield
        except RuntimeError as exc:  # dolfinx reports HDF5 failures as RuntimeError
            raise ComputationError(f"{self.path}: cannot {what} the XDMF/HDF5 file: {exc}{self._reason()}") from exc

    def _reason(self) -> str:
        # HDF5's message says only that a write failed; the likeliest cause, said plainly
        return " (no space left on device)" if _full(self.path) else ""

    def close(self):
        try:
            self.xdmf.close()
        except RuntimeError as exc:
            # dolfinx closes the file again when the object is destroyed and cannot report a
            # failure there (the process aborts): keep the broken file object alive instead
            _keep_alive(self.xdmf)
            raise ComputationError(f"{self.path}: cannot close the XDMF/HDF5 file: {exc}{self._reason()}") from exc

    def __enter__(self):
        return self

    def __exit__(self, kind, value, tb):
        if kind is None:
            self.close()
            return
        try:  # the error in flight says more than a failure to close after it
            self.close()
        except ComputationError:
            pass
