"""Element strains of trilinear bricks from node displacements (Eq. 3.1 of the paper).

Each DIC element is an 8-node trilinear hexahedron whose nodes are DIC measurement points
(the centroids of the correlation windows). Its strain is the small-strain tensor
ε = sym ∇u of the trilinear interpolation of the node displacements, evaluated with the
B-matrix at the 2×2×2 Gauss points and averaged over the element:

    ε_e = Σ_g w_g |J_g| B(ξ_g) d_e / Σ_g w_g |J_g|,

the volume average of ε over the element (on an undistorted brick, a parallelepiped, all
|J_g| are equal and this is the plain mean of the 8 Gauss-point strains; it then also equals
the strain at the element centre, the value spam computes). Coordinates are those of the
reference configuration of the increment; tension positive.

Node order in an element: tensor-product (x fastest, then y, then z), reference coordinates
ξ ∈ [−1, 1]³ with node (di, dj, dk) at (2di − 1, 2dj − 1, 2dk − 1).
"""

from __future__ import annotations

import numpy as np

from granular_ms import tensors
from granular_ms.dic.errors import DicError

#: Reference coordinates of the 8 nodes ``(8, 3)``.
NODES_REF = np.array([(2 * di - 1, 2 * dj - 1, 2 * dk - 1)
                      for dk in (0, 1) for dj in (0, 1) for di in (0, 1)], dtype=float)
#: The 2×2×2 Gauss points ``(8, 3)`` (±1/√3) and their weights ``(8,)`` (all 1).
GAUSS_POINTS = NODES_REF / np.sqrt(3.0)
GAUSS_WEIGHTS = np.ones(8)
#: Elements per block in the vectorised loops (bounds the memory of large grids).
BLOCK = 20000


def shape_functions(xi: np.ndarray) -> np.ndarray:
    """N_a(ξ) at reference points ``(p, 3)`` → ``(p, 8)``."""
    xi = np.atleast_2d(xi)
    return np.prod(1.0 + xi[:, None, :] * NODES_REF[None, :, :], axis=2) / 8.0


def shape_derivatives(xi: np.ndarray) -> np.ndarray:
    """∂N_a/∂ξ_j at reference points ``(p, 3)`` → ``(p, 8, 3)``."""
    xi = np.atleast_2d(xi)
    f = 1.0 + xi[:, None, :] * NODES_REF[None, :, :]  # (p, 8, 3)
    d = np.empty_like(f)
    for j in range(3):
        others = [m for m in range(3) if m != j]
        d[:, :, j] = NODES_REF[None, :, j] * f[:, :, others[0]] * f[:, :, others[1]] / 8.0
    return d


def _gradients(coords: np.ndarray, xi: np.ndarray):
    """∂N_a/∂x_i ``(e, p, 8, 3)`` and |J| ``(e, p)`` of elements ``(e, 8, 3)`` at ``xi``."""
    dn = shape_derivatives(xi)  # (p, 8, 3)
    jac = np.einsum("eai,paj->epij", coords, dn)  # ∂x_i/∂ξ_j
    det = np.linalg.det(jac)
    if np.any(det <= 0):
        e = int(np.argwhere(det <= 0)[0, 0])
        raise DicError(f"element {e} of the block has a non-positive Jacobian (nodes out of "
                       "order or collapsed)")
    inv = np.linalg.inv(jac)  # ∂ξ_j/∂x_i = inv[j, i]
    return np.einsum("paj,epji->epai", dn, inv), det


def b_matrices(coords: np.ndarray, xi: np.ndarray = GAUSS_POINTS) -> np.ndarray:
    """Strain–displacement matrices in Mandel rows, ``(e, p, 6, 24)``.

    Columns act on ``d = (u_1x, u_1y, u_1z, u_2x, ...)``; rows give ε in Mandel order
    (xx, yy, zz, √2 yz, √2 xz, √2 xy), so that ``B @ d`` is the Mandel strain.
    """
    coords = np.asarray(coords, float).reshape(-1, 8, 3)
    g, _ = _gradients(coords, xi)
    e, p = g.shape[:2]
    b = np.zeros((e, p, 6, 8, 3))
    s = 1.0 / np.sqrt(2.0)
    for i in range(3):
        b[:, :, i, :, i] = g[:, :, :, i]
    for row, (i, j) in enumerate(tensors.MANDEL_PAIRS[3:], start=3):
        b[:, :, row, :, i] = s * g[:, :, :, j]
        b[:, :, row, :, j] = s * g[:, :, :, i]
    return b.reshape(e, p, 6, 24)


def point_strains(coords: np.ndarray, disp: np.ndarray, xi: np.ndarray = GAUSS_POINTS):
    """Strain tensors ``(e, p, 3, 3)`` at reference points ``xi`` and the weights |J| ``(e, p)``."""
    coords = np.asarray(coords, float).reshape(-1, 8, 3)
    disp = np.asarray(disp, float).reshape(-1, 8, 3)
    g, det = _gradients(coords, xi)
    grad = np.einsum("eai,epaj->epij", disp, g)  # ∂u_i/∂x_j
    return 0.5 * (grad + np.swapaxes(grad, -1, -2)), det


def element_strains(coords: np.ndarray, disp: np.ndarray) -> np.ndarray:
    """Eq. 3.1: volume-averaged strain of the 2×2×2 Gauss-point strains, ``(e, 3, 3)``.

    Args:
        coords: node coordinates ``(e, 8, 3)``, m (reference configuration).
        disp: node displacements ``(e, 8, 3)``, m.
    """
    coords = np.asarray(coords, float).reshape(-1, 8, 3)
    disp = np.asarray(disp, float).reshape(-1, 8, 3)
    out = np.empty((coords.shape[0], 3, 3))
    for start in range(0, coords.shape[0], BLOCK):
        sl = slice(start, start + BLOCK)
        eps, det = point_strains(coords[sl], disp[sl])
        w = det * GAUSS_WEIGHTS[None, :]
        out[sl] = np.einsum("ep,epij->eij", w, eps) / w.sum(axis=1)[:, None, None]
    return out


def centre_strains(coords: np.ndarray, disp: np.ndarray) -> np.ndarray:
    """Strain at the element centre ξ = 0, ``(e, 3, 3)`` (the single-point value)."""
    eps, _ = point_strains(coords, disp, np.zeros((1, 3)))
    return eps[:, 0]


def increment_invariants(d_eps: np.ndarray, min_shear: float = 1e-9):
    """``(Δε_v, Δε_s, β)`` of strain increments ``(..., 3, 3)``.

    Δε_v = tr Δε (positive = dilation), Δε_s = √(2/3)|dev Δε|, β = Δε_v/Δε_s (2.15), NaN where
    Δε_s < ``min_shear`` (no shearing, β undefined).
    """
    ev = tensors.volumetric_strain(d_eps)
    es = tensors.deviatoric_strain(d_eps)
    with np.errstate(divide="ignore", invalid="ignore"):
        beta = np.where(es >= min_shear, ev / np.where(es > 0, es, 1.0), np.nan)
    return ev, es, beta
