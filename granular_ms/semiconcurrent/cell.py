"""What a live grain cell provides to the farm.

A cell is driven, per load step, by a deviatoric strain increment (Mandel 6-vector,
tension positive, trace zero) with its mean stress servo-held at a target (Pa, tension positive,
so negative in compression). It answers the increment's outcome in a :class:`CellAnswer`. It
keeps one accepted state: :meth:`GrainCell.advance` goes on from the current state,
:meth:`GrainCell.accept` makes the current state the accepted one, and :meth:`GrainCell.revert`
goes back to it (a cell that did not reach equilibrium is reverted and driven again in smaller
increments). A cell's answers depend only on its own seed and drive, never on which rank runs it.
A cell that can be checkpointed also has ``save(path)``, which writes its accepted state
(:meth:`~granular_ms.semiconcurrent.farm.Farm.save`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable


@dataclass(frozen=True)
class CellAnswer:
    """Outcome of one increment of a cell.

    Attributes:
        mu: −q/p at the end of the increment (dimensionless, ≥ 0).
        eps_v: the cell's volumetric strain increment (tension positive, dilation > 0).
        eps_s: the cell's deviatoric strain increment ε_s (≥ 0).
        converged: the increment ended at quasi-static equilibrium.
        info: what the cell reports (inertial number, unbalanced-force ratio, steps, ...).
    """

    mu: float
    eps_v: float
    eps_s: float
    converged: bool = True
    info: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class GrainCell(Protocol):
    """A live grain cell (see the module docstring); ``cost`` is its relative cost per increment."""

    cost: float

    def advance(self, deviatoric_increment, mean_stress: float) -> CellAnswer: ...

    def accept(self) -> None: ...

    def revert(self) -> None: ...
