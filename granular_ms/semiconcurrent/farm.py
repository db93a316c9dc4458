"""The grain cells of the hot elements, spread over the ranks by cost.

Where a cell runs does not follow the mesh partition: a few hot elements on one rank would
otherwise idle the others. A new cell goes to the rank with the least declared cost
(:attr:`~granular_ms.semiconcurrent.cell.GrainCell.cost`) so far, new cells taken in id order,
so every rank computes the same placement. The drive of each hot element travels from the
rank holding the element to the cell's rank and its μ, β back, by element id. A cell depends
only on its own seed and drive, so the answers do not depend on the number of ranks.

A cell that does not reach equilibrium is reverted and driven again in 2, 4, ... equal parts
(up to ``max_halvings`` times); if it still fails it keeps its last μ, β, and the failure is
reported (:attr:`Farm.reports`, and a warning).
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np

from granular_ms.semiconcurrent.cell import CellAnswer, GrainCell

log = logging.getLogger(__name__)

#: Below this deviatoric strain increment a cell is not driven (its last answer stands).
MIN_INCREMENT = 1e-12


class Farm:
    """The cells of one run; every method is collective over ``comm`` (None: one process).

    ``make_cell(element_id, mean_stress)`` builds the cell of an element (seeded from the id,
    prepared at the element's mean stress, Pa, tension positive) on the rank that runs it.
    """

    def __init__(self, make_cell: Callable[[int], GrainCell], comm=None, max_halvings: int = 3):
        self.make_cell = make_cell
        self.comm = comm
        self.max_halvings = int(max_halvings)
        self.size = 1 if comm is None else comm.size
        self.rank = 0 if comm is None else comm.rank
        self.owner: dict[int, int] = {}  # element id -> rank, the same on every rank
        self.load = np.zeros(self.size)  # declared cost per rank
        self.cells: dict[int, GrainCell] = {}  # this rank's cells
        self.answers: dict[int, tuple[float, float]] = {}  # last (mu, beta) of this rank's cells
        self.reports: list[dict] = []  # retries and failures of this rank's cells

    # ------------------------------------------------------------------ placement
    def _place(self, wanted: set[int]) -> list[int]:
        """Give every id not placed yet a rank (the same on every rank); returns them."""
        ids = sorted(wanted if self.comm is None else set().union(*self.comm.allgather(wanted)))
        new = [i for i in ids if i not in self.owner]
        for i in new:  # cost 1 each until the cells declare theirs (_made)
            r = int(np.argmin(self.load))
            self.owner[i] = r
            self.load[r] += 1.0
        return new

    def _made(self, new: list[int], costs: dict[int, float]) -> None:
        """Correct the loads with the costs the new cells declare (collective)."""
        if not new:
            return
        if self.comm is not None:
            costs = {k: v for d in self.comm.allgather(costs) for k, v in d.items()}
        for i in new:
            self.load[self.owner[i]] += costs[i] - 1.0

    # ------------------------------------------------------------------ one step
    def drive(self, requests: dict[int, tuple[np.ndarray, float]]) -> dict[int, tuple[float, float]]:
        """Drive the cells of ``requests`` (element id -> (deviatoric strain increment, Mandel
        ``(6,)``; target mean stress, Pa)) and return their (μ, β), for the ids whose cell
        has answered at least once. A new cell is made, on the rank that runs it, from the
        first mean stress its element asks for. Collective: every rank calls it, with its own
        elements."""
        new = self._place(set(requests))
        outgoing = [dict() for _ in range(self.size)]
        for i, drive in requests.items():
            outgoing[self.owner[i]][i] = drive
        incoming = outgoing if self.comm is None else self.comm.alltoall(outgoing)
        mine = {}
        for source in incoming:
            mine.update(source)
        costs = {}
        for i in sorted(mine):
            if i not in self.cells:
                self.cells[i] = self.make_cell(i, float(mine[i][1]))
                costs[i] = float(getattr(self.cells[i], "cost", 1.0))
        self._made(new, costs)
        done = {}
        for i in sorted(mine):
            increment, p = mine[i]
            self._run(i, np.asarray(increment, dtype=float), float(p))
            if i in self.answers:
                done[i] = self.answers[i]
        back = [{i: done[i] for i in source if i in done} for source in incoming]  # to who asked
        replies = back if self.comm is None else self.comm.alltoall(back)
        result = {}
        for reply in replies:
            result.update(reply)
        return result

    def _run(self, i: int, increment: np.ndarray, p: float) -> None:
        from granular_ms.tensors import deviatoric_strain

        cell = self.cells[i]
        if float(deviatoric_strain(increment)) < MIN_INCREMENT:
            return
        for halvings in range(self.max_halvings + 1):
            parts = 2 ** halvings
            answers: list[CellAnswer] = []
            for _ in range(parts):
                answers.append(cell.advance(increment / parts, p))
                if not answers[-1].converged:
                    break
            if answers[-1].converged and len(answers) == parts:
                cell.accept()
                eps_v = sum(a.eps_v for a in answers)
                eps_s = sum(a.eps_s for a in answers)
                beta = eps_v / eps_s if eps_s > 0 else self.answers.get(i, (0.0, 0.0))[1]
                self.answers[i] = (float(answers[-1].mu), float(beta))
                if halvings:
                    self.reports.append({"element": i, "parts": parts, "converged": True,
                                         "info": answers[-1].info})
                return
            cell.revert()
        self.reports.append({"element": i, "parts": 2 ** self.max_halvings, "converged": False,
                             "info": answers[-1].info})
        log.warning("grain cell of element %d: no equilibrium in %d parts of its increment (%s); "
                    "it keeps its last mu, beta", i, 2 ** self.max_halvings, answers[-1].info)
