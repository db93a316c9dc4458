"""Errors of the LIGGGHTS dump readers: each names the file and line, "expected X, found Y".

All are :class:`~granular_ms.micro.snapshot.SnapshotError` (a ``ValueError``), so that callers
that handle malformed grain-scale data handle malformed dumps too.
"""

from __future__ import annotations

from granular_ms.micro.snapshot import SnapshotError


class DumpError(SnapshotError):
    """A LIGGGHTS dump cannot be used. ``path`` and ``line`` (1-based) say where, when known."""

    def __init__(self, expected: str, found: str, path=None, line: int | None = None,
                 hint: str = "") -> None:
        self.expected, self.found, self.path, self.line = expected, found, path, line
        where = ""
        if path is not None:
            where = f" in {path}" + (f" line {line}" if line is not None else "")
        super().__init__(f"expected {expected}, found {found}{where}" + (f"; {hint}" if hint else ""))


class DumpFormatError(DumpError):
    """A line that does not follow the dump format (a bad ITEM, a field that is no number...)."""


class TruncatedDumpError(DumpError):
    """A dump ends before the rows its header announces (a cut file, a broken gzip stream)."""


class MissingColumnError(DumpError):
    """A column the reader needs (an id, a coordinate, a force component) is not in the dump."""


class TimestepMismatchError(DumpError):
    """A timestep is in the atom dumps and not in the contact dumps, or the other way round."""


class UnknownIdError(DumpError):
    """A contact names a particle id that no atom dump holds at that timestep."""


class CountMismatchError(DumpError):
    """Counts that must agree do not: atoms per timestep, duplicated ids, per-processor files."""


__all__ = [
    "CountMismatchError",
    "DumpError",
    "DumpFormatError",
    "MissingColumnError",
    "TimestepMismatchError",
    "TruncatedDumpError",
    "UnknownIdError",
]
