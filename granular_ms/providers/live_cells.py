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

**Restarts of the continuum** (:mod:`granular_ms.continuum.checkpoint`): the continuum's
checkpoint keeps the field's count of accepted steps (:meth:`LiveCellField.restart_state`) and,
once it is written, the field keeps that set besides the newer ones
(:meth:`LiveCellField.checkpoint_written`): a run killed after the cells' save and before the
continuum's restarts from the cells of the continuum's step, not from the latest set
(:meth:`LiveCellField.resume`).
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
        self._restore_step: int | None = None  # the set to restore (None: the latest)
        self.pinned: int | None = None  # the set a continuum checkpoint refers to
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
                got = self.farm.restore(self._restore_from, self.load_cell, self._restore_step)
                self.commits = int(got["extra"].get("commits", got["step"]))
                self.hot.restore(got["extra"].get("latched", []))
        mu, beta = (np.array(a, dtype=float) for a in self.fallback(query))
        el = self._elements(query)
        hot = self.hot.select(el.ids, el.centres, el.mean(query.gamma))
        # on a grid, so that the FE solve's last bits do not reach the chaotic grains (elements.on_grid)
        increment = tensors.deviator(elements.on_grid(el.mean(query.strain_increment)))
        p = elements.on_grid(tensors.mean_stress(el.mean(query.stress)))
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
                           {"commits": self.commits, "latched": self.hot.latched},
                           keep=self.pinned)
        notify(self.fallback, "commit")

    def restore(self, directory) -> None:
        """Start from the last complete checkpoint set in ``directory`` (see the module
        docstring) at the first query; needs ``load_cell``. The fallback field starts anew."""
        if self.load_cell is None:
            raise InputError("provider 'live cells': restoring from a checkpoint needs load_cell")
        self._restore_from = Path(directory)

    def rollback(self) -> None:
        notify(self.fallback, "rollback")

    # ------------------------------------------------------------------ restarts of the continuum
    def restart_state(self) -> dict:
        """What a checkpoint of the continuum keeps of this field: its count of accepted steps,
        which names the cells' set of that moment."""
        if self.checkpoint is None:
            raise InputError("provider 'live': a checkpointed run needs the cells' checkpoints "
                             "([provider] checkpoint)")
        return {"commits": int(self.commits)}

    def checkpoint_written(self) -> None:
        """A checkpoint of the continuum refers to the current set: keep it (collective, as
        every call of the field), and no older one."""
        self.pinned = int(self.commits)
        rank = 0 if self.comm is None else self.comm.rank
        if rank == 0 and self.checkpoint is not None and self.checkpoint.is_dir():
            from granular_ms.step_sets import remove_sets

            remove_sets(self.checkpoint, [self.pinned])

    def resume(self, state: dict) -> None:
        """Start, at the first query, from the cells' set named by ``state`` (what
        :meth:`restart_state` returned when the continuum's checkpoint was written)."""
        commits = state.get("commits") if isinstance(state, dict) else None
        if isinstance(commits, bool) or not isinstance(commits, int) or commits < 0:
            raise InputError(f"provider 'live': the checkpoint's provider state {state!r} names no "
                             "set of the cells")
        if self.checkpoint is None:
            raise InputError("provider 'live': restarting a checkpointed run needs the cells' "
                             "checkpoints ([provider] checkpoint)")
        self.restore(self.checkpoint)
        self.commits = self.pinned = commits
        self._restore_step = commits if commits > 0 else None
        if commits == 0:  # no step accepted yet: the cells start anew
            self._restore_from = None
