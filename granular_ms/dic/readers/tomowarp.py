"""TomoWarp2 TSV displacement fields.

TomoWarp2 writes its kinematics as a tab-separated table with a header line; columns are found
by name (case-insensitive). Like spam it uses **voxels** and **Z, Y, X** order. Accepted names:

- ``NodeNumber``; ``Zpos Ypos Xpos`` (required); ``Zdisp Ydisp Xdisp`` (required);
- ``Zrot Yrot Xrot`` (rotation of the correlation window, ignored);
- ``CC`` (normalised correlation coefficient), ``Error`` (TomoWarp2's error code per node).

A node is good when ``Error == 0`` (TomoWarp2 sets a non-zero code where the correlation failed
or the window left the image) and, if ``min_cc`` is given, ``CC >= min_cc``. Files after
TomoWarp2's sub-pixel step with ``SubPixReturnStat`` columns are read by the spam reader (older
spam headers), which shares those names.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from granular_ms.dic.errors import DicError, where
from granular_ms.dic.readers._table import read_table, resolve_columns
from granular_ms.dic.readers.base import NodeField, voxel_size_of, zyx_to_xyz

KNOWN = {
    "nodenumber": "node", "zpos": "zpos", "ypos": "ypos", "xpos": "xpos",
    "zdisp": "zdisp", "ydisp": "ydisp", "xdisp": "xdisp",
    "zrot": "zrot", "yrot": "yrot", "xrot": "xrot", "cc": "cc", "error": "error",
}


def looks_like(names) -> bool:
    lower = {n.lower() for n in names}
    return ({"zpos", "ypos", "xpos", "zdisp"} <= lower and bool(lower & {"cc", "error"})
            and not lower & {"returnstatus", "subpixreturnstat"})


def read(path: str | Path, *, voxel_size: float | None = None, min_cc: float | None = None,
         strict: bool = True) -> NodeField:
    """Read a TomoWarp2 kinematics TSV; positions and displacements in m, x y z order."""
    path = Path(path)
    table = read_table(path, comments=False)
    cols = resolve_columns(table.names, KNOWN, path, table.header_line, strict=strict,
                           fmt="TomoWarp2 TSV")
    missing = [k for k in ("zpos", "ypos", "xpos", "zdisp", "ydisp", "xdisp") if k not in cols]
    if missing:
        raise DicError(f"{where(path, table.header_line)}: TomoWarp2 header lacks "
                       f"{', '.join(missing)} (found {', '.join(table.names)})")
    vs = voxel_size_of(voxel_size, path, "TomoWarp2 TSV")
    pos = np.column_stack([table.column(cols[k]) for k in ("zpos", "ypos", "xpos")])
    disp = np.column_stack([table.column(cols[k]) for k in ("zdisp", "ydisp", "xdisp")])
    good = np.ones(pos.shape[0], dtype=bool)
    status = None
    if "error" in cols:
        status = table.column(cols["error"])
        good &= status == 0
    if min_cc is not None:
        if "cc" not in cols:
            raise DicError(f"{path}: min_cc given but the file has no CC column")
        good &= np.nan_to_num(table.column(cols["cc"]), nan=-np.inf) >= float(min_cc)
    info = {"voxel_size": vs, "status_rule": "Error == 0", "min_cc": min_cc,
            "columns": list(table.names)}
    return NodeField(path, "tomowarp2", zyx_to_xyz(pos) * vs, zyx_to_xyz(disp) * vs, good,
                     table.lines, status, info)
