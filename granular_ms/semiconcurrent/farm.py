"""The grain cells of the hot elements, spread over the ranks by cost.

Where a cell runs does not follow the mesh partition: a few hot elements on one rank would
otherwise idle the others. A new cell goes to the rank with the least declared cost
(:attr:`~granular_ms.semiconcurrent.cell.GrainCell.cost`) so far, new cells taken in id order,
so every rank computes the same placement. The drive of each hot element travels from the
rank holding the element to the cell's rank and its μ, β back, by element id. A cell depends
only on its own seed and drive, so the answers do not depend on the number of ranks. With
``ranks_per_cell`` > 1, "rank" reads "group of ranks" (:class:`Farm`).

The cells' accepted states and the farm's own can be written per accepted step and read back
(:meth:`Farm.save`, :meth:`Farm.restore`).

A cell that does not reach equilibrium is reverted and driven again in 2, 4, ... equal parts
(up to ``max_halvings`` times); if it still fails it keeps its last μ, β, and the failure is
reported (:attr:`Farm.reports`, and a warning).
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from granular_ms.atomic import atomic_write
from granular_ms.errors import InputError
from granular_ms.semiconcurrent.cell import CellAnswer, GrainCell
from granular_ms.step_sets import LATEST, name_latest, remove_sets, set_name

log = logging.getLogger(__name__)

#: Below this deviatoric strain increment a cell is not driven (its last answer stands).
MIN_INCREMENT = 1e-12


class Farm:
    """The cells of one run; every method is collective over ``comm`` (None: one process).

    ``make_cell(element_id, mean_stress)`` builds the cell of an element (seeded from the id,
    prepared at the element's mean stress, Pa, tension positive) on the rank that runs it.

    ``ranks_per_cell`` > 1 runs each cell on a group of that many ranks (``comm``'s size must
    be a multiple of it): the ranks ``g·r … g·r + r − 1`` form group ``g``, on the
    sub-communicator :attr:`cell_comm`; cells are placed on groups, every rank of a group makes
    and drives the group's cells together (``make_cell(element_id, mean_stress,
    comm=cell_comm)``), and the group's first rank sends their answers back.
    """

    def __init__(self, make_cell: Callable[..., GrainCell], comm=None, max_halvings: int = 3,
                 ranks_per_cell: int = 1):
        self.make_cell = make_cell
        self.comm = comm
        self.max_halvings = int(max_halvings)
        self.size = 1 if comm is None else comm.size
        self.rank = 0 if comm is None else comm.rank
        self.ranks_per_cell = int(ranks_per_cell)
        if self.ranks_per_cell < 1 or self.size % self.ranks_per_cell:
            raise InputError(f"[provider] ranks_per_cell = {ranks_per_cell!r}: the number of ranks "
                             f"({self.size}) must be a multiple of it")
        self.groups = self.size // self.ranks_per_cell
        self.group = self.rank // self.ranks_per_cell
        self.cell_comm = None
        if self.ranks_per_cell > 1:
            self.cell_comm = comm.Split(self.group, self.rank)
        self.owner: dict[int, int] = {}  # element id -> group, the same on every rank
        self.load = np.zeros(self.groups)  # declared cost per group
        self.costs: dict[int, float] = {}  # element id -> declared cost, the same on every rank
        self.cells: dict[int, GrainCell] = {}  # this rank's (group's) cells
        self.answers: dict[int, tuple[float, float]] = {}  # last (mu, beta) of this rank's cells
        self.reports: list[dict] = []  # retries and failures of this rank's cells

    def _members(self, group: int) -> range:
        return range(group * self.ranks_per_cell, (group + 1) * self.ranks_per_cell)

    def _new_cell(self, i: int, p: float) -> GrainCell:
        if self.cell_comm is None:
            return self.make_cell(i, p)
        return self.make_cell(i, p, comm=self.cell_comm)

    # ------------------------------------------------------------------ placement
    def _place(self, wanted: set[int]) -> list[int]:
        """Give every id not placed yet a group (the same on every rank); returns them."""
        ids = sorted(wanted if self.comm is None else set().union(*self.comm.allgather(wanted)))
        new = [i for i in ids if i not in self.owner]
        for i in new:  # cost 1 each until the cells declare theirs (_made)
            g = int(np.argmin(self.load))
            self.owner[i] = g
            self.load[g] += 1.0
        return new

    def _made(self, new: list[int], costs: dict[int, float]) -> None:
        """Correct the loads with the costs the new cells declare (collective)."""
        if not new:
            return
        if self.comm is not None:
            costs = {k: v for d in self.comm.allgather(costs) for k, v in d.items()}
        for i in new:
            self.load[self.owner[i]] += costs[i] - 1.0
            self.costs[i] = float(costs[i])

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
            for r in self._members(self.owner[i]):
                outgoing[r][i] = drive
        incoming = outgoing if self.comm is None else self.comm.alltoall(outgoing)
        mine = {}
        for source in incoming:
            mine.update(source)
        costs = {}
        for i in sorted(mine):
            if i not in self.cells:
                self.cells[i] = self._new_cell(i, float(mine[i][1]))
                costs[i] = float(getattr(self.cells[i], "cost", 1.0))
        self._made(new, costs)
        done = {}
        for i in sorted(mine):
            increment, p = mine[i]
            self._run(i, np.asarray(increment, dtype=float), float(p))
            if i in self.answers:
                done[i] = self.answers[i]
        leader = self.rank % self.ranks_per_cell == 0  # a group answers once
        back = [{i: done[i] for i in source if i in done and leader} for source in incoming]  # to who asked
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

    # ------------------------------------------------------------------ checkpoints
    def save(self, directory: str | os.PathLike, step: int, extra: dict | None = None,
             keep: int | None = None) -> Path:
        """Write every cell's accepted state and the farm's own (placement, costs, last answers,
        ``extra``) to ``directory/step_<step>/`` (collective), then name it in
        ``directory/latest.json`` and remove the step directories before it, but the one of
        step ``keep`` (the set a checkpoint of the continuum refers to): a run interrupted
        while writing keeps the previous complete set. Each cell is written by its ``save(path)``
        (``cell_<id>.npz``). Returns the step directory."""
        directory = Path(directory)
        name = set_name(step)
        where = directory / name
        if self.rank == 0:
            where.mkdir(parents=True, exist_ok=True)
        self._barrier()
        for i in sorted(self.cells):
            self.cells[i].save(where / f"cell_{i:06d}.npz")
        answers = dict(self.answers)
        if self.comm is not None:
            answers = {k: v for d in self.comm.allgather(answers) for k, v in d.items()}
        self._barrier()  # every cell written before the set is named
        if self.rank == 0:
            state = {"groups": self.groups, "ranks_per_cell": self.ranks_per_cell,
                     "owner": {str(k): v for k, v in self.owner.items()},
                     "costs": {str(k): v for k, v in self.costs.items()},
                     "load": self.load.tolist(),
                     "answers": {str(k): list(v) for k, v in answers.items()}, "extra": extra or {}}
            atomic_write(where / "farm.json", lambda fh: fh.write(json.dumps(state, indent=1)), text=True)
            name_latest(directory, step)
            remove_sets(directory, [step] if keep is None else [step, keep])
        self._barrier()
        return where

    def restore(self, directory: str | os.PathLike, load_cell: Callable[..., GrainCell],
                step: int | None = None) -> dict:
        """Take the cells and the farm's state from the last complete set in ``directory``
        (written by :meth:`save`; collective), or from the set of ``step``. ``load_cell(path)`` (or ``load_cell(path,
        comm=cell_comm)`` with ``ranks_per_cell`` > 1) reads one cell. On as many groups as the
        run that wrote it, every cell goes back to its group; otherwise the cells are placed
        again by cost, in id order. Returns ``(step, extra)`` of the set as a dict."""
        from granular_ms.workflows.parallel import on_root

        directory = Path(directory)
        state = on_root(self.comm, lambda: _read_set(directory, step), f"reading the cells' set in {directory}")
        farm = state["farm"]
        where = Path(state["where"])
        self.costs = {int(k): float(v) for k, v in farm["costs"].items()}
        if farm["groups"] == self.groups:
            self.owner = {int(k): int(v) for k, v in farm["owner"].items()}
            self.load = np.array(farm["load"], dtype=float)
        else:
            self.owner, self.load = {}, np.zeros(self.groups)
            for i in sorted(self.costs):
                g = int(np.argmin(self.load))
                self.owner[i] = g
                self.load[g] += self.costs[i]
        self.cells = {}
        for i in sorted(self.owner):
            if self.owner[i] == self.group:
                path = where / f"cell_{i:06d}.npz"
                self.cells[i] = load_cell(path) if self.cell_comm is None else load_cell(path, comm=self.cell_comm)
        answers = {int(k): (float(v[0]), float(v[1])) for k, v in farm["answers"].items()}
        self.answers = {i: a for i, a in answers.items() if i in self.cells}
        return {"step": int(state["latest"]["step"]), "extra": farm["extra"]}

    def _barrier(self) -> None:
        if self.comm is not None:
            self.comm.Barrier()


def _read_set(directory: Path, step: int | None) -> dict:
    """The set :meth:`Farm.restore` reads (the latest, or that of ``step``), every file it
    names checked to be there and readable: a missing or damaged one is an
    :class:`~granular_ms.errors.InputError` naming it."""
    from granular_ms.jsonfile import read_json

    if step is None:
        latest = read_json(directory / LATEST, ("step", "directory"))
    else:
        latest = {"step": int(step), "directory": set_name(step)}
    where = directory / str(latest["directory"])
    if not where.is_dir():
        raise InputError(f"{where}: no such cell checkpoint set (the grain cells of step "
                         f"{latest['step']})")
    farm = read_json(where / "farm.json", ("groups", "owner", "costs", "load", "answers", "extra"))
    for i in farm["owner"]:
        if not str(i).isdigit():
            raise InputError(f"{where / 'farm.json'}: element id {i!r} is not an integer")
        if not (where / f"cell_{int(i):06d}.npz").is_file():
            raise InputError(f"{where}: missing cell_{int(i):06d}.npz")
    return {"latest": latest, "where": str(where), "farm": farm}
