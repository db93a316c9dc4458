"""CSV tables of curves: one header line of column names, one row per point, SI units."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from granular_ms.atomic import atomic_write
from granular_ms.csvformat import csv_number


def write_table(path: str | Path, columns: dict[str, np.ndarray]) -> Path:
    """Write equal-length columns (name → ``(m,)`` values) as CSV, atomically; NaN is ``nan``."""
    names = list(columns)
    arrays = [np.asarray(columns[n], float).reshape(-1) for n in names]
    if len({a.size for a in arrays}) > 1:
        raise ValueError(f"write_table {path}: columns differ in length "
                         f"({', '.join(f'{n} {a.size}' for n, a in zip(names, arrays))})")

    def body(fh):
        w = csv.writer(fh)
        w.writerow(names)
        for row in zip(*arrays):
            w.writerow([csv_number(v) for v in row])
    return atomic_write(path, body, text=True)


__all__ = ["write_table"]
