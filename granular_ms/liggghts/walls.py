"""Local dumps of ``compute wall/gran/local``: particle–wall contacts of one timestep.

LIGGGHTS 3.8 reports contacts with the **mesh** walls of ``fix wall/gran ... mesh n_meshes N
meshes M1 M2 ...`` (not with primitive walls). The compute takes the keywords of
``compute pair/gran/local`` and writes the same groups in the same fixed order (see
:mod:`granular_ms.liggghts.local`), with these meanings (checked against LIGGGHTS 3.8 output):

- ``pos`` (6): the point of the wall nearest to the particle centre (on the mesh surface), then
  the particle centre;
- ``id`` (3): the mesh id (the 0-based position of the mesh in the ``meshes`` list of
  ``fix wall/gran``), the triangle id (the order in the mesh's STL/VTK file), the particle id;
- ``force`` (3): the contact force on the particle, exerted by the wall;
- ``delta`` (1): the overlap; ``contactPoint`` (3): written as 0 0 0 for wall contacts by
  LIGGGHTS 3.8.

So the wall contact point is the wall point of ``pos`` (needed), or the ``contactPoint``
columns where they are not all zero. The wall-contact branch vector is contact point − particle
centre.

**Mesh id → wall index** (0..5 = x−, x+, y−, y+, z−, z+): given as a wall map
``"0=x-,1=x+,2=z-"`` (mesh id = wall name or index), or, by default, from the geometry: each
contact's wall is the box face its normal (contact point − centre) points to most (the axis of
the largest component, its sign); every contact of one mesh must then give the same wall, so
each mesh must be one plane face of the box (a mesh spanning several faces needs to be split or
mapped explicitly — the map cannot split it either, and a contact with an unmapped mesh is an
error).

Column maps: the compute's keywords (``"pos id force"``, optionally ``"ID:pos id force"``);
without a map a dump of ``c_ID[1..N]`` of one compute is read as ``pos id force`` (N = 12) or
``pos id force contactPoint`` (N = 15).
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np

from granular_ms.liggghts.errors import DumpFormatError, MissingColumnError
from granular_ms.liggghts.local import ColumnMap, FilePieces, parse_columns, resolve
from granular_ms.micro.snapshot import WALL_NAMES

#: Wall column maps assumed from the number of columns of the compute when none is given.
WALL_AUTO = {12: ("pos", "id", "force"), 15: ("pos", "id", "force", "contactPoint")}
_COMPUTE_COLUMN = re.compile(r"^c_([^\[\]]+)\[(\d+)\]$")
_WALL_INDEX = {name: k for k, name in enumerate(WALL_NAMES)}


def parse_wall_columns(text: str | None) -> ColumnMap | None:
    """Parse a wall column map: compute keywords only (``pos`` and ``id`` and ``force``)."""
    cmap = parse_columns(text)
    if cmap is None:
        return None
    if cmap.fields is not None:
        raise DumpFormatError("the keywords of compute wall/gran/local (e.g. 'pos id force')",
                              repr(cmap.text), "wall column map")
    return cmap


def parse_wall_map(text: str | dict | None) -> dict[int, int] | None:
    """Parse ``"0=x-,1=x+"`` (or a dict) into mesh id → wall index; None stays None."""
    if text is None or (isinstance(text, str) and not text.strip()):
        return None
    if isinstance(text, dict):
        items = text.items()
    else:
        tokens = [t for t in re.split(r"[,\s]+", text.strip()) if t]
        items = [t.split("=", 1) if "=" in t else (t, "") for t in tokens]
    out = {}
    for mesh, wall in items:
        wall = str(wall).strip()
        try:
            mesh_id = int(mesh)
        except ValueError:
            raise DumpFormatError("MESH_ID=WALL pairs (e.g. '0=z-,1=z+')", repr(f"{mesh}={wall}"),
                                  "wall map") from None
        if wall in _WALL_INDEX:
            out[mesh_id] = _WALL_INDEX[wall]
        elif wall.isdigit() and int(wall) < 6:
            out[mesh_id] = int(wall)
        else:
            raise DumpFormatError(f"a wall among {' '.join(WALL_NAMES)} or 0..5", repr(wall),
                                  f"wall map entry for mesh {mesh_id}")
    return out


@dataclasses.dataclass(eq=False)
class WallFrame(FilePieces):
    """The particle–wall contacts of one timestep (all processors' files joined).

    Attributes:
        timestep: the timestep.
        mesh: ``(m,)`` mesh ids; ``triangle``: ``(m,)`` triangle ids; ``particle``: ``(m,)``
            particle ids.
        forces: ``(m, 3)`` force on the particle, dump units.
        points: ``(m, 3)`` contact points (wall points of ``pos``, or ``contactPoint``), or
            None when neither is dumped.
        pieces: ``(path, first_line, rows)`` of each file piece, in row order.
    """

    timestep: int
    mesh: np.ndarray
    triangle: np.ndarray
    particle: np.ndarray
    forces: np.ndarray
    points: np.ndarray | None
    pieces: list[tuple[object, int, int]]

    @property
    def count(self) -> int:
        return int(self.particle.shape[0])


def _auto_map(columns: list[str], path, line: int) -> ColumnMap:
    parsed = [_COMPUTE_COLUMN.match(c) for c in columns]
    computes = sorted({m.group(1) for m in parsed if m})
    numbers = sorted(int(m.group(2)) for m in parsed if m)
    n = len(numbers)
    if len(computes) != 1 or n not in WALL_AUTO or numbers != list(range(1, n + 1)):
        raise MissingColumnError(
            "12 or 15 columns c_ID[1..N] of one compute wall/gran/local (keywords 'pos id "
            "force' or 'pos id force contactPoint')", "ENTRIES " + " ".join(columns), path, line,
            hint="give the compute's keywords with --wall-columns, e.g. 'pos id force delta'")
    return ColumnMap(keywords=WALL_AUTO[n], compute=computes[0], text=" ".join(WALL_AUTO[n]))


def wall_frame(timestep: int, blocks: list[tuple[np.ndarray, object, int]], columns: list[str],
               columns_line: int, header_path, cmap: ColumnMap | None) -> WallFrame:
    """Build a :class:`WallFrame` from data blocks ``(data, path, first_data_line)``."""
    if cmap is None:
        cmap = _auto_map(columns, header_path, columns_line)
    index = resolve(columns, cmap, header_path, columns_line)
    if "periodic" not in index:  # the third id value: the particle id
        raise MissingColumnError("the third 'id' column (the particle id)",
                                 "ENTRIES " + " ".join(columns), header_path, columns_line)
    data = np.concatenate([b[0] for b in blocks]) if blocks else np.zeros((0, len(columns)))
    pieces = [(path, first, len(d)) for d, path, first in blocks]

    def col(name):
        return data[:, index[name]]

    ids = np.stack([col("id1"), col("id2"), col("periodic")], axis=1)
    frame = WallFrame(timestep, ids[:, 0], ids[:, 1], ids[:, 2], data[:, :3], None, pieces)
    bad = np.flatnonzero(np.any(ids != np.round(ids), axis=1))
    if bad.size:
        path, line = frame.locate(int(bad[0]))
        raise DumpFormatError("integer mesh, triangle and particle ids in the id columns",
                              f"{ids[bad[0]].tolist()}", path, line)
    points = None
    if all(c in index for c in ("x1", "y1", "z1")):
        points = np.stack([col(c) for c in ("x1", "y1", "z1")], axis=1)
    elif all(c in index for c in ("cpx", "cpy", "cpz")):
        points = np.stack([col(c) for c in ("cpx", "cpy", "cpz")], axis=1)
        zero = np.flatnonzero(np.all(points == 0.0, axis=1))
        if zero.size:
            path, line = frame.locate(int(zero[0]))
            raise DumpFormatError(
                "a wall contact point", "contactPoint 0 0 0 (LIGGGHTS 3.8 does not fill it for "
                "wall contacts)", path, line,
                hint="dump compute wall/gran/local with the keyword 'pos' (its first three "
                     "values are the wall point)")
    ids = ids.astype(np.int64)
    return WallFrame(timestep=timestep, mesh=ids[:, 0], triangle=ids[:, 1], particle=ids[:, 2],
                     forces=np.stack([col("fx"), col("fy"), col("fz")], axis=1), points=points,
                     pieces=pieces)


__all__ = ["WALL_AUTO", "WallFrame", "parse_wall_columns", "parse_wall_map", "wall_frame"]
