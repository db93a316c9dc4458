"""The settings of a continuum run: material, loading and solver options (no FE stack).

These are the dataclasses the ``[material]``, ``[loading]`` and ``[solver]`` tables of a run
configuration fill (:mod:`granular_ms.config`). They check their fields with the keys of
:mod:`granular_ms.config_keys` and import neither dolfinx, UFL, basix nor PETSc, so that a
configuration can be read and validated on a machine without FEniCSx (the continuum solver,
:mod:`granular_ms.continuum.triaxial`, imports them from here).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granular_ms import config_keys
from granular_ms.errors import InputError
from granular_ms.validation import check_fields

#: Platen contacts of the triaxial (the ``[loading] platens`` key).
PLATENS = ("frictionless", "rough")


@dataclass(frozen=True)
class Material:
    """Isotropic elasticity: shear modulus ``G`` (Pa) and Poisson's ratio ``nu``."""

    shear_modulus: float
    poisson: float = 0.3

    def __post_init__(self):
        check_fields(self, config_keys.MATERIAL, "material")

    @property
    def bulk_modulus(self) -> float:
        """K = 2G(1 + ν) / (3(1 − 2ν)), Pa."""
        return 2 * self.shear_modulus * (1 + self.poisson) / (3 * (1 - 2 * self.poisson))


@dataclass(frozen=True)
class Loading:
    """Triaxial loading. Magnitudes are positive: ``confining`` σ_c in Pa, ``axial_strain`` ε_a.

    The ``steps`` load steps are equal unless ``schedule`` gives the axial strain (magnitude) at
    the end of each step: ``steps`` increasing values ending at ``axial_strain`` (e.g. to land on
    the recorded stages of an experiment).
    """

    confining: float
    axial_strain: float
    steps: int
    platens: str = "frictionless"
    schedule: tuple | None = None

    def __post_init__(self):
        check_fields(self, config_keys.LOADING, "loading")
        if self.schedule is not None:
            sched = tuple(float(v) for v in self.schedule)
            object.__setattr__(self, "schedule", sched)
            if len(sched) != self.steps or not np.isclose(sched[-1], self.axial_strain, rtol=1e-12, atol=0.0):
                raise InputError(f"[loading] schedule must hold {self.steps} increasing axial strains > 0 "
                                 f"ending at axial_strain = {self.axial_strain!r}, found {list(sched)}")

    def axial_strains(self) -> np.ndarray:
        """Axial strain magnitude at the start and the end of every step ``(steps + 1,)``."""
        if self.schedule is not None:
            return np.concatenate([[0.0], self.schedule])
        return self.axial_strain * np.arange(self.steps + 1) / self.steps


@dataclass(frozen=True)
class SolverOptions:
    """Newton and linear-solver settings (the ``[solver]`` table)."""

    linear: str = "mumps"
    tangent: str = "consistent"
    rtol: float = 1e-9
    max_iterations: int = 25
    max_cuts: int = 6
    displacement_degree: int | None = None  # default: 1 on hexahedra, 2 on tetrahedra

    def __post_init__(self):
        check_fields(self, config_keys.SOLVER, "solver")


__all__ = ["PLATENS", "Loading", "Material", "SolverOptions"]
