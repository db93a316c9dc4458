"""The global load curve of the test: CSV with one row per load record.

Columns (comma-separated, header line, any order, case-insensitive; ``#`` lines are comments):

- ``stage``: the DIC stage (scan) this record belongs to, an integer; **empty** for records
  between scans (a load frame logs much more often than the CT scans). Every stage 0..N of the
  DIC data must appear exactly once, in increasing order.
- ``axial_strain`` (dimensionless) or ``axial_strain_percent``: **tension positive**, so
  negative in compression, as everywhere in granular-ms.
- ``deviator_stress`` (Pa) or ``deviator_stress_kPa`` / ``deviator_stress_MPa``: q ≥ 0.
- optional ``mean_stress`` (Pa, or ``_kPa``/``_MPa``): p, tension positive (negative in
  compression). Without it p = −σ_c − q/3 from the confining pressure σ_c of a triaxial test.
- optional ``volumetric_strain`` (or ``_percent``): tension positive (positive = dilation).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granular_ms.dic.errors import DicError, where

_SCALES = {"": 1.0, "_pa": 1.0, "_kpa": 1e3, "_mpa": 1e6}
_STRAIN_SCALES = {"": 1.0, "_percent": 1e-2}


@dataclass(frozen=True, eq=False)
class LoadCurve:
    """Records of the global curve; arrays of shape ``(m,)``; SI, tension positive.

    ``stage`` is −1 for records that belong to no scan; ``p``/``eps_v`` are NaN when the file
    has no such column.
    """

    source: Path
    stage: np.ndarray
    axial_strain: np.ndarray
    q: np.ndarray
    p: np.ndarray
    eps_v: np.ndarray
    lines: np.ndarray

    @property
    def stages(self) -> np.ndarray:
        """Stage numbers present, increasing."""
        return self.stage[self.stage >= 0]

    def row_of(self, stage: int) -> int:
        rows = np.flatnonzero(self.stage == stage)
        if rows.size == 0:
            raise DicError(f"{self.source}: no record for stage {stage} (column 'stage')")
        return int(rows[0])


def _find(names: dict[str, str], base: str, scales: dict[str, float], path, line, required: bool):
    found = [(names[base + suffix], scale) for suffix, scale in scales.items() if base + suffix in names]
    if len(found) > 1:
        raise DicError(f"{where(path, line)}: columns {', '.join(n for n, _ in found)} all give "
                       f"{base}; keep one")
    if not found:
        if required:
            options = ", ".join(base + s for s in scales if s != "_pa")
            raise DicError(f"{where(path, line)}: load curve lacks a column {options}")
        return None, 1.0
    return found[0]


def read(path: str | Path) -> LoadCurve:
    """Read a load-curve CSV (see the module docstring)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as exc:
        raise DicError(f"load curve {path}: cannot read ({exc.strerror})") from None
    body = [(i, line) for i, line in enumerate(text, start=1)
            if line.strip() and not line.lstrip().startswith("#")]
    if not body:
        raise DicError(f"load curve {path}: empty file")
    header_line, header = body[0]
    header_names = [h.strip() for h in next(csv.reader([header]))]
    names = {h.lower(): h for h in header_names}
    if "stage" not in names:
        raise DicError(f"{where(path, header_line)}: load curve lacks the column 'stage'")
    ea_name, ea_scale = _find(names, "axial_strain", _STRAIN_SCALES, path, header_line, True)
    q_name, q_scale = _find(names, "deviator_stress", _SCALES, path, header_line, True)
    p_name, p_scale = _find(names, "mean_stress", _SCALES, path, header_line, False)
    ev_name, ev_scale = _find(names, "volumetric_strain", _STRAIN_SCALES, path, header_line, False)
    used = {n for n in (names["stage"], ea_name, q_name, p_name, ev_name) if n}
    unknown = [h for h in header_names if h not in used]
    if unknown:
        raise DicError(f"{where(path, header_line)}: unknown load-curve column(s) "
                       f"{', '.join(map(repr, unknown))}; accepted: stage, axial_strain[_percent], "
                       "deviator_stress[_Pa|_kPa|_MPa], mean_stress[_Pa|_kPa|_MPa], "
                       "volumetric_strain[_percent]")
    index = {h: i for i, h in enumerate(header_names)}
    rows = {"stage": [], "ea": [], "q": [], "p": [], "ev": []}
    lines = []
    for lineno, line in body[1:]:
        fields = [f.strip() for f in next(csv.reader([line]))]
        if len(fields) != len(header_names):
            raise DicError(f"{where(path, lineno)}: expected {len(header_names)} fields "
                           f"({', '.join(header_names)}), found {len(fields)}")

        def number(name, scale, allow_empty=False):
            if name is None:
                return np.nan
            value = fields[index[name]]
            if value == "" and allow_empty:
                return np.nan
            try:
                x = float(value)
            except ValueError:
                raise DicError(f"{where(path, lineno)}: column {name!r} is not a number: "
                               f"{value!r}") from None
            if not np.isfinite(x):
                raise DicError(f"{where(path, lineno)}: column {name!r} is {value}")
            return x * scale

        stage_text = fields[index[names["stage"]]]
        if stage_text == "":
            stage = -1
        else:
            try:
                stage = int(stage_text)
            except ValueError:
                raise DicError(f"{where(path, lineno)}: column 'stage' must be an integer or "
                               f"empty, found {stage_text!r}") from None
            if stage < 0:
                raise DicError(f"{where(path, lineno)}: stage must be >= 0, found {stage}")
        rows["stage"].append(stage)
        rows["ea"].append(number(ea_name, ea_scale))
        rows["q"].append(number(q_name, q_scale))
        rows["p"].append(number(p_name, p_scale))
        rows["ev"].append(number(ev_name, ev_scale))
        lines.append(lineno)
    if not lines:
        raise DicError(f"load curve {path}: no data rows")
    stage = np.array(rows["stage"], dtype=np.int64)
    lines_a = np.array(lines, dtype=np.int64)
    st = stage[stage >= 0]
    if st.size == 0:
        raise DicError(f"load curve {path}: no row names a stage (column 'stage' is empty "
                       "everywhere)")
    if np.any(np.diff(st) <= 0):
        k = int(np.argmax(np.diff(st) <= 0))
        rows_st = np.flatnonzero(stage >= 0)
        raise DicError(f"{where(path, int(lines_a[rows_st[k + 1]]))}: stage {st[k + 1]} after "
                       f"stage {st[k]}; stages must increase down the file, each once")
    q = np.array(rows["q"])
    if np.any(q < 0):
        line = int(lines_a[np.argmax(q < 0)])
        raise DicError(f"{where(path, line)}: deviator stress must be >= 0 (q = "
                       f"sqrt(3/2)|dev s|), found {q[np.argmax(q < 0)]:g} Pa")
    return LoadCurve(path, stage, np.array(rows["ea"]), q, np.array(rows["p"]),
                     np.array(rows["ev"]), lines_a)


def write(path: str | Path, stage, axial_strain, q, *, comment: str | None = None) -> Path:
    """Write a load curve (``stage`` entries < 0 are written empty); SI, tension positive."""
    from granular_ms.atomic import atomic_write

    def body(fh):
        fh.write("# load curve: axial_strain tension positive (negative in compression); "
                 "deviator_stress q in Pa\n")
        if comment:
            fh.write(f"# {comment}\n")
        fh.write("stage,axial_strain,deviator_stress\n")
        for s, e, qq in zip(stage, axial_strain, q):
            fh.write(f"{'' if s < 0 else int(s)},{float(e)!r},{float(qq)!r}\n")

    return atomic_write(path, body, text=True)
