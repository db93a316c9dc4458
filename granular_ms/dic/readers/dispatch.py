"""Pick a reader by the header of the file (or by name) and call it."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from granular_ms.dic.errors import DicError, where
from granular_ms.dic.readers import plaincsv, spam, tomowarp
from granular_ms.dic.readers._table import header_names
from granular_ms.dic.readers.base import NodeField

#: Reader of each format name: ``read(path, **options) -> NodeField``.
FORMATS: dict[str, Callable[..., NodeField]] = {
    "spam": spam.read,
    "tomowarp2": tomowarp.read,
    "csv": plaincsv.read,
}


def detect_format(path: str | Path) -> str:
    """Format name from the header line: spam, tomowarp2 or csv."""
    path = Path(path)
    names, line = header_names(path, comments=False)
    if spam.looks_like(names):
        return "spam"
    if tomowarp.looks_like(names):
        return "tomowarp2"
    csv_names, _ = header_names(path, comments=True)
    if plaincsv.looks_like(csv_names):
        return "csv"
    raise DicError(f"{where(path, line)}: unknown header {' '.join(names)[:200]!r}: not a spam "
                   "TSV (NodeNumber Zpos Ypos Xpos ... Zdisp Ydisp Xdisp ... returnStatus), "
                   "TomoWarp2 TSV (NodeNumber Zpos Ypos Xpos Zdisp Ydisp Xdisp ... CC Error) or "
                   "plain CSV (x, y, z, ux, uy, uz)")


def read_field(path: str | Path, format: str | None = None, *, voxel_size: float | None = None,
               min_status: float | None = None, min_cc: float | None = None,
               strict: bool = True) -> NodeField:
    """Read one displacement field; ``format`` None means detect it from the header.

    ``voxel_size`` (m per voxel) is needed by the voxel formats (spam, TomoWarp2). The good
    nodes follow each format's own rule: spam by the kind of file (spam-ldic returnStatus 2,
    spam-pixelSearch 1, ``min_status`` lowering the bar within the kind), TomoWarp2 by
    ``Error == 0``, CSV by its ``valid`` column; ``min_cc`` applies to the correlation
    coefficient of spam pixel searches and TomoWarp2. See docs/dic-formats.md.
    """
    path = Path(path)
    fmt = format or detect_format(path)
    if fmt not in FORMATS:
        raise DicError(f"{path}: unknown DIC format {fmt!r}; known: {', '.join(sorted(FORMATS))}")
    if fmt == "spam":
        return spam.read(path, voxel_size=voxel_size, min_status=min_status, min_cc=min_cc,
                         strict=strict)
    if fmt == "tomowarp2":
        if min_status is not None:
            raise DicError(f"{path}: min_status applies to spam returnStatus; TomoWarp2 files "
                           "use Error == 0 (and min_cc)")
        return tomowarp.read(path, voxel_size=voxel_size, min_cc=min_cc, strict=strict)
    return plaincsv.read(path, strict=strict)
