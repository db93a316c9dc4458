"""The grain cells of the two engines, made the same way for every element.

:func:`cell_maker` returns the ``make_cell(element_id, mean_stress, comm=None)`` of a
:class:`~granular_ms.semiconcurrent.farm.Farm`: a periodic packing of ``particles`` spheres
(the triaxial's uniform distribution of median diameter ``d50``, d_max/d_min = 2), seeded by
``(seed, element_id)`` so that a cell does not depend on the rank that runs it, compacted
isotropically to the element's first mean stress with the particle friction lowered to
``compaction_friction`` (0: the densest packing, as the DEM triaxial's consolidation), and
driven at the inertial number ``inertial_number``. The contact law is ``andrade2011`` at the
magnitude of that first mean stress: in a triaxial, whose elements start at the confining
pressure, the stiffness of the DEM triaxial's grains.
"""

from __future__ import annotations

import dataclasses

import numpy as np

ENGINES = ("builtin", "lammps")
#: The strain measures a cell can answer in: its own (logarithmic) or a small-strain
#: continuum's (:class:`~granular_ms.semiconcurrent.measure.SmallStrainCell`).
STRAIN_MEASURES = ("log", "small")


def cell_seed(seed: int, element_id: int) -> int:
    """The packing seed of an element's cell: one per ``(seed, element id)``."""
    return int(np.random.SeedSequence([int(seed), int(element_id)]).generate_state(1)[0])


def cell_maker(engine: str = "builtin", particles: int = 300, d50: float = 1e-3, seed: int = 0,
               inertial_number: float = 1e-3, compaction_friction: float = 0.0,
               strain_measure: str = "log", beta_window: int = 1, pair_damping: str = "reference"):
    """``make_cell(element_id, mean_stress)`` of the engine (see the module docstring); with
    ``strain_measure = "small"`` the cell is driven and answers in the strain measure of a
    small-strain continuum (:class:`~granular_ms.semiconcurrent.measure.SmallStrainCell`); with
    ``beta_window`` > 1 it answers β over its last ``beta_window`` increments
    (:class:`~granular_ms.semiconcurrent.measure.WindowedCell`). ``pair_damping``: the LAMMPS
    cell's dashpots (:class:`~granular_ms.semiconcurrent.lammps_cell.LammpsCellSettings`)."""
    if engine not in ENGINES:
        raise ValueError(f"grain cell engine {engine!r}; expected one of {ENGINES}")
    if strain_measure not in STRAIN_MEASURES:
        raise ValueError(f"strain measure {strain_measure!r}; expected one of {STRAIN_MEASURES}")

    def make_builtin(element_id: int, mean_stress: float, comm=None):  # one rank per built-in cell
        from granular_ms.dem.periodic_loading import CellSettings
        from granular_ms.semiconcurrent.dem_cell import DemGrainCell

        settings = dataclasses.replace(CellSettings(), inertial_number=float(inertial_number))
        return DemGrainCell.prepared(element_id, mean_stress, particles=int(particles), d50=float(d50),
                                     seed=int(seed), settings=settings,
                                     compaction_friction=float(compaction_friction))

    def make_lammps(element_id: int, mean_stress: float, comm=None):
        from granular_ms.semiconcurrent.lammps_cell import LammpsCell, LammpsCellSettings

        settings = LammpsCellSettings(n_particles=int(particles), mean_stress=mean_stress, d50=float(d50),
                                      generation_friction=float(compaction_friction),
                                      inertial_number=float(inertial_number), pair_damping=pair_damping)
        return LammpsCell(settings, seed=cell_seed(seed, element_id), comm=comm)

    make = make_builtin if engine == "builtin" else make_lammps
    if strain_measure == "log" and int(beta_window) == 1:
        return make

    def make_wrapped(element_id: int, mean_stress: float, comm=None):
        return _wrapped(make(element_id, mean_stress, comm=comm), strain_measure, int(beta_window))

    return make_wrapped


def cell_loader(engine: str = "builtin", strain_measure: str = "log", beta_window: int = 1):
    """``load_cell(path, comm=None)``: the cell a :func:`cell_maker` of the same engine, strain
    measure and β window made, read back from the file its ``save`` wrote (the live provider's
    per-step checkpoints)."""
    if engine not in ENGINES:
        raise ValueError(f"grain cell engine {engine!r}; expected one of {ENGINES}")

    def load(path, comm=None):
        if engine == "lammps":
            from granular_ms.semiconcurrent.lammps_cell import LammpsCell

            cell = LammpsCell.load(path, comm=comm)
        else:
            from granular_ms.semiconcurrent.dem_cell import DemGrainCell

            cell = DemGrainCell.load(path)
        return _wrapped(cell, strain_measure, int(beta_window), path)

    return load


def _wrapped(cell, strain_measure: str, beta_window: int, saved=None):
    """``cell`` in the strain measure and β window asked for; ``saved``: the file the wrapped
    cell was saved to, whose wrappers' states are read back too."""
    from granular_ms.semiconcurrent.measure import SmallStrainCell, WindowedCell

    if strain_measure == "small":
        cell = SmallStrainCell(cell) if saved is None else SmallStrainCell.load(cell, saved)
    if beta_window > 1:
        cell = WindowedCell(cell, beta_window) if saved is None else WindowedCell.load(cell, saved)
    return cell


__all__ = ["ENGINES", "STRAIN_MEASURES", "cell_loader", "cell_maker", "cell_seed"]
