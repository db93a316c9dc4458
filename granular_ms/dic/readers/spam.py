"""spam TSV displacement fields: spam-ldic, spam-pixelSearch and the older header names.

spam (the Software for Practical Analysis of Materials) writes a regular-grid correlation result
as a tab-separated table, one row per node, under a header line of column names. What spam 0.9.1
itself writes (and this reader relies on):

- no ``#`` before the header (a ``#``-prefixed header, as ``numpy.savetxt`` writes by default,
  is accepted too);
- every value a 7-decimal float, the node number and the status included (``-5.0000000``);
  ``nan`` for the displacements of a node that was not measured, ``inf`` for its error;
- rows with Z slowest and X fastest; coordinates and displacements in **voxels**, in **Z, Y, X**
  order (Z is the scan's rotation axis, the specimen axis here); ``NodeNumber`` from 0.

Columns are found *by name* (case-insensitive), never by position. Accepted names:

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
A file of one row is refused too: that is spam-reg's registration (one Φ for the whole image,
written with ``NodeNumber`` 1), not a displacement field.

Kind of file, and which nodes are good (``returnStatus`` is compared as an exact number):

- ``spam-ldic`` — current names without a pixel-search CC column (spam-ldic writes
  ``... error iterations returnStatus deltaPhiNorm``). Good: ``returnStatus == 2``
  (converged). 1 is the iteration limit, −1…−4 failures, −5 a window skipped (grey level or
  mask), −7 a node skipped because its initial guess (from a pixel-search file) was NaN.
- ``spam-pixelSearch`` — current names with ``pixelSearchCC`` (spam-pixelSearch writes
  ``... pixelSearchCC returnStatus error deltaPhiNorm iterations``; its ``iterations`` and
  ``deltaPhiNorm`` are filler, always 1, so they tell nothing). Good: ``returnStatus == 1``
  (searched); −5 is a skipped window. spam-pixelSearch never writes 2. spam's field tools
  (spam-filterPhiField, spam-passPhiField, spam-mergePhis) write the same header, carrying
  over the statuses of the field they were given (the nodes they correct or interpolate get
  1), so a file with this header that holds a status 2 carries an ldic result: it is read as
  ``spam-ldic``, with the ldic rule.
- ``spam-old`` — any older name (``SubPix…``, ``F11…``): the ldic rule.

``min_status`` (the data set's option) lowers the bar within the kind: a node is good when
``min_status <= returnStatus <= best``, with best 2 for ldic and 1 for pixel search; so
``min_status = 1`` also takes ldic nodes that stopped at the iteration limit. It must lie
between 1 and the kind's best: statuses ≤ 0 never carry a measurement. ``min_cc`` (optional)
also requires the pixel-search CC to reach that value. A file without a status column has
every node good (a warning says so). Displacements are ``nan`` at nodes spam did not measure;
such nodes must have a bad status (a ``nan`` at a node whose status says good is an error).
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


#: The best (good) returnStatus of each kind of file.
BEST_STATUS = {"spam-ldic": 2.0, "spam-old": 2.0, "spam-pixelSearch": 1.0}
_CC_NAMES = frozenset({"pixelsearchcc", "pscc"})


def looks_like(names) -> bool:
    """Does a header name the columns of a spam grid file?"""
    lower = {n.lower() for n in names}
    return {"zpos", "ypos", "xpos"} <= lower and bool(lower & {"returnstatus", "subpixreturnstat",
                                                               "fzz", "f11", "f14"})


def variant(names, status: np.ndarray | None = None) -> str:
    """Kind of spam file from its header (and, for the Phi-field header, its statuses).

    ``spam-old`` for any older name; ``spam-pixelSearch`` for current names with a pixel-search
    CC column, unless ``status`` holds a 2, which spam-pixelSearch never writes (then the file
    is an ldic result in spam's Phi-field header); ``spam-ldic`` otherwise.
    """
    lower = {n.lower() for n in names}
    if lower & OLD_NAMES:
        return "spam-old"
    if lower & _CC_NAMES:
        if status is not None and np.any(status == BEST_STATUS["spam-ldic"]):
            return "spam-ldic"
        return "spam-pixelSearch"
    return "spam-ldic"


def status_window(fmt: str, min_status, path) -> tuple[float, float]:
    """``(lowest, best)`` returnStatus of a good node of kind ``fmt`` (see the module doc)."""
    best = BEST_STATUS[fmt]
    if min_status is None:
        return best, best
    try:
        low = float(min_status)
    except (TypeError, ValueError):
        raise DicError(f"{path}: min_status must be a number, found {min_status!r}") from None
    if not 1.0 <= low <= best:
        allowed = "1 or 2" if best == 2.0 else "1"
        raise DicError(f"{path}: min_status {low:g} (the data set's 'min_status', or "
                       f"--min-status) does not fit a {fmt} file, whose good nodes have "
                       f"returnStatus {best:g}; allowed: {allowed} (statuses <= 0 are failed or "
                       "skipped nodes)")
    return low, best


def _status_column(table, name: str, path) -> np.ndarray:
    """The status column, checked: finite integer codes (spam writes them as floats)."""
    status = table.column(name)
    bad = ~np.isfinite(status) | (status != np.round(status))
    if bad.any():
        row = int(np.argmax(bad))
        raise DicError(f"{where(path, int(table.lines[row]))}: column {name!r} is not an "
                       f"integer status code: {status[row]!r}")
    return status


def _refuse_registration(table, cols, path) -> None:
    """spam-reg writes one row (NodeNumber 1): one Φ for the image, not a grid field."""
    if table.data.shape[0] != 1:
        return
    node = f" (NodeNumber {table.column(cols['node'])[0]:g})" if "node" in cols else ""
    raise DicError(f"{where(path, int(table.lines[0]))}: a single row{node}: this is a spam-reg "
                   "registration (one deformation for the whole image), not a displacement "
                   "field on a grid; give the stage's spam-ldic or spam-pixelSearch result")


def _check_node_numbers(table, cols, path) -> None:
    if "node" not in cols:
        return
    node = table.column(cols["node"])
    _, first, counts = np.unique(node, return_index=True, return_counts=True)
    if np.any(counts > 1):
        dup = int(first[np.argmax(counts > 1)])
        rows = np.flatnonzero(node == node[dup])
        raise DicError(f"{where(path, int(table.lines[rows[1]]))}: NodeNumber {node[dup]:g} "
                       f"already given at line {int(table.lines[rows[0]])}")


def read(path: str | Path, *, voxel_size: float | None = None, min_status: float | None = None,
         min_cc: float | None = None, strict: bool = True) -> NodeField:
    """Read a spam TSV grid result; positions and displacements come back in m, x y z order.

    Args:
        voxel_size: m per voxel.
        min_status: lowest returnStatus taken as good, within the kind's rule (module doc);
            None: the kind's own rule (ldic 2, pixel search 1).
        min_cc: lowest pixel-search CC taken as good (needs a pixelSearchCC column).
        strict: unknown columns are an error (else ignored).
    """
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
    _refuse_registration(table, cols, path)
    vs = voxel_size_of(voxel_size, path, "spam TSV")
    pos = np.column_stack([table.column(cols[k]) for k in ("zpos", "ypos", "xpos")])
    disp = np.column_stack([table.column(cols[k]) for k in ("zdisp", "ydisp", "xdisp")])
    n = pos.shape[0]
    status = _status_column(table, cols["status"], path) if "status" in cols else None
    fmt = variant(table.names, status)
    low, best = status_window(fmt, min_status, path)
    if status is None:
        log.warning("%s: no returnStatus column; every node is taken as good", path)
        good = np.ones(n, dtype=bool)
    else:
        good = (status >= low) & (status <= best)
    if min_cc is not None:
        if "cc" not in cols:
            raise DicError(f"{path}: min_cc given but the file has no pixelSearchCC column")
        good &= np.nan_to_num(table.column(cols["cc"]), nan=-np.inf) >= float(min_cc)
    _check_node_numbers(table, cols, path)
    rule = f"returnStatus == {best:g}" if low == best else f"{low:g} <= returnStatus <= {best:g}"
    info = {"voxel_size": vs, "min_status": low, "status_rule": rule, "min_cc": min_cc,
            "columns": list(table.names)}
    return NodeField(path, fmt, zyx_to_xyz(pos) * vs, zyx_to_xyz(disp) * vs, good,
                     table.lines, status, info)
