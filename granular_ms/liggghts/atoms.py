"""Atom dumps (``dump custom ... id type x y z radius ...``): columns → particles of one timestep.

Columns are found by name, in any order, rows in any order. Needed: ``id``; ``radius`` (or
``diameter``); one set of coordinates, in the order of preference ``xu yu zu`` (unwrapped),
``x y z`` with image flags ``ix iy iz``, ``xsu ysu zsu`` (scaled unwrapped), ``xs ys zs`` with
image flags, ``x y z``, ``xs ys zs``. Scaled coordinates are ``lo + s (hi − lo)`` of the frame's
box. Without unwrapped coordinates or image flags a periodic axis is unwrapped later, from
frame to frame (:func:`granular_ms.liggghts.join.to_snapshots`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from granular_ms.liggghts.errors import CountMismatchError, MissingColumnError
from granular_ms.liggghts.frames import Frame

#: Coordinate column sets: (names, scaled, unwrapped).
COORDINATES = (
    (("xu", "yu", "zu"), False, True),
    (("x", "y", "z"), False, False),
    (("xsu", "ysu", "zsu"), True, True),
    (("xs", "ys", "zs"), True, False),
)
IMAGES = ("ix", "iy", "iz")


@dataclasses.dataclass(eq=False)
class AtomFrame:
    """The particles of one timestep (all processors' files joined).

    Attributes:
        timestep: the timestep.
        ids: ``(n,)`` int64 particle ids.
        radii: ``(n,)`` radii, dump units.
        positions: ``(n, 3)`` centres wrapped into the box on periodic axes, dump units.
        unwrapped: ``(n, 3)`` unwrapped centres, or None when the dump cannot tell (periodic
            axes without ``xu`` or image flags).
        box: ``(3, 2)`` lo, hi per axis.
        periodic: ``(3,)`` bool.
        frames: the file frames it was assembled from.
    """

    timestep: int
    ids: np.ndarray
    radii: np.ndarray
    positions: np.ndarray
    unwrapped: np.ndarray | None
    box: np.ndarray
    periodic: np.ndarray
    frames: list[Frame]

    def where(self) -> str:
        """``FILE line N`` of the frame(s), for messages."""
        return ", ".join(f"{f.path} line {f.line}" for f in self.frames)

    def locate(self, row: int) -> tuple[object, int]:
        """File and line of particle row ``row``."""
        for f in self.frames:
            if row < f.count:
                return f.path, f.row_line(row)
            row -= f.count
        raise IndexError(row)


def _column_index(frame: Frame) -> dict[str, int]:
    index: dict[str, int] = {}
    for k, name in enumerate(frame.columns):
        if name in index:
            raise CountMismatchError("each column once", f"column {name!r} twice", frame.path,
                                     frame.columns_line)
        index[name] = k
    return index


def _coordinates(frame: Frame) -> tuple[np.ndarray, np.ndarray | None]:
    """Wrapped and (if known) unwrapped centres of one file frame."""
    index = _column_index(frame)
    data = frame.data
    lo, hi = frame.box[:, 0], frame.box[:, 1]
    length = hi - lo
    images = (np.stack([data[:, index[c]] for c in IMAGES], axis=1)
              if all(c in index for c in IMAGES) else None)
    periodic = frame.periodic
    chosen = None
    for names, scaled, unwrapped in COORDINATES:
        if all(c in index for c in names):
            xyz = np.stack([data[:, index[c]] for c in names], axis=1)
            if scaled:
                xyz = lo + xyz * length
            if unwrapped:
                chosen = (xyz, True)
                break
            if images is not None:
                chosen = (xyz + images * length, True)
                break
            if chosen is None:
                chosen = (xyz, False)
    if chosen is None:
        raise MissingColumnError(
            "coordinate columns 'x y z' (or 'xu yu zu', 'xs ys zs', 'xsu ysu zsu')",
            "columns " + " ".join(frame.columns), frame.path, frame.columns_line)
    xyz, known = chosen
    wrapped = xyz.copy()
    for a in np.flatnonzero(periodic):
        wrapped[:, a] = lo[a] + np.mod(xyz[:, a] - lo[a], length[a])
    if known or not np.any(periodic):
        return wrapped, xyz
    return wrapped, None


def atom_frame(frames: list[Frame]) -> AtomFrame:
    """Join the file frames of one timestep (one per processor file) into an :class:`AtomFrame`."""
    first = frames[0]
    ids, radii, pos, unw = [], [], [], []
    for f in frames:
        index = _column_index(f)
        if "id" not in index:
            raise MissingColumnError("an 'id' column", "columns " + " ".join(f.columns), f.path,
                                     f.columns_line)
        if "radius" in index:
            r = f.data[:, index["radius"]]
        elif "diameter" in index:
            r = 0.5 * f.data[:, index["diameter"]]
        else:
            raise MissingColumnError("a 'radius' (or 'diameter') column",
                                     "columns " + " ".join(f.columns), f.path, f.columns_line)
        if not np.allclose(f.box, first.box, rtol=1e-9, atol=0) or f.flags != first.flags:
            raise CountMismatchError(
                f"the box of {first.path} line {first.line} ({first.box.ravel().tolist()} "
                f"{' '.join(first.flags)})", f"{f.box.ravel().tolist()} {' '.join(f.flags)}",
                f.path, f.line, hint=f"both are timestep {f.timestep}")
        w, u = _coordinates(f)
        ids.append(f.data[:, index["id"]])
        radii.append(r)
        pos.append(w)
        unw.append(u)
    id_values = np.concatenate(ids)
    if not np.all(id_values == np.round(id_values)):
        raise MissingColumnError("integer particle ids", "non-integer values", first.path,
                                 first.columns_line)
    frame = AtomFrame(
        timestep=first.timestep, ids=id_values.astype(np.int64), radii=np.concatenate(radii),
        positions=np.concatenate(pos),
        unwrapped=None if any(u is None for u in unw) else np.concatenate(unw),
        box=first.box.copy(), periodic=first.periodic, frames=list(frames))
    uniq, first_row, counts = np.unique(frame.ids, return_index=True, return_counts=True)
    if np.any(counts > 1):
        pid = int(uniq[counts > 1][0])
        rows = np.flatnonzero(frame.ids == pid)
        path, line = frame.locate(int(rows[1]))
        other, other_line = frame.locate(int(rows[0]))
        raise CountMismatchError(f"particle id {pid} once at timestep {frame.timestep}",
                                 f"it again (first at {other} line {other_line})", path, line)
    return frame


__all__ = ["AtomFrame", "COORDINATES", "IMAGES", "atom_frame"]
