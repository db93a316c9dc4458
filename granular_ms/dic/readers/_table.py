"""Delimited text tables with line numbers: the common parser under every DIC reader.

A table is a header line of column names followed by rows of numbers. Lines that are empty are
skipped; with ``comments=True`` so are lines starting with ``#`` (the header is then the first
other line), otherwise the header is the first non-empty line and a leading ``#`` on it is
dropped (``numpy.savetxt`` writes ``# NodeNumber...`` when called with its default comment
prefix). Fields are split on tabs, commas or runs of white space, whichever the header uses.
``nan`` fields parse as NaN; a field that is not a number, or a row with the wrong number of
fields, is an error that names the file, line and column.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granular_ms.dic.errors import DicError, where


@dataclass(frozen=True)
class Table:
    """Columns of a text table.

    Attributes:
        path: the file.
        names: column names as written, in file order.
        data: values, shape ``(num_rows, num_columns)``.
        lines: 1-based line number of each row, shape ``(num_rows,)``.
        header_line: line number of the header.
    """

    path: Path
    names: tuple[str, ...]
    data: np.ndarray
    lines: np.ndarray
    header_line: int

    def index(self, name: str) -> int:
        """Position of column ``name`` (case-insensitive)."""
        key = name.lower()
        for i, n in enumerate(self.names):
            if n.lower() == key:
                return i
        raise KeyError(name)

    def has(self, name: str) -> bool:
        return name.lower() in {n.lower() for n in self.names}

    def column(self, name: str) -> np.ndarray:
        return self.data[:, self.index(name)]

    def first_nonfinite(self, names) -> tuple[int, str] | None:
        """``(line, column)`` of the first NaN/inf among the columns ``names``, or None."""
        idx = [self.index(n) for n in names]
        bad = ~np.isfinite(self.data[:, idx])
        if not bad.any():
            return None
        row, col = np.argwhere(bad)[0]
        return int(self.lines[row]), self.names[idx[col]]


def _split(line: str, delimiter: str | None) -> list[str]:
    return [f.strip() for f in line.split(delimiter)] if delimiter else line.split()


def _delimiter(header: str) -> str | None:
    if "\t" in header:
        return "\t"
    if "," in header:
        return ","
    return None


def header_names(path: str | Path, *, comments: bool) -> tuple[tuple[str, ...], int]:
    """The column names of a table and the header's line number (reads only the top)."""
    path = Path(path)
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            for lineno, line in enumerate(fh, start=1):
                text = line.strip()
                if not text or (comments and text.startswith("#")):
                    continue
                if text.startswith("#"):
                    text = text.lstrip("#").strip()
                names = tuple(n for n in _split(text, _delimiter(text)) if n != "")
                return names, lineno
    except OSError as exc:
        raise DicError(f"{path}: cannot read ({exc.strerror})") from None
    raise DicError(f"{path}: empty file (no header line)")


def read_table(path: str | Path, *, comments: bool) -> Table:
    """Parse ``path`` (see the module docstring)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise DicError(f"{path}: cannot read ({exc.strerror})") from None
    rows: list[str] = []
    lines: list[int] = []
    names: tuple[str, ...] | None = None
    header_line = 0
    delimiter = None
    for lineno, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or (comments and stripped.startswith("#")):
            continue
        if names is None:
            head = stripped.lstrip("#").strip()
            delimiter = _delimiter(head)
            names = tuple(_split(head, delimiter))
            header_line = lineno
            if any(n == "" for n in names):
                raise DicError(f"{where(path, lineno)}: empty column name in the header")
            continue
        rows.append(line)
        lines.append(lineno)
    if names is None:
        raise DicError(f"{path}: empty file (no header line)")
    if not rows:
        raise DicError(f"{path}: no data rows after the header (line {header_line})")
    ncol = len(names)
    try:
        data = np.loadtxt(io.StringIO("\n".join(rows)), delimiter=delimiter, ndmin=2,
                          dtype=float, comments=None)
        if data.shape[1] != ncol:
            raise ValueError("column count")
    except ValueError:
        _locate_error(path, rows, lines, names, delimiter)
        raise  # pragma: no cover - _locate_error always raises
    return Table(path, names, data, np.asarray(lines, dtype=np.int64), header_line)


def _locate_error(path, rows, lines, names, delimiter) -> None:
    """Find the first malformed row and raise a :class:`DicError` naming it."""
    for line, lineno in zip(rows, lines):
        fields = _split(line.strip(), delimiter)
        if len(fields) != len(names):
            raise DicError(f"{where(path, lineno)}: expected {len(names)} fields "
                           f"({', '.join(names)}), found {len(fields)}")
        for name, field in zip(names, fields):
            try:
                float(field)
            except ValueError:
                raise DicError(f"{where(path, lineno)}: column {name!r} is not a number: "
                               f"{field!r}") from None
    raise DicError(f"{path}: could not parse the table")  # pragma: no cover


def resolve_columns(table_names, known: dict[str, str], path, header_line, *, strict: bool,
                    fmt: str) -> dict[str, str]:
    """Map the header's names onto canonical keys with ``known`` (lower-case name → key).

    Unknown names are an error when ``strict`` (listing what the format accepts), otherwise
    ignored. Returns key → name as written. A key given twice (e.g. ``Zdisp`` and ``F14``) is
    an error.
    """
    out: dict[str, str] = {}
    unknown = []
    for name in table_names:
        key = known.get(name.lower())
        if key is None:
            unknown.append(name)
            continue
        if key in out:
            raise DicError(f"{where(path, header_line)}: columns {out[key]!r} and {name!r} "
                           f"both give {key!r} ({fmt} header)")
        out[key] = name
    if unknown and strict:
        accepted = ", ".join(sorted(set(known.values())))
        raise DicError(f"{where(path, header_line)}: unknown column(s) {', '.join(map(repr, unknown))} "
                       f"in a {fmt} header; accepted quantities: {accepted} (read with strict=False "
                       "to ignore unknown columns)")
    return out
