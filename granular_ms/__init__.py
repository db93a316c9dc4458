"""granular-ms: multiscale modelling of granular matter.

Grain-scale data (a built-in DEM, LIGGGHTS dumps, 3D-DIC of X-ray CT experiments) give the
plastic internal variables (PIVs), the friction μ and the dilatancy β, of a nonassociative
Drucker–Prager continuum solved with FEniCSx.
Sign convention everywhere: tension positive (see :mod:`granular_ms.tensors`).
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
