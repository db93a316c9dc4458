"""Continuum layer: Drucker–Prager return map (pure numpy) and the dolfinx triaxial solver.

Modules that need dolfinx are imported explicitly (``granular_ms.continuum.compat``,
``granular_ms.continuum.meshes``, ...), so that the pure-numpy material law can be used and
tested without FEniCSx.
"""
