"""PIV histories of unit cells and of the whole sample from a sequence of snapshots.

:func:`piv_histories` averages every stage (stress by Eq. 2.12, strain by Eq. 2.13) and turns
the tensor histories into :class:`~granular_ms.pivs.PivHistory` objects (Eqs. 2.14–2.16),
keyed ``"global"`` (the whole sample) and ``"cell_0"``, ``"cell_1"``, ... (cell ``k`` of the
:class:`~granular_ms.micro.cells.UnitCells`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence

import numpy as np

from granular_ms.micro.averaging import WHOLE_SAMPLE, Averager, require_stage
from granular_ms.micro.cells import CellError, UnitCells, cells_from_spec
from granular_ms.micro.snapshot import Snapshot, SnapshotError
from granular_ms.pivs import PivHistory

log = logging.getLogger(__name__)

#: Key of the whole-sample history.
GLOBAL = "global"
INCREMENTS = ("reference", "updated")


def cell_key(k: int) -> str:
    """Key of the history of cell ``k``: ``"cell_k"``."""
    return f"cell_{k}"


def piv_histories(snapshots: Sequence[Snapshot], cells: UnitCells | str = "octants", *,
                  reference_stage: int | None = None, increments: str = "reference",
                  mu_cv: float | None = None) -> dict[str, PivHistory]:
    """Average a sequence of snapshots per cell and globally and extract μ and β.

    Args:
        snapshots: the recorded stages (any order; each is validated).
        cells: unit cells built on the reference snapshot, or a spec for
            :func:`~granular_ms.micro.cells.cells_from_spec` (``"octants"``, ``"grid:2,2,4"``).
        reference_stage: stage at which cells and hulls are fixed; the first stage by default.
            Earlier stages are left out.
        increments: ``"reference"`` (small strain, hulls of the reference configuration) or
            ``"updated"`` (each increment on the hulls of the stage it starts from).
        mu_cv: if given, μ = β + μ_cv (Eq. 2.16); otherwise μ = −q/p (Eq. 2.14).

    Without any contact in the sequence the stress is unknown (NaN) rather than zero.
    """
    if increments not in INCREMENTS:
        raise ValueError(f"increments must be one of {INCREMENTS}, found {increments!r}")
    snaps = sorted(snapshots, key=lambda s: s.stage)
    if not snaps:
        raise SnapshotError("no snapshots given")
    for a, b in zip(snaps, snaps[1:]):
        if a.stage == b.stage:
            raise SnapshotError(f"stage {a.stage} appears twice ({a.where}, {b.where})")
    for s in snaps:
        s.validate()
    ref = snaps[0] if reference_stage is None else require_stage(snaps, reference_stage)
    used = [s for s in snaps if s.stage >= ref.stage]
    if len(used) < len(snaps):
        log.info("%d stages before the reference stage %d are left out",
                 len(snaps) - len(used), ref.stage)
    if isinstance(cells, str):
        cells = cells_from_spec(cells, ref)
    elif cells.reference_stage != ref.stage:
        raise CellError(f"unit cells were built at stage {cells.reference_stage}, but the "
                        f"reference stage is {ref.stage}")
    for k, count in enumerate(cells.counts):
        log.info("%s: %d particles", cells.describe(k), count)

    t0 = time.perf_counter()
    avg = Averager(ref, cells)
    k_cells = len(cells)
    n_stages = len(used)
    strain = np.zeros((n_stages, k_cells + 1, 3, 3))  # index 0: whole sample
    stress = np.zeros((n_stages, k_cells + 1, 3, 3))
    for i, snap in enumerate(used):
        sig = avg.stress(snap)
        stress[i, 0], stress[i, 1:] = sig.whole, sig.cells
        if increments == "reference":
            eps = avg.strain(snap)
            strain[i, 0], strain[i, 1:] = eps.whole, eps.cells
        elif i > 0:
            d = avg.increment(used[i - 1], snap, updated=True)
            strain[i, 0] = strain[i - 1, 0] + d.whole
            strain[i, 1:] = strain[i - 1, 1:] + d.cells
    has_stress = any(s.num_contacts > 0 for s in used)
    if not has_stress:
        stress[:] = np.nan
        log.info("no contacts in any snapshot: stress unknown")
    log.info("averaged %d stages over %d cells and %s in %.3g s", n_stages, k_cells,
             WHOLE_SAMPLE, time.perf_counter() - t0)

    stages = np.array([s.stage for s in used])
    times = np.array([np.nan if s.time is None else s.time for s in used])
    common = {"reference_stage": ref.stage, "increments": increments, "cells": cells.kind,
              "stress_source": "contacts (Love-Weber)" if has_stress else None,
              "strain_source": "convex hull of particle centres (Qhull)"}
    out = {GLOBAL: PivHistory.from_tensors(
        GLOBAL, stages, strain[:, 0], stress[:, 0], time=times, mu_cv=mu_cv,
        meta={**common, "name": WHOLE_SAMPLE, "particles": ref.num_particles})}
    for k in range(k_cells):
        out[cell_key(k)] = PivHistory.from_tensors(
            cell_key(k), stages, strain[:, k + 1], stress[:, k + 1], time=times, mu_cv=mu_cv,
            meta={**common, **cells.info(k)})
    return out
