"""Plain CSV displacement fields: ``x, y, z, ux, uy, uz`` in metres.

Comma-separated, one node per row, after a header line naming the columns (any order,
case-insensitive); lines starting with ``#`` are comments. Optional column ``valid`` (1 = good,
0 = bad, as a status filter). Coordinates are the node positions in the reference configuration
of the increment (or of the test, for total fields); x, y, z with z the specimen axis. No voxel
size is applied: the file is in metres.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from granular_ms.dic.errors import DicError, where
from granular_ms.dic.readers._table import read_table, resolve_columns
from granular_ms.dic.readers.base import NodeField

COLUMNS = ("x", "y", "z", "ux", "uy", "uz")
KNOWN = {**{c: c for c in COLUMNS}, "valid": "valid"}


def looks_like(names) -> bool:
    return set(COLUMNS) <= {n.lower() for n in names}


def read(path: str | Path, *, strict: bool = True, **_ignored) -> NodeField:
    """Read a plain CSV field (``voxel_size`` and status options do not apply and are ignored)."""
    path = Path(path)
    table = read_table(path, comments=True)
    cols = resolve_columns(table.names, KNOWN, path, table.header_line, strict=strict,
                           fmt="plain CSV")
    missing = [c for c in COLUMNS if c not in cols]
    if missing:
        raise DicError(f"{where(path, table.header_line)}: plain CSV header lacks "
                       f"{', '.join(missing)}; expected columns x, y, z, ux, uy, uz (m)")
    pos = np.column_stack([table.column(cols[c]) for c in COLUMNS[:3]])
    disp = np.column_stack([table.column(cols[c]) for c in COLUMNS[3:]])
    good = np.ones(pos.shape[0], dtype=bool)
    status = None
    if "valid" in cols:
        status = table.column(cols["valid"])
        bad = ~np.isin(status, (0.0, 1.0))
        if bad.any():
            line = int(table.lines[np.argmax(bad)])
            raise DicError(f"{where(path, line)}: column 'valid' must be 0 or 1, found "
                           f"{status[np.argmax(bad)]:g}")
        good = status == 1.0
    return NodeField(path, "csv", pos, disp, good, table.lines, status,
                     {"columns": list(table.names)})
