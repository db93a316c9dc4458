"""The built-in DEM's periodic cell as a live grain cell of the farm.

:class:`DemGrainCell` wraps a :class:`~granular_ms.dem.periodic.PeriodicCell` in the
:class:`~granular_ms.semiconcurrent.cell.GrainCell` protocol: :meth:`~DemGrainCell.advance`
imposes the deviatoric strain increment (Mandel 6-vector, trace zero) with the mean stress
servo-held at the target (Pa, tension positive, so negative in compression) and relaxes to
quasi-static equilibrium (:func:`~granular_ms.dem.periodic_loading.deviatoric_increment`);
:meth:`~DemGrainCell.accept` commits the state in memory (and writes it to ``checkpoint`` if
given); :meth:`~DemGrainCell.revert` rolls back to it. An increment that does not reach
equilibrium, or a target that is not compressive, answers ``converged=False`` and leaves the
state for the farm to revert. :meth:`DemGrainCell.prepared` builds the cell of an element: a
random packing seeded from the element id, compressed isotropically to the initial mean stress.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from granular_ms import tensors
from granular_ms.dem.params import andrade2011
from granular_ms.dem.periodic import PeriodicCell
from granular_ms.dem.periodic_loading import (CellSettings, compress_isotropically,
                                              deviatoric_increment, random_cell)
from granular_ms.errors import ComputationError
from granular_ms.semiconcurrent.cell import CellAnswer

#: Particles whose increments cost 1 (the farm's cost unit).
COST_PARTICLES = 300


class DemGrainCell:
    """A periodic DEM cell driven by increments (see the module docstring).

    ``cell``: the packing, in the state the first increment starts from (it is committed);
    ``settings``: the loading's rates and equilibrium criteria; ``checkpoint``: a file written
    at every :meth:`accept` (None: in memory only).
    """

    def __init__(self, cell: PeriodicCell, settings: CellSettings = CellSettings(),
                 checkpoint: str | os.PathLike | None = None):
        self.cell = cell
        self.settings = settings
        self.checkpoint = None if checkpoint is None else Path(checkpoint)
        self.cost = cell.n / COST_PARTICLES
        self.accepted_increments = 0
        self._increments = 0
        self.cell.commit()

    @classmethod
    def prepared(cls, element_id: int, mean_stress: float, particles: int = COST_PARTICLES,
                 d50: float = 1e-3, seed: int = 0, settings: CellSettings = CellSettings(),
                 compaction_friction: float = 0.0, checkpoint=None) -> "DemGrainCell":
        """The cell of element ``element_id``: ``particles`` spheres (the triaxial's uniform
        distribution of median diameter ``d50``, m), seeded by ``(seed, element_id)``, with the
        contact law ``andrade2011`` at ``|mean_stress|``, compressed isotropically to
        ``mean_stress`` (Pa, < 0) with friction ``compaction_friction`` (0: dense)."""
        from granular_ms.dem.packing import RadiusDistribution

        if not mean_stress < 0:
            raise ValueError(f"the initial mean stress must be < 0 (compression), found {mean_stress!r}")
        contact = andrade2011(-mean_stress, d50)
        rng_seed = int(np.random.SeedSequence([int(seed), int(element_id)]).generate_state(1)[0])
        cell = random_cell(particles, contact, RadiusDistribution(d50=d50), seed=rng_seed)
        compress_isotropically(cell, mean_stress,
                               dataclasses.replace(settings, compaction_friction=compaction_friction))
        return cls(cell, settings, checkpoint)

    def advance(self, deviatoric_increment_mandel, mean_stress: float) -> CellAnswer:
        e = tensors.from_mandel(np.asarray(deviatoric_increment_mandel, dtype=float))
        e = e - np.trace(e) / 3.0 * np.eye(3)  # drop round-off in the trace
        if not mean_stress < 0:
            return CellAnswer(0.0, 0.0, float(tensors.deviatoric_strain(e)), converged=False,
                              info={"reason": f"target mean stress {mean_stress!r} Pa is not compressive"})
        try:
            r = deviatoric_increment(self.cell, e, float(mean_stress), self.settings)
        except ComputationError as exc:
            return CellAnswer(0.0, 0.0, float(tensors.deviatoric_strain(e)), converged=False,
                              info={"reason": str(exc)})
        self._increments += 1
        info = {k: r[k] for k in ("p", "q", "beta", "inertial_number", "unbalanced", "drive_steps",
                                  "relax_steps", "solid_fraction", "coordination")}
        return CellAnswer(r["mu"], r["d_eps_v"], r["d_eps_s"], converged=True, info=info)

    def accept(self) -> None:
        self.cell.commit()
        self.accepted_increments = self._increments
        if self.checkpoint is not None:
            self.save(self.checkpoint)

    def save(self, path: str | os.PathLike) -> Path:
        """Write the accepted state (the cell as committed, the settings and the count of
        accepted increments) to ``path`` (.npz, atomically); :meth:`load` continues from it bit
        for bit. Call it after :meth:`accept`: it writes the committed state, not the current."""
        current = self.cell.state_dict()
        self.cell.rollback()  # the committed state is the one written
        try:
            return self.cell.save(path, {"accepted_increments": self.accepted_increments,
                                         "settings": dataclasses.asdict(self.settings)})
        finally:
            self.cell.load_state_dict(current)

    @classmethod
    def load(cls, path: str | os.PathLike, checkpoint: str | os.PathLike | None = None) -> "DemGrainCell":
        """The cell saved by :meth:`save` at ``path``, its accepted state committed; it goes on
        bit for bit as the saved cell would have. ``checkpoint``: the file its accepts write."""
        from granular_ms.dem.checkpoint import CheckpointError
        from granular_ms.dem.periodic import load_cell

        cell, info = load_cell(path)
        try:
            settings = CellSettings(**info["settings"])
            accepted = int(info["accepted_increments"])
        except (KeyError, TypeError, ValueError) as exc:
            raise CheckpointError(f"grain cell checkpoint {path}: field 'info' lacks the settings or the "
                                  f"count of accepted increments ({exc})") from None
        out = cls(cell, settings, checkpoint)
        out.accepted_increments = out._increments = accepted
        return out

    def revert(self) -> None:
        self.cell.rollback()
        self._increments = self.accepted_increments


__all__ = ["COST_PARTICLES", "DemGrainCell"]
