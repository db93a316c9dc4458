"""Files of a DIC analysis (pure numpy; every file written atomically).

- ``elements_stage_K.csv`` (K = 1..N), one row per kept element:
  ``x, y, z`` element centre (m, DIC frame); ``eps_v``, ``eps_s``: Δε_v = tr Δε and
  Δε_s = √(2/3)|dev Δε| of the increment K−1 → K; ``beta`` = Δε_v/Δε_s of the element (nan
  where Δε_s is ~0); ``in_band`` 1/0; ``element`` its grid number; ``gamma`` = Σ Δε_s up to K
  (Fig. 10); ``eps_v_total`` = Σ Δε_v up to K. Tension positive.
- ``band_beta.csv``, one row per stage 0..N: ``stage, eps_s_global, beta_band, beta_outside``
  (the PIV curves after the rules: 0 in the elastic stages and from the critical-state stage
  on, outside frozen after the peak), then ``beta_all`` (all kept elements), ``mu_band``,
  ``mu_outside`` (β + μ_cv), the measured values before the rules (``*_measured``), the band's
  volume-average β, ``gamma_band``, ``eps_v_global``, and the load-curve ``axial_strain`` and
  ``deviator_stress`` (Pa) at the stage.
- ``calibration.json``: :meth:`~granular_ms.dic.analysis.DicAnalysis.summary`.

Missing values are written ``nan``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from granular_ms.atomic import atomic_write
from granular_ms.csvformat import csv_number as _num

ELEMENT_COLUMNS = ("x", "y", "z", "eps_v", "eps_s", "beta", "in_band", "element", "gamma",
                   "eps_v_total")
BAND_COLUMNS = ("stage", "eps_s_global", "beta_band", "beta_outside")


def _write_rows(path: Path, columns, rows) -> Path:
    def body(fh):
        fh.write(",".join(columns) + "\n")
        for row in rows:
            fh.write(",".join(row) + "\n")

    return atomic_write(path, body, text=True)


def element_rows(a, k: int):
    """Rows of ``elements_stage_K.csv`` for stage ``k`` (1..N)."""
    i = k - 1
    for e in range(len(a.elements)):
        c = a.centres[e]
        yield [_num(c[0]), _num(c[1]), _num(c[2]), _num(a.eps_v[i, e]), _num(a.eps_s[i, e]),
               _num(a.beta[i, e]), str(int(a.in_band[e])), str(int(a.elements[e])),
               _num(a.gamma[i, e]), _num(a.eps_v_total[i, e])]


def write_elements(path: str | Path, a, k: int) -> Path:
    return _write_rows(Path(path), ELEMENT_COLUMNS, element_rows(a, k))


def write_band(path: str | Path, a) -> Path:
    table = a.band_table()
    columns = list(table)
    rows = ([str(int(table["stage"][r]))] + [_num(table[c][r]) for c in columns[1:]]
            for r in range(len(table["stage"])))
    return _write_rows(Path(path), columns, rows)


def write_json(path: str | Path, data: dict) -> Path:
    text = json.dumps(data, indent=2, default=_jsonable) + "\n"
    return atomic_write(Path(path), lambda fh: fh.write(text), text=True)


def _jsonable(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"{type(x).__name__} is not JSON serialisable")


def write_all(out: str | Path, a) -> list[Path]:
    """The CSV and JSON files of an analysis into ``out``; returns the paths."""
    out = Path(out)
    written = [write_elements(out / f"elements_stage_{k}.csv", a, k) for k in range(1, a.num_stages + 1)]
    written.append(write_band(out / "band_beta.csv", a))
    written.append(write_json(out / "calibration.json", a.summary()))
    return written


def read_csv_columns(path: str | Path) -> dict[str, np.ndarray]:
    """Columns of a CSV written here (header line, numbers), as float arrays."""
    path = Path(path)
    with open(path, encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, i] for i, name in enumerate(header)}
