"""Quadrature-point plumbing: the one class that moves arrays between numpy and dolfinx.

The material law works on flat arrays of all quadrature points of this rank's owned cells,
``(N, ...)`` with ``N = num_owned_cells × points_per_cell``, cell by cell. This module evaluates
the strain of a displacement field at those points, and writes stresses and tangents into
quadrature functions that the residual and Jacobian forms read. The tangent function holds as
many scalars per point as the law declares (:attr:`~granular_ms.continuum.law.MaterialLaw.tangent_size`).
"""

from __future__ import annotations

import numpy as np
import ufl
from mpi4py import MPI

import dolfinx
from granular_ms.continuum import compat

SQRT2 = np.sqrt(2.0)


def mandel_strain(u):
    """UFL Mandel 6-vector of the small strain sym ∇u."""
    e = ufl.sym(ufl.grad(u))
    return ufl.as_vector([e[0, 0], e[1, 1], e[2, 2], SQRT2 * e[1, 2], SQRT2 * e[0, 2], SQRT2 * e[0, 1]])


class MaterialPoints:
    """Quadrature data of one mesh: coordinates, volumes, strain evaluation, stress and tangent.

    Attributes:
        n: number of points on this rank.
        points: physical coordinates ``(n, 3)``, m.
        cell_centres: centre of each point's cell ``(n, 3)``, m.
        volumes: integration weights ``w |det J|`` ``(n,)``, m³ (they sum to the rank's volume).
        stress: quadrature function holding σ (Mandel, Pa) that the residual form reads.
        tangent: quadrature function holding ``tangent_size`` scalars per point that the
            Jacobian reads (the layout is the law's).
    """

    def __init__(self, mesh, degree: int, tangent_size: int):
        self.mesh = mesh
        self.degree = degree
        self.dx = compat.quadrature_measure(mesh, degree)
        self.cells = np.arange(compat.num_owned_cells(mesh), dtype=np.int32)
        ref_points, weights = compat.quadrature_points(mesh, degree)
        self.points_per_cell = len(weights)
        self._ref_points = ref_points

        # shapes spelled out: a rank may own no cell at all (a mesh of fewer cells than ranks)
        nc, nq = len(self.cells), self.points_per_cell
        x = ufl.SpatialCoordinate(mesh)
        self.points = self._evaluate_once(x).reshape(nc * nq, 3)
        detj = self._evaluate_once(abs(ufl.JacobianDeterminant(mesh))).reshape(nc, nq)
        self.volumes = (detj * weights).reshape(-1)
        vol_cell = detj @ weights
        centres = (np.einsum("cq,cqk->ck", detj * weights, self.points.reshape(nc, nq, 3))
                   / vol_cell[:, None])
        self.cell_centres = np.repeat(centres, self.points_per_cell, axis=0)
        self.n = len(self.volumes)

        self.stress = dolfinx.fem.Function(compat.quadrature_space(mesh, degree, (6,)), name="stress")
        self.tangent = dolfinx.fem.Function(compat.quadrature_space(mesh, degree, (int(tangent_size),)), name="tangent")
        self.tangent_size = int(tangent_size)
        self._strain_exprs: dict[int, object] = {}
        self._writers = {id(f): _PointWriter(f, self.cells) for f in (self.stress, self.tangent)}

    def _evaluate_once(self, ufl_expr) -> np.ndarray:
        return compat.evaluate(compat.expression(ufl_expr, self._ref_points), self.mesh, self.cells)

    def strain(self, u) -> np.ndarray:
        """Mandel strain of ``u`` at every point, ``(n, 6)``. The compiled expression is cached."""
        key = id(u)
        if key not in self._strain_exprs:
            self._strain_exprs[key] = compat.expression(mandel_strain(u), self._ref_points)
        return compat.evaluate(self._strain_exprs[key], self.mesh, self.cells).reshape(self.n, 6)

    def set_stress(self, sigma: np.ndarray) -> None:
        """Write σ ``(n, 6)`` into the stress function."""
        self._writers[id(self.stress)].write(sigma)

    def set_tangent(self, tangent: np.ndarray) -> None:
        """Write a tangent ``(n, tangent_size)`` (or ``(n, *tangent_shape)``) into the tangent function."""
        self._writers[id(self.tangent)].write(tangent)

    def average(self, values: np.ndarray) -> np.ndarray:
        """Volume average over the whole mesh (all ranks) of per-point ``values`` ``(n, ...)``."""
        comm = self.mesh.comm
        local = np.ascontiguousarray(np.tensordot(self.volumes, values, axes=(0, 0)), dtype=float)
        total = np.empty_like(local)
        comm.Allreduce(local, total, op=MPI.SUM)
        return total / comm.allreduce(float(self.volumes.sum()), op=MPI.SUM)

    def cell_means(self, values: np.ndarray) -> np.ndarray:
        """Volume-weighted mean per owned cell of per-point ``values`` ``(n, k)`` → ``(cells, k)``."""
        v = values.reshape(len(self.cells), self.points_per_cell, -1)
        w = self.volumes.reshape(len(self.cells), self.points_per_cell)
        return np.einsum("cq,cqk->ck", w, v) / w.sum(axis=1)[:, None]

    def bounds(self) -> np.ndarray:
        """Global bounding box of the mesh ``[[xmin, ymin, zmin], [xmax, ymax, zmax]]``, m."""
        x = self.mesh.geometry.x
        comm = self.mesh.comm
        # buffer reductions: the pickle-based allreduce cannot take MIN/MAX of arrays
        lo_local = np.ascontiguousarray(x[:, :3].min(axis=0) if len(x) else np.full(3, np.inf))
        hi_local = np.ascontiguousarray(x[:, :3].max(axis=0) if len(x) else np.full(3, -np.inf))
        lo, hi = np.empty(3), np.empty(3)
        comm.Allreduce(lo_local, lo, op=MPI.MIN)
        comm.Allreduce(hi_local, hi, op=MPI.MAX)
        return np.array([lo, hi])


class _PointWriter:
    """Writes per-point rows ``(n, bs)`` of the owned cells into a quadrature function.

    The positions in the function's array are worked out once. Where they are the array's
    first ``n × bs`` entries in order (the usual numbering of a quadrature space), a write is
    one contiguous copy; otherwise it is a scatter through the stored indices. Ghost values
    are then filled by a forward scatter, as :func:`compat.set_quadrature_values` does.
    """

    def __init__(self, f, cells: np.ndarray):
        V = f.function_space
        self.f = f
        self.bs = V.dofmap.index_map_bs
        dofs = compat.cell_dofs(V)[cells]  # (num_cells, num_points)
        index = ((self.bs * dofs)[..., None] + np.arange(self.bs)).reshape(-1)
        self.size = index.size
        self.index = None if np.array_equal(index, np.arange(index.size)) else index

    def write(self, values: np.ndarray) -> None:
        values = np.asarray(values, dtype=float).reshape(-1)
        if values.size != self.size:
            raise ValueError(f"{self.f.name}: {values.size} values for {self.size} entries "
                             f"({self.bs} per quadrature point)")
        if self.index is None:
            self.f.x.array[: self.size] = values
        else:
            self.f.x.array[self.index] = values
        self.f.x.scatter_forward()
