"""spam TSV displacement fields (spam-ldic, spam-pixelSearch, and the older header names).

spam (the Software for Practical Analysis of Materials) writes a regular-grid correlation result
as a tab-separated table, one row per node, with a header line of column names (possibly
prefixed ``#``). Coordinates and displacements are in **voxels** and in **Z, Y, X** order (Z is
the scan's rotation axis, the specimen axis here); ``NodeNumber`` counts from 0. Columns are
found *by name* (case-insensitive), never by position. Accepted names:

===================  ==============================================  ========================
quantity             current names (spam-ldic, spam-pixelSearch)     older names
===================  ==============================================  ========================
node number          ``NodeNumber``                                  ``NodeNumber``
position             ``Zpos Ypos Xpos``                              ``Zpos Ypos Xpos``
displacement         ``Zdisp Ydisp Xdisp``                           ``F14 F24 F34`` (or Zdisp…)
deformation F        ``Fzz Fzy Fzx Fyz Fyy Fyx Fxz Fxy Fxx``         ``F11 F12 F13 … F33``
status               ``returnStatus``                                ``SubPixReturnStat``
convergence          ``deltaPhiNorm iterations error``               ``SubPixDeltaFnorm``,
                                                                     ``SubPixDeltaPhiNorm``,
                                                                     ``SubPixIterations``,
                                                                     ``SubPixError``
pixel-search CC      ``pixelSearchCC``, ``PSCC``                     ``PixelSearchCC``
other                ``LabelDilate``, ``mergeSource``
===================  ==============================================  ========================

F columns are accepted and ignored: strains come from the node displacements (Eq. 3.1), as in
the paper. A ``Label`` column (discrete DIC, one row per grain) is refused: it is not a grid.

Variants recognised: ``spam-old`` (any older name), ``spam-ldic`` (current names with
``deltaPhiNorm`` or ``iterations``), ``spam-pixelSearch`` (current names, neither of those).

Status filter: spam's ``returnStatus`` is 2 for a converged local correlation, 1 when the
iteration limit was hit, ≤ 0 for failures (diverged, singular, out of the mask...). A node is
good when ``returnStatus >= min_status``; the default is 2 (DESIGN §8: returnStatus < 2 is bad)
for spam-ldic and old files and 1 for spam-pixelSearch results, where spam marks searched nodes
with 1. ``min_cc`` (optional) also requires the pixel-search CC to reach that value. A file
without a status column has every node good (a warning says so). Displacements may be NaN at bad
nodes (spam writes NaN where it did not correlate); at a good node NaN is an error.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from granular_ms.dic.errors import DicError, where
from granular_ms.dic.readers._table import read_table, resolve_columns
from granular_ms.dic.readers.base import NodeField, voxel_size_of, zyx_to_xyz

log = logging.getLogger(__name__)

_CURRENT = {
    "nodenumber": "node", "zpos": "zpos", "ypos": "ypos", "xpos": "xpos",
    "zdisp": "zdisp", "ydisp": "ydisp", "xdisp": "xdisp",
    "returnstatus": "status", "deltaphinorm": "deltaPhiNorm", "iterations": "iterations",
    "error": "error", "pixelsearchcc": "cc", "pscc": "cc", "labeldilate": "labelDilate",
    "mergesource": "mergeSource",
    **{f"f{a}{b}": f"F{a}{b}" for a in "zyx" for b in "zyx"},
}
_OLD = {
    "f14": "zdisp", "f24": "ydisp", "f34": "xdisp",
    "subpixreturnstat": "status", "subpixdeltafnorm": "deltaPhiNorm",
    "subpixdeltaphinorm": "deltaPhiNorm", "subpixiterations": "iterations",
    "subpixerror": "error",
    **{f"f{i}{j}": f"F{'zyx'[i - 1]}{'zyx'[j - 1]}" for i in (1, 2, 3) for j in (1, 2, 3)},
}
KNOWN = {**_CURRENT, **_OLD}
#: Names that only older spam versions (and TomoWarp2 sub-pixel output) write.
OLD_NAMES = frozenset(_OLD) - frozenset(_CURRENT)


def looks_like(names) -> bool:
    """Does a header name the columns of a spam grid file?"""
    lower = {n.lower() for n in names}
    return {"zpos", "ypos", "xpos"} <= lower and bool(lower & {"returnstatus", "subpixreturnstat",
                                                               "fzz", "f11", "f14"})


def variant(names) -> str:
    lower = {n.lower() for n in names}
    if lower & OLD_NAMES:
        return "spam-old"
    if lower & {"deltaphinorm", "iterations"}:
        return "spam-ldic"
    return "spam-pixelSearch"


def read(path: str | Path, *, voxel_size: float | None = None, min_status: float | None = None,
         min_cc: float | None = None, strict: bool = True) -> NodeField:
    """Read a spam TSV grid result; positions and displacements come back in m, x y z order."""
    path = Path(path)
    table = read_table(path, comments=False)
    if table.has("Label"):
        raise DicError(f"{where(path, table.header_line)}: a 'Label' column means a discrete "
                       "(per-grain) spam result, which is not a regular grid; this reader takes "
                       "spam-ldic / spam-pixelSearch grid results")
    cols = resolve_columns(table.names, KNOWN, path, table.header_line, strict=strict,
                           fmt="spam TSV")
    missing = [k for k in ("zpos", "ypos", "xpos", "zdisp", "ydisp", "xdisp") if k not in cols]
    if missing:
        raise DicError(f"{where(path, table.header_line)}: spam TSV header lacks "
                       f"{', '.join(missing)} (found {', '.join(table.names)})")
    fmt = variant(table.names)
    vs = voxel_size_of(voxel_size, path, "spam TSV")
    if min_status is None:
        min_status = 1.0 if fmt == "spam-pixelSearch" else 2.0
    pos = np.column_stack([table.column(cols[k]) for k in ("zpos", "ypos", "xpos")])
    disp = np.column_stack([table.column(cols[k]) for k in ("zdisp", "ydisp", "xdisp")])
    n = pos.shape[0]
    status = table.column(cols["status"]) if "status" in cols else None
    if status is None:
        log.warning("%s: no returnStatus column; every node is taken as good", path)
        good = np.ones(n, dtype=bool)
    else:
        bad_status = ~np.isfinite(status)
        if bad_status.any():
            line = int(table.lines[np.argmax(bad_status)])
            raise DicError(f"{where(path, line)}: column {cols['status']!r} is not a number")
        good = status >= float(min_status)
    if min_cc is not None:
        if "cc" not in cols:
            raise DicError(f"{path}: min_cc given but the file has no pixelSearchCC column")
        good &= np.nan_to_num(table.column(cols["cc"]), nan=-np.inf) >= float(min_cc)
    if "node" in cols:
        node = table.column(cols["node"])
        _, first, counts = np.unique(node, return_index=True, return_counts=True)
        if np.any(counts > 1):
            dup = int(first[np.argmax(counts > 1)])
            rows = np.flatnonzero(node == node[dup])
            raise DicError(f"{where(path, int(table.lines[rows[1]]))}: NodeNumber {node[dup]:g} "
                           f"already given at line {int(table.lines[rows[0]])}")
    info = {"voxel_size": vs, "min_status": float(min_status), "min_cc": min_cc,
            "columns": list(table.names)}
    return NodeField(path, fmt, zyx_to_xyz(pos) * vs, zyx_to_xyz(disp) * vs, good,
                     table.lines, status, info)
