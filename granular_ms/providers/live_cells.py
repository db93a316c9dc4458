"""A live provider: grain cells in the hot elements, another PIV field everywhere else.

At each query the hot elements' cells are driven by the element's mean strain increment since
the previous query (its deviatoric part; the cell's mean stress is servo-held at the element's
mean stress) and answer μ, β for the element's points; the other points, and a hot element
whose cell has not answered yet, get the ``fallback`` field's values. The cells are driven only
by accepted steps, so a cut step leaves them as they are: :meth:`LiveCellField.rollback` has
nothing to undo.

**Checkpoints.** With ``checkpoint`` (a directory), every accepted step (:meth:`LiveCellField.commit`)
writes each cell's accepted state and the farm's (placement, last answers, the latched hot
elements) to ``checkpoint/step_<n>/``, ``n`` the count of accepted steps, and names the set in
``checkpoint/latest.json`` (:meth:`~granular_ms.semiconcurrent.farm.Farm.save`).
:meth:`LiveCellField.restore` makes a new field start from such a set: driven by the same
queries, it answers what the field that wrote it answers next.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from granular_ms import tensors
from granular_ms.errors import InputError
from granular_ms.providers.base import PIVField, PointQuery, give_comm, notify
from granular_ms.semiconcurrent import elements
from granular_ms.semiconcurrent.cell import GrainCell
from granular_ms.semiconcurrent.farm import Farm
from granular_ms.semiconcurrent.hot import HotElements


class LiveCellField:
    """μ, β from live grain cells (see the module docstring).

    Args:
        make_cell: ``make_cell(element_id, mean_stress)`` -> :class:`~granular_ms.semiconcurrent.cell.GrainCell`
            (the element's first mean stress, Pa, tension positive).
        fallback: the PIV field of the points without an answering cell.
        hot: which elements own a cell (default: all).
        max_halvings: how often a cell that does not reach equilibrium is retried in halves.
        checkpoint: directory of the per-step checkpoints (None: none are written).
        load_cell: ``load_cell(path)`` -> the cell saved there (for :meth:`restore`).
        ranks_per_cell: ranks that run each cell together (see :class:`~granular_ms.semiconcurrent.farm.Farm`).
    """

    drive = "local"
    comm = None

    def __init__(self, make_cell: Callable[[int, float], GrainCell], fallback: PIVField,
                 hot: HotElements | None = None, max_halvings: int = 3, checkpoint=None,
                 load_cell: Callable[..., GrainCell] | None = None, ranks_per_cell: int = 1):
        self.make_cell, self.fallback = make_cell, fallback
        self.checkpoint = None if checkpoint is None else Path(checkpoint)
        self.load_cell = load_cell
        self.ranks_per_cell = int(ranks_per_cell)
        self._restore_from: Path | None = None
        self.hot = hot if hot is not None else HotElements()
        self.max_halvings = max_halvings
        self.farm: Farm | None = None
        self.hot_ids: np.ndarray = np.zeros(0, dtype=np.int64)  # this rank's hot elements
        self.commits = 0
        self._grouped: tuple[np.ndarray, elements.Elements] | None = None  # (centres, their elements)

    def __call__(self, query: PointQuery) -> tuple[np.ndarray, np.ndarray]:
        if query.strain_increment is None or query.stress is None:
            raise InputError("provider 'live cells': needs the strain increment and stress of a "
                             "solver's query")
        if self.farm is None:
            give_comm(self.fallback, self.comm)
            self.farm = Farm(self.make_cell, self.comm, self.max_halvings, self.ranks_per_cell)
            if self._restore_from is not None:
                got = self.farm.restore(self._restore_from, self.load_cell)
                self.commits = int(got["extra"].get("commits", got["step"]))
                self.hot._latched = set(int(i) for i in got["extra"].get("latched", []))
        mu, beta = (np.array(a, dtype=float) for a in self.fallback(query))
        el = self._elements(query)
        hot = self.hot.select(el.ids, el.centres, el.mean(query.gamma))
        increment = tensors.deviator(el.mean(query.strain_increment))
        p = tensors.mean_stress(el.mean(query.stress))
        self.hot_ids = el.ids[hot]
        requests = {int(el.ids[k]): (increment[k], float(p[k])) for k in np.flatnonzero(hot)}
        answers = self.farm.drive(requests)
        element_of = {int(i): k for k, i in enumerate(el.ids)}
        answered = np.zeros(len(el.ids), dtype=bool)
        mu_e, beta_e = np.zeros(len(el.ids)), np.zeros(len(el.ids))
        for i, (m, b) in answers.items():
            k = element_of[i]
            answered[k], mu_e[k], beta_e[k] = True, m, b
        at = answered[el.of_point]
        mu[at], beta[at] = el.spread(mu_e)[at], el.spread(beta_e)[at]
        return mu, beta

    def _elements(self, query: PointQuery) -> elements.Elements:
        """The points' elements, numbered once: the mesh does not change within a run (every
        rank checks its own points and they agree, so the numbering, collective, is redone on
        all ranks or none)."""
        same = self._grouped is not None and np.array_equal(self._grouped[0], query.cell_centres)
        if self.comm is not None and self.comm.size > 1:
            from mpi4py import MPI

            same = self.comm.allreduce(same, op=MPI.LAND)
        if not same:
            self._grouped = (np.array(query.cell_centres, copy=True),
                             elements.group(query.cell_centres, query.bounds, self.comm))
        return self._grouped[1]

    def commit(self) -> None:
        self.commits += 1
        if self.checkpoint is not None and self.farm is not None:
            self.farm.save(self.checkpoint, self.commits,
                           {"commits": self.commits, "latched": sorted(int(i) for i in self.hot._latched)})
        notify(self.fallback, "commit")

    def restore(self, directory) -> None:
        """Start from the last complete checkpoint set in ``directory`` (see the module
        docstring) at the first query; needs ``load_cell``. The fallback field starts anew."""
        if self.load_cell is None:
            raise InputError("provider 'live cells': restoring from a checkpoint needs load_cell")
        self._restore_from = Path(directory)

    def rollback(self) -> None:
        notify(self.fallback, "rollback")
