"""Average stress and strain of unit cells and of the whole sample, stage by stage.

An :class:`Averager` is configured once with the reference snapshot and the unit cells (the
convex hulls of each cell, and of the whole sample, are built there in the reference
configuration) and then evaluated on any snapshot of the same particles::

    avg = Averager(reference, octants(reference))
    stress = avg.stress(snap)        # Averages: .cells (k, 3, 3), .whole (3, 3), Pa
    strain = avg.strain(snap)        # strain since the reference stage
    d_eps = avg.increment(a, b)      # strain increment from stage a to stage b

Displacements are taken relative to the reference stage (``u − u_ref``), so any recorded
stage can be the reference. Tension positive.
"""

from __future__ import annotations

import logging
from typing import NamedTuple

import numpy as np

from granular_ms.micro.cells import UnitCells
from granular_ms.micro.snapshot import Snapshot, SnapshotError
from granular_ms.micro.strain import Hull, convex_hull
from granular_ms.micro.stress import average_stress, cell_stresses

log = logging.getLogger(__name__)

#: Name used for the whole-sample region in messages and results.
WHOLE_SAMPLE = "the whole sample"


class Averages(NamedTuple):
    """One averaged tensor per cell, ``cells`` ``(k, 3, 3)``, and for the whole sample, ``(3, 3)``."""

    cells: np.ndarray
    whole: np.ndarray


class Averager:
    """Cell and whole-sample averages relative to a reference snapshot.

    Args:
        reference: the snapshot at which cell membership and hull geometry are fixed.
        cells: unit cells built on ``reference``.

    Raises :class:`~granular_ms.micro.cells.CellError` naming the cell when a cell has fewer
    than 4 non-coplanar particle centres.
    """

    def __init__(self, reference: Snapshot, cells: UnitCells) -> None:
        if cells.reference_stage != reference.stage:
            raise ValueError(f"cells were built at stage {cells.reference_stage}, the reference "
                             f"snapshot is stage {reference.stage}")
        self.reference = reference
        self.cells = cells
        self._rows = [reference.rows_of(cells.members(k), "cell member") for k in range(len(cells))]
        self.hulls: list[Hull] = [convex_hull(reference.positions[rows], cells.describe(k))
                                  for k, rows in enumerate(self._rows)]
        self.whole_hull: Hull = convex_hull(reference.positions, WHOLE_SAMPLE)
        log.debug("hulls built: %s; whole sample %.6g m3",
                  ", ".join(f"{h.name} {h.volume:.4g} m3" for h in self.hulls),
                  self.whole_hull.volume)

    # -- stress ---------------------------------------------------------------------------
    def stress(self, snap: Snapshot) -> Averages:
        """Average stress of every cell and of the whole sample at ``snap``, Pa."""
        return Averages(cell_stresses(snap, self.cells), average_stress(snap))

    # -- strain ---------------------------------------------------------------------------
    def _displacements(self, snap: Snapshot) -> np.ndarray:
        """Displacement since the reference stage of every reference particle, ``(n, 3)`` m."""
        rows = snap.rows_of(self.reference.ids, "reference particle")
        u = snap.displacements[rows] - self.reference.displacements
        self._check_consistent(snap, rows, u)
        return u

    def _check_consistent(self, snap: Snapshot, rows: np.ndarray, u: np.ndarray) -> None:
        """Warn when positions and displacements disagree (on non-periodic axes)."""
        fixed = ~(snap.periodic | self.reference.periodic)
        if not np.any(fixed):
            return
        drift = (snap.positions[rows] - self.reference.positions - u)[:, fixed]
        worst = float(np.max(np.abs(drift))) if drift.size else 0.0
        scale = float(np.max(self.reference.lengths))
        if worst > 1e-6 * scale:
            log.warning("%s: positions minus displacements differ from the reference stage %d "
                        "by up to %.3g m; displacements should be measured from the reference",
                        snap.where, self.reference.stage, worst)

    def _evaluate(self, u: np.ndarray, hulls: list[Hull], whole: Hull) -> Averages:
        cells = np.array([h.strain(u[rows]) for h, rows in zip(hulls, self._rows)])
        return Averages(cells.reshape(-1, 3, 3), whole.strain(u))

    def strain(self, snap: Snapshot) -> Averages:
        """Average strain since the reference stage, in the reference configuration."""
        return self._evaluate(self._displacements(snap), self.hulls, self.whole_hull)

    def increment(self, a: Snapshot, b: Snapshot, *, updated: bool = False) -> Averages:
        """Strain increment from stage ``a`` to stage ``b``.

        With ``updated=False`` (the default, small strain) the hulls are those of the reference
        configuration, so the increment equals ``strain(b) − strain(a)``. With ``updated=True``
        the hulls are rebuilt on the positions at ``a`` (reference positions plus displacements),
        which suits large accumulated strains.
        """
        ua, ub = self._displacements(a), self._displacements(b)
        if not updated:
            return self._evaluate(ub - ua, self.hulls, self.whole_hull)
        x = self.reference.positions + ua
        hulls = [convex_hull(x[rows], f"{h.name} at stage {a.stage}")
                 for h, rows in zip(self.hulls, self._rows)]
        return self._evaluate(ub - ua, hulls, convex_hull(x, f"{WHOLE_SAMPLE} at stage {a.stage}"))


def require_stage(snapshots: list[Snapshot], stage: int) -> Snapshot:
    """The snapshot of ``stage``; :class:`SnapshotError` lists the stages present if missing."""
    for s in snapshots:
        if s.stage == stage:
            return s
    present = ", ".join(str(s.stage) for s in snapshots[:20])
    more = f", ... ({len(snapshots)} in all)" if len(snapshots) > 20 else ""
    raise SnapshotError(f"reference stage {stage} is not among the snapshots (stages {present}"
                        f"{more})")
