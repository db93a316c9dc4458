"""Average strain of a particle group from its convex hull (Eq. 2.13 of Andrade et al. 2011).

Following Barber et al. (1996) and Wellmann et al. (2007): the convex hull of the particle
centres (Qhull, through :class:`scipy.spatial.ConvexHull`) is triangulated, and::

    ε̄ = sym[(1/V) Σ_triangles ū^n ⊗ ν^n A^n]

with ``ū^n`` the mean displacement of the triangle's three particles, ``ν^n`` its outward unit
normal, ``A^n`` its area and ``V`` the hull volume, all in the reference configuration (small
strain). By the divergence theorem an affine field ``u = H x`` gives ``sym H`` to round-off.
Dimensionless, tension (extension) positive.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from granular_ms.micro.cells import CellError

#: Relative size of the smallest principal extent below which a point set counts as flat.
FLATNESS_TOLERANCE = 1e-9


@dataclasses.dataclass(frozen=True, eq=False)
class Hull:
    """Triangulated convex hull of ``n`` points (reference configuration).

    Attributes:
        name: what the points are (used in error messages), e.g. ``"cell 3 (x+y+z-)"``.
        points: ``(n, 3)`` m, all points given (interior ones included).
        simplices: ``(t, 3)`` rows of ``points`` forming each boundary triangle.
        normals: ``(t, 3)`` outward unit normals.
        areas: ``(t,)`` m², triangle areas.
        volume: m³, enclosed volume.
    """

    name: str
    points: np.ndarray
    simplices: np.ndarray
    normals: np.ndarray
    areas: np.ndarray
    volume: float

    @property
    def vertices(self) -> np.ndarray:
        """Rows of ``points`` on the hull, sorted."""
        return np.unique(self.simplices)

    def strain(self, displacements: np.ndarray) -> np.ndarray:
        """Average strain ``(3, 3)`` for ``displacements`` ``(n, 3)`` m (rows as ``points``)."""
        u = np.asarray(displacements, dtype=float)
        if u.shape != self.points.shape:
            raise ValueError(f"{self.name}: displacements must have shape {self.points.shape}, "
                             f"found {u.shape}")
        u_mean = u[self.simplices].mean(axis=1)
        grad = np.einsum("ti,tj->ij", u_mean, self.normals * self.areas[:, None]) / self.volume
        return 0.5 * (grad + grad.T)


def convex_hull(points: np.ndarray, name: str = "point set") -> Hull:
    """Triangulated hull of ``points`` ``(n, 3)`` with outward normals, areas and volume.

    Raises :class:`~granular_ms.micro.cells.CellError` naming ``name`` when there are fewer
    than 4 points or they are (nearly) coplanar, so that no hull volume exists.
    """
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"{name}: expected points of shape (n, 3), found {points.shape}")
    n = points.shape[0]
    if n < 4:
        raise CellError(f"{name} has {n} particle{'s' if n != 1 else ''}: a convex hull needs "
                        "at least 4 non-coplanar particle centres")
    centred = points - points.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    if sv[0] == 0.0 or sv[-1] <= FLATNESS_TOLERANCE * sv[0]:
        raise CellError(f"{name}: its {n} particle centres are coplanar (or collinear); a convex "
                        "hull needs at least 4 non-coplanar particle centres")
    try:
        qhull = ConvexHull(centred)
    except QhullError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "Qhull failed"
        raise CellError(f"{name}: no convex hull of its {n} particle centres ({first})") from None
    simplices = qhull.simplices.astype(np.int64)
    tri = centred[simplices]
    area_vec = 0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    outward = qhull.equations[:, :3]
    flip = np.einsum("ti,ti->t", area_vec, outward) < 0
    area_vec[flip] *= -1.0
    simplices[flip] = simplices[flip][:, [0, 2, 1]]
    areas = np.linalg.norm(area_vec, axis=1)
    normals = np.where(areas[:, None] > 0, area_vec / np.where(areas > 0, areas, 1.0)[:, None],
                       outward)
    # Volume from the same triangles (divergence theorem), consistent with the strain sum.
    volume = float(np.einsum("ti,ti->", tri.mean(axis=1), area_vec) / 3.0)
    return Hull(name=name, points=points, simplices=simplices, normals=normals, areas=areas,
                volume=volume)
