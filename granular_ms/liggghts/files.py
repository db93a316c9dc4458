"""Which files make up a dump: glob patterns, per-processor files, frames grouped by timestep.

A pattern is a shell glob; LIGGGHTS' own wildcards are accepted as they are (``*`` for the
timestep, ``%`` for the processor, both read as ``*``), so ``--atoms 'post/atoms_%_*.dump'``
takes every file LIGGGHTS wrote for ``dump ... post/atoms_%_*.dump``. Files are sorted by
name with numbers compared as numbers; frames are grouped by their TIMESTEP item, whatever the
file they are in, so a timestep split over processor files is joined.

LIGGGHTS 3.8 writes the header of a per-processor ``dump local`` on processor 0 only: the other
processors' files are bare rows. Such a file gets the timestep and columns of processor 0's
file of the same name (the same name with one number replaced by 0), which must then hold a
single frame — with several timesteps in one file the bare rows cannot be assigned to them, so
put ``*`` in the dump name.
"""

from __future__ import annotations

import glob
import logging
import os
import re
from collections.abc import Iterable
from pathlib import Path

from granular_ms.liggghts.errors import CountMismatchError, DumpFormatError, TruncatedDumpError
from granular_ms.liggghts.frames import Frame, Rows, read_file

log = logging.getLogger(__name__)

_DIGITS = re.compile(r"(\d+)")


def natural_key(path: Path) -> list:
    return [int(t) if t.isdigit() else t for t in _DIGITS.split(str(path))]


def expand(patterns: str | os.PathLike | Iterable[str | os.PathLike], what: str = "dump"
           ) -> list[Path]:
    """Files matching one or more patterns (``%`` read as ``*``), in natural order, each once."""
    if isinstance(patterns, (str, os.PathLike)):
        patterns = [patterns]
    found: dict[str, Path] = {}
    for pattern in patterns:
        text = str(pattern).replace("%", "*")
        matches = [Path(p) for p in glob.glob(text)] if any(c in text for c in "*?[") else (
            [Path(text)] if Path(text).exists() else [])
        matches = [p for p in matches if p.is_file()]
        if not matches:
            raise DumpFormatError(f"{what} files matching {str(pattern)!r}", "none",
                                  hint="check the path and quote the pattern for the shell")
        for p in matches:
            found.setdefault(str(p), p)
    return sorted(found.values(), key=natural_key)


def _owner(rows: Rows, headed: dict[Path, list[Frame]]) -> Path:
    """Processor 0's file for a per-processor file without header."""
    tokens = _DIGITS.split(rows.path.name)
    candidates = []
    for path in headed:
        if path.parent != rows.path.parent:
            continue
        other = _DIGITS.split(path.name)
        if len(other) != len(tokens):
            continue
        diff = [k for k, (a, b) in enumerate(zip(tokens, other)) if a != b]
        if len(diff) == 1 and diff[0] % 2 == 1 and int(other[diff[0]]) == 0:
            candidates.append(path)
    if len(candidates) != 1:
        raise DumpFormatError(
            "'ITEM: TIMESTEP' (or a processor-0 file of the same name with its header)",
            repr(rows.lines[0][:60]) if rows.lines else "an empty file", rows.path,
            rows.first_line,
            hint="LIGGGHTS writes the header of a per-processor dump local on processor 0 "
                 "only; pass processor 0's file too" if not candidates else
                 f"several candidates: {', '.join(map(str, candidates))}")
    return candidates[0]


def grouped_frames(paths: list[Path], kind: str) -> dict[int, list[tuple[Frame, object]]]:
    """Timestep → its pieces ``(header_frame, data_source)``.

    ``data_source`` is the frame itself, or a :class:`Rows` of another processor's file
    (local dumps) that shares the header frame. ``kind`` is ``"atoms"`` or ``"entries"``.
    """
    headed: dict[Path, list[Frame]] = {}
    bare: list[Rows] = []
    for path in paths:
        result = read_file(path)
        if isinstance(result, Rows):
            bare.append(result)
            continue
        for f in result:
            if f.kind != kind:
                expected = "ITEM: NUMBER OF ATOMS (an atom dump)" if kind == "atoms" else \
                    "ITEM: NUMBER OF ENTRIES (a local dump)"
                found = "a local dump" if f.kind == "entries" else "an atom dump"
                raise DumpFormatError(expected, found, f.path, f.line + 2)
        seen: dict[int, Frame] = {}
        for f in result:
            if f.timestep in seen:
                raise CountMismatchError(f"timestep {f.timestep} once in the file",
                                         f"it again (first at line {seen[f.timestep].line})",
                                         f.path, f.line)
            seen[f.timestep] = f
        headed[path] = result
    groups: dict[int, list[tuple[Frame, object]]] = {}
    for frames in headed.values():
        for f in frames:
            groups.setdefault(f.timestep, []).append((f, f))
    for rows in bare:
        if kind == "atoms":
            raise DumpFormatError("'ITEM: TIMESTEP' at the start of an atom dump",
                                  repr(rows.lines[0][:60]) if rows.lines else "nothing",
                                  rows.path, rows.first_line)
        owner = _owner(rows, headed)
        frames = headed[owner]
        if len(frames) != 1:
            raise DumpFormatError(
                f"processor 0's file {owner} to hold one timestep", f"{len(frames)} timesteps",
                rows.path, rows.first_line,
                hint="the other processors' files of a LIGGGHTS dump local have no headers, so "
                     "their rows cannot be assigned to timesteps; put '*' in the dump name")
        header = frames[0]
        if rows.lines and rows.lines[0].startswith("ITEM:"):  # pragma: no cover - guarded above
            raise TruncatedDumpError("data rows", "a header", rows.path, rows.first_line)
        groups[header.timestep].append((header, rows))
        log.debug("%s: %d bare rows joined to timestep %d of %s", rows.path, len(rows.lines),
                  header.timestep, owner)
    return dict(sorted(groups.items()))


__all__ = ["expand", "grouped_frames", "natural_key"]
