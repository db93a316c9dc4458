"""Tensor invariants, Mandel packing and the project's sign convention.

Convention (one for the whole code base): **tension positive**, as in Andrade et al. (2011).

- mean stress ``p = tr σ / 3`` (negative in compression),
- deviator stress ``q = sqrt(3/2) |dev σ|`` (≥ 0),
- volumetric strain ``ε_v = tr ε`` (positive = dilation),
- deviatoric strain ``ε_s = sqrt(2/3) |dev ε|`` (≥ 0),
- friction ``μ = -q / p`` (> 0 in compression).

Symmetric tensors are given either as full arrays of shape ``(..., 3, 3)`` or as Mandel
6-vectors of shape ``(..., 6)`` ordered ``(xx, yy, zz, √2 yz, √2 xz, √2 xy)``; with Mandel
packing, Frobenius norms and double contractions are plain dot products. Every function
below accepts both forms (a trailing ``(3, 3)`` means full, a trailing ``6`` means Mandel).
"""

from __future__ import annotations

import numpy as np

SQRT2 = np.sqrt(2.0)

#: Mandel index pairs in storage order.
MANDEL_PAIRS = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))

#: The identity tensor δ as a Mandel vector.
IDENTITY_MANDEL = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])


def to_mandel(t: np.ndarray) -> np.ndarray:
    """Pack the symmetric part of ``t`` (shape ``(..., 3, 3)``) into Mandel vectors ``(..., 6)``."""
    t = np.asarray(t, dtype=float)
    if t.shape[-2:] != (3, 3):
        raise ValueError(f"expected a tensor array of shape (..., 3, 3), found {t.shape}")
    s = 0.5 * (t + np.swapaxes(t, -1, -2))
    return np.stack(
        [s[..., 0, 0], s[..., 1, 1], s[..., 2, 2],
         SQRT2 * s[..., 1, 2], SQRT2 * s[..., 0, 2], SQRT2 * s[..., 0, 1]],
        axis=-1,
    )


def from_mandel(v: np.ndarray) -> np.ndarray:
    """Unpack Mandel vectors ``(..., 6)`` into symmetric tensors ``(..., 3, 3)``."""
    v = np.asarray(v, dtype=float)
    if v.shape[-1] != 6:
        raise ValueError(f"expected Mandel vectors of shape (..., 6), found {v.shape}")
    t = np.empty(v.shape[:-1] + (3, 3))
    t[..., 0, 0], t[..., 1, 1], t[..., 2, 2] = v[..., 0], v[..., 1], v[..., 2]
    t[..., 1, 2] = t[..., 2, 1] = v[..., 3] / SQRT2
    t[..., 0, 2] = t[..., 2, 0] = v[..., 4] / SQRT2
    t[..., 0, 1] = t[..., 1, 0] = v[..., 5] / SQRT2
    return t


def _mandel(t: np.ndarray) -> np.ndarray:
    """Either form in, Mandel out."""
    t = np.asarray(t, dtype=float)
    if t.shape[-2:] == (3, 3):
        return to_mandel(t)
    if t.shape and t.shape[-1] == 6:
        return t
    raise ValueError(f"expected shape (..., 3, 3) or (..., 6), found {t.shape}")


def trace(t: np.ndarray) -> np.ndarray:
    """Trace, shape ``(...)``."""
    m = _mandel(t)
    return m[..., 0] + m[..., 1] + m[..., 2]


def deviator(t: np.ndarray) -> np.ndarray:
    """Deviatoric part, returned in the same form (full or Mandel) as given."""
    t = np.asarray(t, dtype=float)
    tr3 = trace(t)[..., None] / 3.0
    if t.shape[-2:] == (3, 3):
        return t - tr3[..., None] * np.eye(3)
    return t - tr3 * IDENTITY_MANDEL


def norm(t: np.ndarray) -> np.ndarray:
    """Frobenius norm ``sqrt(t : t)`` of a symmetric tensor."""
    m = _mandel(t)
    return np.sqrt(np.einsum("...i,...i->...", m, m))


def mean_stress(sigma: np.ndarray) -> np.ndarray:
    """``p = tr σ / 3`` in Pa; negative in compression."""
    return trace(sigma) / 3.0


def deviator_stress(sigma: np.ndarray) -> np.ndarray:
    """``q = sqrt(3/2) |dev σ|`` in Pa; ≥ 0."""
    return np.sqrt(1.5) * norm(deviator(sigma))


def volumetric_strain(eps: np.ndarray) -> np.ndarray:
    """``ε_v = tr ε``; positive = dilation."""
    return trace(eps)


def deviatoric_strain(eps: np.ndarray) -> np.ndarray:
    """``ε_s = sqrt(2/3) |dev ε|``; ≥ 0. Equals the axial strain magnitude in isochoric triaxial."""
    return np.sqrt(2.0 / 3.0) * norm(deviator(eps))


def friction(sigma: np.ndarray) -> np.ndarray:
    """Mobilised friction ``μ = -q / p`` (dimensionless, > 0 in compression)."""
    return -deviator_stress(sigma) / mean_stress(sigma)


def stress_invariants(sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(p, q)`` of a stress array, Pa."""
    return mean_stress(sigma), deviator_stress(sigma)


def triaxial(axial: float | np.ndarray, radial: float | np.ndarray) -> np.ndarray:
    """Full tensor ``diag(radial, radial, axial)`` (z is the triaxial axis), shape ``(..., 3, 3)``."""
    axial, radial = np.broadcast_arrays(np.asarray(axial, float), np.asarray(radial, float))
    t = np.zeros(axial.shape + (3, 3))
    t[..., 0, 0] = t[..., 1, 1] = radial
    t[..., 2, 2] = axial
    return t


__all__ = [
    "IDENTITY_MANDEL",
    "MANDEL_PAIRS",
    "deviator",
    "deviator_stress",
    "deviatoric_strain",
    "friction",
    "from_mandel",
    "mean_stress",
    "norm",
    "stress_invariants",
    "to_mandel",
    "trace",
    "triaxial",
    "volumetric_strain",
]
