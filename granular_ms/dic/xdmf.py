"""Per-stage strain fields of a DIC analysis as an XDMF file (the only dolfinx part of the DIC
package; dolfinx is imported when a file is written).

The mesh is :func:`granular_ms.continuum.meshes.grid` on the DIC node coordinates (every grid
element, kept or not); cell (DG0) functions ``eps_v``, ``eps_s``, ``beta`` (the increment ending
at each stage), ``gamma`` (accumulated Σ Δε_s), ``in_band`` (1/0) and ``kept`` (1/0), one time
value per stage (t = K). Dropped elements hold NaN. Cells are matched to elements by their
original cell index, so the file is the same on any number of ranks.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

FIELDS = ("eps_v", "eps_s", "beta", "gamma", "in_band", "kept")


def element_numbers(mesh) -> np.ndarray:
    """DIC element number (grid numbering) of each owned cell of a :func:`meshes.grid` mesh."""
    from granular_ms.continuum import compat

    return compat.original_cell_index(mesh)[: compat.num_owned_cells(mesh)]


def write_strain_fields(path: str | Path, a, comm=None) -> Path:
    """Write ``path`` (``.xdmf`` plus its ``.h5``), collectively on ``comm``.

    The pair is written in a temporary directory next to ``path`` and moved into place, so
    that a failure leaves no half-written file under the final name.
    """
    import dolfinx
    from mpi4py import MPI

    from granular_ms.continuum import compat, meshes

    comm = MPI.COMM_WORLD if comm is None else comm
    path = Path(path)
    tmp = comm.bcast(tempfile.mkdtemp(prefix=".xdmf.", dir=path.parent) if comm.rank == 0 else None)
    try:
        tagged = meshes.grid(comm, a.grid.x, a.grid.y, a.grid.z)
        mesh = tagged.mesh
        V = compat.function_space(mesh, "DG", 0)
        owned = compat.num_owned_cells(mesh)
        element = element_numbers(mesh)
        dofs = compat.cell_dofs(V)[:owned, 0]
        functions = {name: dolfinx.fem.Function(V, name=name) for name in FIELDS}
        kept_index = np.full(a.grid.num_elements, -1, dtype=np.int64)
        kept_index[a.elements] = np.arange(len(a.elements))
        local = kept_index[element]
        has = local >= 0

        def put(f, per_element):
            values = np.full(owned, np.nan)
            values[has] = per_element[local[has]]
            f.x.array[dofs] = values
            f.x.scatter_forward()

        with dolfinx.io.XDMFFile(comm, os.path.join(tmp, path.name), "w") as xdmf:
            xdmf.write_mesh(mesh)
            for k in range(1, a.num_stages + 1):
                i = k - 1
                per = {"eps_v": a.eps_v[i], "eps_s": a.eps_s[i], "beta": a.beta[i],
                       "gamma": a.gamma[i], "in_band": a.in_band.astype(float),
                       "kept": np.ones(len(a.elements))}
                for name in FIELDS:
                    put(functions[name], per[name])
                    if name == "kept":
                        functions[name].x.array[dofs[~has]] = 0.0
                        functions[name].x.scatter_forward()
                    xdmf.write_function(functions[name], float(k))
        comm.Barrier()
        if comm.rank == 0:
            for name in os.listdir(tmp):
                os.replace(os.path.join(tmp, name), path.parent / name)
    except BaseException:
        # no collective call here: the other ranks may wait in one this rank has left
        if comm.rank == 0:
            shutil.rmtree(tmp, ignore_errors=True)
        raise
    comm.Barrier()
    if comm.rank == 0:
        shutil.rmtree(tmp, ignore_errors=True)
    return path
