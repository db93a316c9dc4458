"""A grain cell in the strain measure of a small-strain continuum.

The continuum's strain is ``ε = sym ∇u`` of the displacement from the reference configuration,
so that ``F = I + ε`` (no rotation in a triaxial), and its increments add. A periodic cell is
driven by a rate of deformation and answers logarithmic increments (``Δε_v = ln V₁/V₀``). At
small strain the two agree; at the 0.2 axial strain of a triaxial they do not: an increment
that is isochoric for the cell (``tr D = 0``) changes ``tr ε`` by ``tr(D F)``, which is > 0 in
compression once the lateral stretches exceed the axial one (ε = (0.15, 0.15, −0.2): a
traceless D = (½, ½, −1) d gives ``tr(D F) = 0.35 d``). The DNS's strain, from the displacements
of its boundary particles (convex hull, reference configuration), is the continuum's measure
too: its ``tr ε`` at the end of a triaxial exceeds the volume change ``ln V/V₀`` by ≈ Σ ε_i²/2.

:class:`SmallStrainCell` keeps the cell's strain ``ε_c`` in the continuum's measure (``F_c =
I + ε_c``, the sum of its accepted increments) and converts both ways: a deviatoric increment
``Δe`` of the continuum drives the cell with ``D = dev sym(Δe F_c⁻¹)``; the cell's answer,
``D + (Δv/3) I`` with ``Δv`` its logarithmic volume change, becomes the increment
``Δε = sym((D + Δv/3 I) F_c)``, whose trace and ε_s the farm turns into β.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np

from granular_ms.atomic import atomic_write

from granular_ms import tensors
from granular_ms.semiconcurrent.cell import CellAnswer


class SmallStrainCell:
    """A :class:`~granular_ms.semiconcurrent.cell.GrainCell` whose increments are those of a
    small-strain continuum (module docstring); wraps ``cell`` (a cell answering logarithmic
    increments, e.g. :class:`~granular_ms.semiconcurrent.dem_cell.DemGrainCell`)."""

    def __init__(self, cell):
        self.cell = cell
        self.cost = cell.cost
        self.strain = np.zeros((3, 3))  # accepted ε_c, continuum measure
        self._pending = np.zeros((3, 3))  # increments since the accepted state

    def _stretch(self) -> np.ndarray:
        return np.eye(3) + self.strain + self._pending

    def advance(self, deviatoric_increment, mean_stress) -> CellAnswer:
        e = tensors.from_mandel(np.asarray(deviatoric_increment, dtype=float))
        f = self._stretch()
        d = e @ np.linalg.inv(f)
        d = 0.5 * (d + d.T)
        d -= np.trace(d) / 3.0 * np.eye(3)
        answer = self.cell.advance(tensors.to_mandel(d), mean_stress)
        if not answer.converged:
            return answer
        rate = d + answer.eps_v / 3.0 * np.eye(3)
        de = rate @ f
        de = 0.5 * (de + de.T)
        self._pending = self._pending + de
        info = {**answer.info, "log_eps_v": answer.eps_v, "log_eps_s": answer.eps_s}
        return dataclasses.replace(answer, eps_v=float(np.trace(de)),
                                   eps_s=float(tensors.deviatoric_strain(de)), info=info)

    def accept(self) -> None:
        self.cell.accept()
        self.strain = self.strain + self._pending
        self._pending = np.zeros((3, 3))

    def revert(self) -> None:
        self.cell.revert()
        self._pending = np.zeros((3, 3))

    def save(self, path: str | os.PathLike) -> Path:
        """The wrapped cell's accepted state at ``path`` (its own ``save``) and this wrapper's
        accepted strain beside it (:func:`_state_file`)."""
        out = self.cell.save(path)
        _write_state(path, "small_strain", {"strain": self.strain.tolist()})
        return out

    @classmethod
    def load(cls, cell, path: str | os.PathLike) -> "SmallStrainCell":
        """``cell`` (read back from ``path``) wrapped again in the state :meth:`save` wrote."""
        out = cls(cell)
        out.strain = np.array(_read_state(path, "small_strain", "strain"), dtype=float).reshape(3, 3)
        return out




class WindowedCell:
    """A grain cell whose answered ε_v, ε_s are those of its last ``window`` accepted
    increments and the current one, so that the farm's β = Δε_v/Δε_s is taken over that
    window (a trailing average: one small increment of a cell of a few hundred grains changes
    its volume by a fluctuation of the order of the increment itself, and a β of −3 frozen
    into a brick puts the return map near its limit 3G + Kμβ = 0). The increment's own
    values stay in ``info`` (``increment_eps_v``, ``increment_eps_s``)."""

    def __init__(self, cell, window: int):
        if int(window) < 1:
            raise ValueError(f"the β window must be >= 1 increment, found {window!r}")
        self.cell = cell
        self.cost = cell.cost
        self.window = int(window)
        self.accepted: list[tuple[float, float]] = []  # (ε_v, ε_s) of accepted increments
        self._pending: list[tuple[float, float]] = []

    def advance(self, deviatoric_increment, mean_stress) -> CellAnswer:
        answer = self.cell.advance(deviatoric_increment, mean_stress)
        if not answer.converged:
            return answer
        self._pending.append((answer.eps_v, answer.eps_s))
        # the window's earlier increments once per increment, with its first part (the farm
        # sums the parts of an increment it had to cut)
        first = len(self._pending) == 1
        earlier = self.accepted[-(self.window - 1):] if self.window > 1 and first else []
        ev = answer.eps_v + sum(v for v, _ in earlier)
        es = answer.eps_s + sum(s for _, s in earlier)
        info = {**answer.info, "increment_eps_v": answer.eps_v, "increment_eps_s": answer.eps_s}
        return dataclasses.replace(answer, eps_v=float(ev), eps_s=float(es), info=info)

    def accept(self) -> None:
        self.cell.accept()
        if self._pending:
            v = sum(a for a, _ in self._pending)
            s = sum(b for _, b in self._pending)
            self.accepted.append((v, s))
            del self.accepted[:-self.window]
        self._pending = []

    def revert(self) -> None:
        self.cell.revert()
        self._pending = []

    def save(self, path: str | os.PathLike) -> Path:
        """The wrapped cell at ``path`` and the window's accepted increments beside it."""
        out = self.cell.save(path)
        _write_state(path, "beta_window", {"window": self.window, "accepted": self.accepted})
        return out

    @classmethod
    def load(cls, cell, path: str | os.PathLike) -> "WindowedCell":
        """``cell`` (read back from ``path``) wrapped again in the state :meth:`save` wrote."""
        out = cls(cell, int(_read_state(path, "beta_window", "window")))
        out.accepted = [(float(v), float(s)) for v, s in _read_state(path, "beta_window", "accepted")]
        return out


def _state_file(path, kind: str) -> Path:
    """Where a wrapper of the cell saved at ``path`` keeps its own state."""
    path = Path(path)
    return path.with_name(f"{path.stem}.{kind}.json")


def _write_state(path, kind: str, state: dict) -> None:
    text = json.dumps(state)
    atomic_write(_state_file(path, kind), lambda fh: fh.write(text), text=True)


def _read_state(path, kind: str, key: str):
    from granular_ms.dem.checkpoint import CheckpointError
    from granular_ms.jsonfile import read_json

    return read_json(_state_file(path, kind), required=(key,), error=CheckpointError)[key]


__all__ = ["SmallStrainCell", "WindowedCell"]
