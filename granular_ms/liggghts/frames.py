"""The text layer shared by LIGGGHTS atom and local dumps: files → frames of numbers.

A text dump (plain or ``.gz``) is a sequence of frames, one per dumped timestep::

    ITEM: TIMESTEP
    4000
    ITEM: NUMBER OF ATOMS            (NUMBER OF ENTRIES for ``dump local``)
    343
    ITEM: BOX BOUNDS pp pp pp        (ff, fm, ss, ...: two letters per axis, p = periodic)
    0.000561 0.008439
    0.000561 0.008439
    0.000756 0.008244
    ITEM: ATOMS id type x y z radius (ITEM: ENTRIES c_pgl[1] c_pgl[2] ... for ``dump local``)
    1 1 0.0015218 0.00101505 0.000941619 0.000448592
    ...

One file may hold one frame or many. Under MPI with ``%`` in the dump name every processor
writes its own file; LIGGGHTS 3.8 then writes the header of a ``dump local`` on processor 0
only, so the files of the other processors are bare rows (:class:`Rows`), whose timestep and
columns come from processor 0's file (see :mod:`granular_ms.liggghts.files`).
"""

from __future__ import annotations

import dataclasses
import gzip
import logging
import os
from pathlib import Path

import numpy as np

from granular_ms.liggghts.errors import DumpFormatError, TruncatedDumpError

log = logging.getLogger(__name__)

#: The kinds of frame: ``ITEM: ATOMS`` (atom dumps) and ``ITEM: ENTRIES`` (local dumps).
KINDS = {"ATOMS": "atoms", "ENTRIES": "entries"}
#: Header items that may appear and are skipped (newer dump_modify options).
_SKIPPED_ITEMS = ("UNITS", "TIME")


@dataclasses.dataclass(eq=False)
class Frame:
    """One dumped timestep of one file.

    Attributes:
        path: the file.
        line: line number of its ``ITEM: TIMESTEP``.
        timestep: the timestep.
        kind: ``"atoms"`` or ``"entries"``.
        box: ``(3, 2)`` lo, hi per axis, in the dump's units.
        flags: boundary flags per axis, e.g. ``("pp", "pp", "ff")``.
        columns: column names of the ``ITEM: ATOMS`` / ``ITEM: ENTRIES`` line.
        columns_line: line number of that line (data rows follow it).
        data: ``(count, len(columns))`` values.
    """

    path: Path
    line: int
    timestep: int
    kind: str
    box: np.ndarray
    flags: tuple[str, str, str]
    columns: list[str]
    columns_line: int
    data: np.ndarray

    @property
    def count(self) -> int:
        return int(self.data.shape[0])

    def row_line(self, row: int) -> int:
        """Line number of data row ``row`` (0-based)."""
        return self.columns_line + 1 + int(row)

    @property
    def periodic(self) -> np.ndarray:
        return np.array([f == "pp" for f in self.flags])


@dataclasses.dataclass(eq=False)
class Rows:
    """A file of bare data rows (a per-processor ``dump local`` file of LIGGGHTS, no header)."""

    path: Path
    first_line: int
    lines: list[str]

    def parse(self, columns: list[str], columns_line_hint: str) -> np.ndarray:
        return _parse_rows(self.lines, self.path, self.first_line, columns, columns_line_hint,
                           expected_rows=None)


def open_text(path: str | os.PathLike):
    """Open a dump as text: gzip when it starts with the gzip magic bytes, plain otherwise."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            magic = fh.read(2)
    except OSError as exc:
        raise DumpFormatError("a readable dump file", exc.strerror or str(exc), path) from None
    if magic == b"\x1f\x8b":
        return gzip.open(path, "rt", encoding="ascii", errors="replace")
    return open(path, encoding="ascii", errors="replace")


class _Lines:
    """Numbered lines of a dump, with EOF and broken-gzip handling."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.fh = open_text(path)
        self.lineno = 0
        self._peeked: str | None = None

    def close(self) -> None:
        self.fh.close()

    def _read(self) -> str | None:
        try:
            line = self.fh.readline()
        except (EOFError, gzip.BadGzipFile, OSError) as exc:
            raise TruncatedDumpError("a complete gzip stream", f"a broken one ({exc})", self.path,
                                     self.lineno + 1) from None
        if line == "":
            return None
        return line.rstrip("\r\n")

    def next(self) -> str | None:
        """The next line (None at the end of the file); ``lineno`` is its number."""
        if self._peeked is not None:
            line, self._peeked = self._peeked, None
        else:
            line = self._read()
        if line is not None:
            self.lineno += 1
        return line

    def peek(self) -> str | None:
        if self._peeked is None:
            self._peeked = self._read()
        return self._peeked

    def expect(self, what: str, context: str) -> str:
        line = self.next()
        if line is None:
            raise TruncatedDumpError(what, f"the end of the file ({context})", self.path,
                                     self.lineno + 1)
        return line


def read_file(path: str | os.PathLike) -> list[Frame] | Rows:
    """All frames of a dump file, or its bare rows if it has no header."""
    path = Path(path)
    lines = _Lines(path)
    try:
        first = lines.peek()
        while first is not None and not first.strip():
            lines.next()
            first = lines.peek()
        if first is None:
            raise TruncatedDumpError("ITEM: TIMESTEP", "an empty file", path, 1)
        if not first.startswith("ITEM:"):
            start = lines.lineno + 1
            body = []
            while (line := lines.next()) is not None:
                body.append(line)
            while body and not body[-1].strip():
                body.pop()
            return Rows(path, start, body)
        frames = []
        while True:
            line = lines.next()
            while line is not None and not line.strip():
                line = lines.next()
            if line is None:
                break
            frames.append(_read_frame(lines, line))
        return frames
    finally:
        lines.close()


def _item(line: str, lines: _Lines, name: str) -> str:
    text = line.strip()
    if not text.startswith(f"ITEM: {name}"):
        raise DumpFormatError(f"'ITEM: {name}'", repr(text[:60]), lines.path, lines.lineno)
    return text[len(f"ITEM: {name}"):].strip()


def _int(text: str, what: str, lines: _Lines) -> int:
    try:
        return int(text.strip())
    except ValueError:
        raise DumpFormatError(what, repr(text.strip()[:60]), lines.path, lines.lineno) from None


def _read_frame(lines: _Lines, first: str) -> Frame:
    _item(first, lines, "TIMESTEP")
    start = lines.lineno
    timestep = _int(lines.expect("a timestep", "after ITEM: TIMESTEP"), "an integer timestep", lines)
    line = lines.expect("ITEM: NUMBER OF ATOMS or ENTRIES", f"timestep {timestep}")
    while any(line.strip().startswith(f"ITEM: {s}") for s in _SKIPPED_ITEMS):
        lines.expect("a value", f"timestep {timestep}")
        line = lines.expect("ITEM: NUMBER OF ATOMS or ENTRIES", f"timestep {timestep}")
    text = line.strip()
    if text not in ("ITEM: NUMBER OF ATOMS", "ITEM: NUMBER OF ENTRIES"):
        raise DumpFormatError("'ITEM: NUMBER OF ATOMS' or 'ITEM: NUMBER OF ENTRIES'",
                              repr(text[:60]), lines.path, lines.lineno)
    kind = "atoms" if text.endswith("ATOMS") else "entries"
    count = _int(lines.expect("a count", f"timestep {timestep}"), "an integer count", lines)
    if count < 0:
        raise DumpFormatError("a count >= 0", str(count), lines.path, lines.lineno)
    bounds = _item(lines.expect("ITEM: BOX BOUNDS", f"timestep {timestep}"), lines, "BOX BOUNDS")
    flags = bounds.split()
    if len(flags) != 3 or any(len(f) != 2 for f in flags):
        if len(flags) == 6 and flags[:3] == ["xy", "xz", "yz"]:
            raise DumpFormatError("an orthogonal box ('ITEM: BOX BOUNDS pp pp pp')",
                                  "a triclinic one (xy xz yz), which is not supported",
                                  lines.path, lines.lineno)
        raise DumpFormatError("three boundary flags such as 'pp pp ff'", repr(bounds),
                              lines.path, lines.lineno)
    box = np.empty((3, 2))
    for a in range(3):
        parts = lines.expect(f"the {'xyz'[a]} bounds", f"timestep {timestep}").split()
        try:
            lo, hi = float(parts[0]), float(parts[1])
        except (ValueError, IndexError):
            raise DumpFormatError(f"'{'xyz'[a]}lo {'xyz'[a]}hi'", repr(" ".join(parts)[:60]),
                                  lines.path, lines.lineno) from None
        if not hi > lo:
            raise DumpFormatError(f"{'xyz'[a]}hi > {'xyz'[a]}lo", f"{lo!r} {hi!r}", lines.path,
                                  lines.lineno)
        box[a] = lo, hi
    line = lines.expect("ITEM: ATOMS or ITEM: ENTRIES", f"timestep {timestep}").strip()
    name = "ATOMS" if kind == "atoms" else "ENTRIES"
    columns = _item(line, lines, name).split()
    if not columns:
        raise DumpFormatError(f"column names after 'ITEM: {name}'", "none", lines.path,
                              lines.lineno)
    columns_line = lines.lineno
    rows = []
    for _ in range(count):
        row = lines.next()
        if row is None and rows and len(rows[-1].split()) != len(columns):
            raise TruncatedDumpError(
                f"{len(columns)} values ({' '.join(columns)}) in row {len(rows)} of the "
                f"{count} of timestep {timestep}", f"{len(rows[-1].split())}, then the end of "
                "the file", lines.path, lines.lineno, hint="the file is cut in the middle of a row")
        if row is None or row.startswith("ITEM:"):
            found = "the end of the file" if row is None else repr(row.strip()[:40])
            raise TruncatedDumpError(
                f"{count} rows of timestep {timestep} (header at line {start})",
                f"{len(rows)} rows, then {found}", lines.path,
                lines.lineno + (1 if row is None else 0))
        rows.append(row)
    data = _parse_rows(rows, lines.path, columns_line + 1, columns,
                       f"ITEM: {name} at line {columns_line}", expected_rows=count,
                       at_end=lines.peek() is None)
    return Frame(lines.path, start, timestep, kind, box, tuple(flags), columns, columns_line, data)


def _parse_rows(rows: list[str], path: Path, first_line: int, columns: list[str], header: str,
                expected_rows: int | None, at_end: bool = True) -> np.ndarray:
    ncol = len(columns)
    try:
        flat = np.array(" ".join(rows).split(), dtype=float)
    except ValueError:
        flat = None
    if flat is not None and flat.size == ncol * len(rows):
        if all(len(r.split()) == ncol for r in rows):
            return flat.reshape(len(rows), ncol)
    # something is off: find the first bad row and say what it is
    for k, row in enumerate(rows):
        parts = row.split()
        if len(parts) != ncol:
            last = at_end and k == len(rows) - 1
            cls = TruncatedDumpError if last and len(parts) < ncol else DumpFormatError
            raise cls(f"{ncol} values ({' '.join(columns)}; {header})", f"{len(parts)}",
                      path, first_line + k,
                      hint="the file is cut in the middle of a row" if cls is TruncatedDumpError
                      else "")
        for c, value in enumerate(parts):
            try:
                float(value)
            except ValueError:
                raise DumpFormatError(f"a number in column {columns[c]!r}", repr(value), path,
                                      first_line + k) from None
    raise DumpFormatError(f"{ncol} values per row", "rows of different lengths", path, first_line)


__all__ = ["Frame", "KINDS", "Rows", "open_text", "read_file"]
