"""Continuum layer: the material-law seam and the Drucker–Prager law (pure numpy), and the
dolfinx triaxial solver.

Modules that need dolfinx are imported explicitly (``granular_ms.continuum.compat``,
``granular_ms.continuum.meshes``, ...), so that the pure-numpy laws (``law``,
``drucker_prager``) can be used and tested without FEniCSx.
"""
