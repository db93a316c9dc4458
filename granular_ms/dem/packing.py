"""Polydisperse sphere samples: radius distributions and a loose, overlap-free initial cloud.

The initial cloud puts the spheres on a jittered simple-cubic lattice (spacing a bit above the
largest diameter) inside a box of six walls; isotropic consolidation by servo-controlled walls
(:mod:`granular_ms.dem.triaxial`) then makes the dense packing. Sites are filled in lattice
order, so particles that are close in space are close in memory too.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

#: Number of spheres of the paper's DEM sample.
PAPER_N_PARTICLES = 1800


@dataclass(frozen=True)
class RadiusDistribution:
    """Distribution of sphere diameters (m).

    ``kind``:

    - ``"uniform"``: diameters uniform in ``[d50 (1 - spread), d50 (1 + spread)]``
      (default ``spread = 1/3``, i.e. ``d_max / d_min = 2``);
    - ``"lognormal"``: ``ln d`` normal with median ``d50`` and standard deviation ``spread``,
      truncated to ``[d50 / 2, 2 d50]``;
    - ``"mono"``: all diameters ``d50``.
    """

    kind: str = "uniform"
    d50: float = 1.0e-3
    spread: float = 1.0 / 3.0

    KINDS = ("uniform", "lognormal", "mono")

    def __post_init__(self):
        if self.kind not in self.KINDS:
            raise ValueError(f"unknown radius distribution {self.kind!r}; known: {list(self.KINDS)}")
        if not self.d50 > 0:
            raise ValueError(f"RadiusDistribution.d50 must be > 0, found {self.d50}")
        if self.kind == "uniform" and not 0 <= self.spread < 1:
            raise ValueError(f"uniform spread must be in [0, 1), found {self.spread}")
        if self.kind == "lognormal" and not self.spread >= 0:
            raise ValueError(f"lognormal spread must be >= 0, found {self.spread}")

    def sample_diameters(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` diameters (m), shape ``(n,)``."""
        if self.kind == "mono":
            return np.full(n, self.d50)
        if self.kind == "uniform":
            return self.d50 * rng.uniform(1.0 - self.spread, 1.0 + self.spread, n)
        d = self.d50 * np.exp(self.spread * rng.standard_normal(n))
        return np.clip(d, 0.5 * self.d50, 2.0 * self.d50)

    @property
    def d_max(self) -> float:
        if self.kind == "mono":
            return self.d50
        if self.kind == "uniform":
            return self.d50 * (1.0 + self.spread)
        return 2.0 * self.d50

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass
class Packing:
    """Sphere centres ``positions`` (n, 3) m, ``radii`` (n,) m, wall box ``box`` (6,)
    = xmin, xmax, ymin, ymax, zmin, zmax (m)."""

    positions: np.ndarray
    radii: np.ndarray
    box: np.ndarray

    @property
    def n(self) -> int:
        return self.radii.shape[0]

    def solid_fraction(self) -> float:
        vol = np.prod(self.box[1::2] - self.box[0::2])
        return float(np.sum(4.0 / 3.0 * np.pi * self.radii**3) / vol)


def loose_packing(n: int = PAPER_N_PARTICLES, distribution: RadiusDistribution | None = None,
                  seed: int = 0, aspect: float = 1.0, gap: float = 0.1) -> Packing:
    """Overlap-free cloud of ``n`` spheres on a jittered lattice in a box of height/width ``aspect``.

    ``gap`` is the lattice spacing in excess of the largest diameter (fraction of it); each
    sphere is displaced at random within the free room of its site. Deterministic for a seed.
    """
    if n < 1:
        raise ValueError(f"need at least one particle, found n={n}")
    if not aspect > 0:
        raise ValueError(f"aspect must be > 0, found {aspect}")
    dist = distribution or RadiusDistribution()
    rng = np.random.default_rng(seed)
    d = dist.sample_diameters(n, rng)
    spacing = d.max() * (1.0 + gap)
    # lattice of nx * nx * nz sites, nz / nx ~ aspect, at least n sites
    nx = max(1, int(round((n / aspect) ** (1.0 / 3.0))))
    nz = int(math.ceil(n / (nx * nx)))
    ix, iy, iz = np.meshgrid(np.arange(nx), np.arange(nx), np.arange(nz), indexing="ij")
    sites = np.stack([ix.ravel(), iy.ravel(), iz.ravel()], axis=1)[:n]
    room = 0.5 * (spacing - d)[:, None]
    jitter = rng.uniform(-1.0, 1.0, (n, 3)) * room
    positions = (sites + 0.5) * spacing + jitter
    box = np.array([0.0, nx * spacing, 0.0, nx * spacing, 0.0, nz * spacing])
    return Packing(positions=positions, radii=0.5 * d, box=box)


__all__ = ["PAPER_N_PARTICLES", "Packing", "RadiusDistribution", "loose_packing"]
