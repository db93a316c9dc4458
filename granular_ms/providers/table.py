"""The ``table`` provider: μ(γ) and β(γ) interpolated in a table, uniform in space.

The table comes inline (``gamma``, ``mu``, ``beta`` lists) or from a CSV file with those column
names. Beyond the last γ the last values are kept (critical state); before the first, the first.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from granular_ms.providers.base import Drive, PointQuery, driving_gamma


@dataclass(frozen=True)
class TableField:
    gamma: np.ndarray
    mu: np.ndarray
    beta: np.ndarray
    drive: Drive = "local"
    source: str = field(default="inline table", compare=False)

    def __post_init__(self):
        g, m, b = (np.asarray(a, dtype=float) for a in (self.gamma, self.mu, self.beta))
        for name, a in (("gamma", g), ("mu", m), ("beta", b)):
            if a.ndim != 1 or len(a) < 1 or not np.all(np.isfinite(a)):
                raise ValueError(f"provider 'table' ({self.source}): column {name!r} must be a non-empty list of "
                                 "finite numbers")
        if not (len(g) == len(m) == len(b)):
            raise ValueError(f"provider 'table' ({self.source}): gamma, mu and beta have lengths "
                             f"{len(g)}, {len(m)}, {len(b)}")
        if np.any(np.diff(g) <= 0):
            raise ValueError(f"provider 'table' ({self.source}): gamma must increase strictly")
        object.__setattr__(self, "gamma", g)
        object.__setattr__(self, "mu", m)
        object.__setattr__(self, "beta", b)

    @classmethod
    def from_csv(cls, path: str | Path, drive: Drive = "local") -> "TableField":
        path = Path(path)
        cols = {"gamma": [], "mu": [], "beta": []}
        with open(path, newline="") as f:
            rows = csv.DictReader(line for line in f if not line.startswith("#"))
            missing = set(cols) - set(rows.fieldnames or ())
            if missing:
                raise ValueError(f"{path}: missing column(s) {sorted(missing)}; found {rows.fieldnames}")
            for lineno, row in enumerate(rows, start=2):
                for name in cols:
                    try:
                        cols[name].append(float(row[name]))
                    except (TypeError, ValueError):
                        raise ValueError(f"{path} row {lineno}: column {name!r} is not a number: "
                                         f"{row[name]!r}") from None
        return cls(cols["gamma"], cols["mu"], cols["beta"], drive=drive, source=str(path))

    def __call__(self, query: PointQuery) -> tuple[np.ndarray, np.ndarray]:
        g = driving_gamma(self, query)
        return np.interp(g, self.gamma, self.mu), np.interp(g, self.gamma, self.beta)
