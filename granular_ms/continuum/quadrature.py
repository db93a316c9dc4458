"""Quadrature-point plumbing: the one class that moves arrays between numpy and dolfinx.

The material law works on flat arrays of all quadrature points of this rank's owned cells,
``(N, ...)`` with ``N = num_owned_cells × points_per_cell``, cell by cell. This module evaluates
the strain of a displacement field at those points, and writes stresses and tangents into
quadrature functions that the residual and Jacobian forms read.
"""

from __future__ import annotations

import numpy as np
import ufl
from mpi4py import MPI

import dolfinx
from granular_ms.continuum import compat

SQRT2 = np.sqrt(2.0)

#: Number of scalars of the compact tangent: a, b, c_nd, c_dn, d and the direction n (6).
TANGENT_SIZE = 11


def mandel_strain(u):
    """UFL Mandel 6-vector of the small strain sym ∇u."""
    e = ufl.sym(ufl.grad(u))
    return ufl.as_vector([e[0, 0], e[1, 1], e[2, 2], SQRT2 * e[1, 2], SQRT2 * e[0, 2], SQRT2 * e[0, 1]])


def compact_tangent_action(T, e):
    """UFL ``D e`` for the compact tangent ``T`` = (a, b, c_nd, c_dn, d, n0..n5) and Mandel ``e``.

    ``D = a I_dev + b n⊗n + c_nd n⊗δ + c_dn δ⊗n + d δ⊗δ``, with ``D_ij = ∂σ_i/∂ε_j``.
    """
    delta = ufl.as_vector([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    n = ufl.as_vector([T[5 + i] for i in range(6)])
    tr = e[0] + e[1] + e[2]
    ne = ufl.dot(n, e)
    return T[0] * (e - tr / 3.0 * delta) + (T[1] * ne + T[2] * tr) * n + (T[3] * ne + T[4] * tr) * delta


class MaterialPoints:
    """Quadrature data of one mesh: coordinates, volumes, strain evaluation, stress and tangent.

    Attributes:
        n: number of points on this rank.
        points: physical coordinates ``(n, 3)``, m.
        cell_centres: centre of each point's cell ``(n, 3)``, m.
        volumes: integration weights ``w |det J|`` ``(n,)``, m³ (they sum to the rank's volume).
        stress: quadrature function holding σ (Mandel, Pa) that the residual form reads.
        tangent: quadrature function holding the compact tangent that the Jacobian reads.
    """

    def __init__(self, mesh, degree: int):
        self.mesh = mesh
        self.degree = degree
        self.dx = compat.quadrature_measure(mesh, degree)
        self.cells = np.arange(compat.num_owned_cells(mesh), dtype=np.int32)
        ref_points, weights = compat.quadrature_points(mesh, degree)
        self.points_per_cell = len(weights)
        self._ref_points = ref_points

        x = ufl.SpatialCoordinate(mesh)
        self.points = self._evaluate_once(x).reshape(-1, 3)
        detj = self._evaluate_once(abs(ufl.JacobianDeterminant(mesh))).reshape(len(self.cells), -1)
        self.volumes = (detj * weights).reshape(-1)
        vol_cell = detj @ weights
        centres = np.einsum("cq,cqk->ck", detj * weights, self.points.reshape(len(self.cells), -1, 3)) / vol_cell[:, None]
        self.cell_centres = np.repeat(centres, self.points_per_cell, axis=0)
        self.n = len(self.volumes)

        self.stress = dolfinx.fem.Function(compat.quadrature_space(mesh, degree, (6,)), name="stress")
        self.tangent = dolfinx.fem.Function(compat.quadrature_space(mesh, degree, (TANGENT_SIZE,)), name="tangent")
        self._strain_exprs: dict[int, object] = {}

    def _evaluate_once(self, ufl_expr) -> np.ndarray:
        return compat.evaluate(compat.expression(ufl_expr, self._ref_points), self.mesh, self.cells)

    def strain(self, u) -> np.ndarray:
        """Mandel strain of ``u`` at every point, ``(n, 6)``. The compiled expression is cached."""
        key = id(u)
        if key not in self._strain_exprs:
            self._strain_exprs[key] = compat.expression(mandel_strain(u), self._ref_points)
        return compat.evaluate(self._strain_exprs[key], self.mesh, self.cells).reshape(-1, 6)

    def set_stress(self, sigma: np.ndarray) -> None:
        compat.set_quadrature_values(self.stress, sigma.reshape(len(self.cells), -1, 6), self.cells)

    def set_tangent(self, t) -> None:
        """Write a :class:`~granular_ms.continuum.drucker_prager.CompactTangent`."""
        packed = np.column_stack([t.a, t.b, t.c_nd, t.c_dn, t.d, t.n])
        compat.set_quadrature_values(self.tangent, packed.reshape(len(self.cells), -1, TANGENT_SIZE), self.cells)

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
