"""Local dumps of ``compute pair/gran/local``: columns → particle contacts of one timestep.

The ``ITEM: ENTRIES`` line of a local dump names columns ``c_ID[k]`` (column ``k`` of compute
``ID``) and says nothing about what they hold, so the reader needs a **column map**:

- from the compute's keywords, e.g. ``"id force contactPoint"`` (commas or spaces; an optional
  ``ID:`` prefix picks the compute when the dump has several). LIGGGHTS 3.8 writes the groups
  in a fixed order whatever the order of the keywords: ``pos`` (6) ``vel`` (6) ``id`` (3)
  ``force`` (3) ``force_normal`` (3) ``force_tangential`` (3) ``torque`` (3) ``history``
  (3 for ``tangential history``; ``history=N`` otherwise) ``contactArea`` (1) ``delta`` (1)
  ``heatFlux`` (1) ``contactPoint`` (3); the compute without keywords is ``pos vel id force
  torque history contactArea`` (25 columns). Columns of the compute can be dumped in any order
  or as a subset: they are found by their names ``c_ID[k]``.
- or given field by field, ``"id1=1,id2=2,fx=4,fy=5,fz=6"`` (1-based positions in ENTRIES, or
  names such as ``c_pgl[13]``). Fields: ``id1 id2 fx fy fz`` (needed), ``periodic``,
  ``cpx cpy cpz`` (contact point), ``delta`` (overlap).

Without a map, a dump whose ENTRIES are ``c_ID[1..N]`` of one compute is read as ``id force``
(N = 6), ``id force contactPoint`` (N = 9) or the keyword-less compute (N = 25).

``force`` is the total contact force on the first particle (``id1``), exerted by the second
(checked against LIGGGHTS' own stress in the tests). The third ``id`` value (the "periodic"
flag) is 1 whenever the second particle is a ghost atom, which under MPI also means across a
processor boundary, so it is kept for information only: branch vectors come from the particle
positions by the minimum image.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np

from granular_ms.liggghts.errors import DumpFormatError, MissingColumnError

#: Keyword groups of compute pair/gran/local in output order: (keyword, fields or a width).
KEYWORD_ORDER = (
    ("pos", ("x1", "y1", "z1", "x2", "y2", "z2")),
    ("vel", ("vx1", "vy1", "vz1", "vx2", "vy2", "vz2")),
    ("id", ("id1", "id2", "periodic")),
    ("force", ("fx", "fy", "fz")),
    ("force_normal", ("fnx", "fny", "fnz")),
    ("force_tangential", ("ftx", "fty", "ftz")),
    ("torque", ("tx", "ty", "tz")),
    ("history", None),
    ("contactArea", ("area",)),
    ("delta", ("delta",)),
    ("heatFlux", ("heat_flux",)),
    ("contactPoint", ("cpx", "cpy", "cpz")),
)
DEFAULT_KEYWORDS = ("pos", "vel", "id", "force", "torque", "history", "contactArea")
#: Column maps assumed from the number of columns of the compute when none is given.
AUTO = {6: ("id", "force"), 9: ("id", "force", "contactPoint"), 25: DEFAULT_KEYWORDS}
REQUIRED = ("id1", "id2", "fx", "fy", "fz")
OPTIONAL = ("periodic", "cpx", "cpy", "cpz", "delta")
_COMPUTE_COLUMN = re.compile(r"^c_([^\[\]]+)\[(\d+)\]$")


@dataclasses.dataclass(frozen=True)
class ColumnMap:
    """How to find contact fields in a local dump: by compute keywords or field by field.

    Build with :func:`parse_columns`. ``keywords`` (with ``history`` width and optional
    ``compute`` ID) or ``fields`` (field → 1-based position or column name).
    """

    keywords: tuple[str, ...] | None = None
    history: int = 3
    compute: str | None = None
    fields: tuple[tuple[str, str], ...] | None = None
    text: str = ""

    def compute_columns(self) -> dict[str, int]:
        """Field → 1-based column number within the compute (keyword form)."""
        out, k = {}, 0
        for keyword, names in KEYWORD_ORDER:
            if keyword not in self.keywords:
                continue
            if names is None:
                names = tuple(f"history{j + 1}" for j in range(self.history))
            for name in names:
                k += 1
                out[name] = k
        return out


def parse_columns(text: str | None) -> ColumnMap | None:
    """Parse a ``--columns`` map (see the module docstring); None stays None (automatic)."""
    if text is None or not str(text).strip():
        return None
    raw = str(text).strip()
    compute = None
    body = raw
    head, sep, tail = raw.partition(":")
    if sep and head and not re.search(r"[=,\s]", head):
        compute, body = head, tail
    tokens = [t for t in re.split(r"[,\s]+", body) if t]
    known = {k for k, _ in KEYWORD_ORDER}
    history = 3
    assignments = [t for t in tokens if "=" in t and not t.startswith("history=")]
    if assignments:
        fields = []
        for t in tokens:
            name, _, value = t.partition("=")
            if not value:
                raise DumpFormatError("FIELD=COLUMN pairs in the column map",
                                      repr(t), f"column map {raw!r}")
            if name not in REQUIRED + OPTIONAL:
                raise DumpFormatError(f"a field among {' '.join(REQUIRED + OPTIONAL)}",
                                      repr(name), f"column map {raw!r}")
            fields.append((name, value))
        missing = [f for f in REQUIRED if f not in dict(fields)]
        if missing:
            raise MissingColumnError(f"fields {' '.join(REQUIRED)}", f"no {' '.join(missing)}",
                                     f"column map {raw!r}")
        return ColumnMap(fields=tuple(fields), text=raw)
    keywords = []
    for t in tokens:
        if t.startswith("history="):
            try:
                history = int(t.split("=", 1)[1])
            except ValueError:
                raise DumpFormatError("history=N with an integer N", repr(t),
                                      f"column map {raw!r}") from None
            t = "history"
        if t not in known:
            raise DumpFormatError(f"keywords of compute pair/gran/local ({' '.join(sorted(known))})",
                                  repr(t), f"column map {raw!r}")
        keywords.append(t)
    if "id" not in keywords or "force" not in keywords:
        raise MissingColumnError("the keywords 'id' and 'force'", " ".join(keywords) or "none",
                                 f"column map {raw!r}")
    return ColumnMap(keywords=tuple(keywords), history=history, compute=compute, text=raw)


def resolve(columns: list[str], cmap: ColumnMap | None, path, line: int) -> dict[str, int]:
    """Field → 0-based index into the ENTRIES ``columns`` of a local dump."""
    parsed = [_COMPUTE_COLUMN.match(c) for c in columns]
    if cmap is not None and cmap.fields is not None:
        out = {}
        for name, value in cmap.fields:
            if value.isdigit():
                k = int(value) - 1
                if not 0 <= k < len(columns):
                    raise MissingColumnError(f"column {value} for {name}",
                                             f"{len(columns)} columns", path, line)
            elif value in columns:
                k = columns.index(value)
            else:
                raise MissingColumnError(f"column {value!r} for {name}",
                                         "ENTRIES " + " ".join(columns), path, line)
            out[name] = k
        return out
    computes = sorted({m.group(1) for m in parsed if m})
    if cmap is not None and cmap.compute is not None:
        computes = [cmap.compute]
    if len(computes) != 1:
        raise MissingColumnError(
            "the columns c_ID[k] of one compute pair/gran/local",
            "ENTRIES " + " ".join(columns) if not computes else
            f"columns of computes {', '.join(computes)}", path, line,
            hint="give the column map with the compute ID, e.g. --columns 'ID:id force "
                 "contactPoint', or field by field ('id1=1,id2=2,fx=4,fy=5,fz=6')")
    cid = computes[0]
    position = {int(m.group(2)): k for k, m in enumerate(parsed) if m and m.group(1) == cid}
    if cmap is None:
        n = len(position)
        if n not in AUTO or sorted(position) != list(range(1, n + 1)):
            raise MissingColumnError(
                "6, 9 or 25 columns c_ID[1..N] (compute pair/gran/local with the keywords "
                "'id force', 'id force contactPoint', or none)",
                f"{n} columns of compute {cid}", path, line,
                hint="give the compute's keywords with --columns, e.g. 'id force contactPoint'")
        cmap = ColumnMap(keywords=AUTO[n], text=" ".join(AUTO[n]))
    out = {}
    for name, k in cmap.compute_columns().items():
        if k in position:
            out[name] = position[k]
    missing = [f for f in REQUIRED if f not in out]
    if missing:
        wanted = cmap.compute_columns()
        raise MissingColumnError(
            f"{' '.join(f'c_{cid}[{wanted[f]}]' for f in missing)} ({' '.join(missing)}, "
            f"keywords {cmap.text!r})", "ENTRIES " + " ".join(columns), path, line)
    return out


class FilePieces:
    """Mix-in for a frame read from several file pieces (its ``pieces`` attribute lists
    ``(path, first_line, rows)``): maps a row back to its file and line for error messages."""

    def locate(self, row: int) -> tuple[object, int]:
        for path, first, n in self.pieces:
            if row < n:
                return path, first + row
            row -= n
        raise IndexError(row)

    def where(self) -> str:
        return ", ".join(f"{p} line {first}" for p, first, _ in self.pieces)


@dataclasses.dataclass(eq=False)
class ContactFrame(FilePieces):
    """The particle contacts of one timestep (all processors' files joined).

    Attributes:
        timestep: the timestep.
        ids: ``(m, 2)`` int64 ids of the first and second particle.
        forces: ``(m, 3)`` force on the first particle, dump units.
        points: ``(m, 3)`` contact points, or None if not dumped.
        delta: ``(m,)`` overlaps, or None if not dumped.
        periodic: ``(m,)`` the "periodic" flag, or None.
        pieces: ``(path, first_line, rows)`` of each file piece, in row order.
    """

    timestep: int
    ids: np.ndarray
    forces: np.ndarray
    points: np.ndarray | None
    delta: np.ndarray | None
    periodic: np.ndarray | None
    pieces: list[tuple[object, int, int]]

    @property
    def count(self) -> int:
        return int(self.ids.shape[0])



def contact_frame(timestep: int, blocks: list[tuple[np.ndarray, object, int]],
                  columns: list[str], columns_line: int, header_path, cmap: ColumnMap | None
                  ) -> ContactFrame:
    """Build a :class:`ContactFrame` from data blocks ``(data, path, first_data_line)``."""
    index = resolve(columns, cmap, header_path, columns_line)
    data = np.concatenate([b[0] for b in blocks]) if blocks else np.zeros((0, len(columns)))
    pieces = [(path, first, len(d)) for d, path, first in blocks]

    def col(name):
        return data[:, index[name]]

    ids = np.stack([col("id1"), col("id2")], axis=1)
    bad = np.flatnonzero(np.any(ids != np.round(ids), axis=1))
    if bad.size:
        path, line = ContactFrame(timestep, ids, ids, None, None, None, pieces).locate(bad[0])
        raise DumpFormatError("integer particle ids in the id columns",
                              f"{ids[bad[0]].tolist()}", path, line)
    points = (np.stack([col(c) for c in ("cpx", "cpy", "cpz")], axis=1)
              if all(c in index for c in ("cpx", "cpy", "cpz")) else None)
    return ContactFrame(
        timestep=timestep, ids=ids.astype(np.int64),
        forces=np.stack([col("fx"), col("fy"), col("fz")], axis=1), points=points,
        delta=col("delta") if "delta" in index else None,
        periodic=col("periodic") if "periodic" in index else None, pieces=pieces)


__all__ = ["AUTO", "ColumnMap", "ContactFrame", "DEFAULT_KEYWORDS", "KEYWORD_ORDER",
           "contact_frame", "parse_columns", "resolve"]
