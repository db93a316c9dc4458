"""What every DIC reader returns: a :class:`NodeField`, the displacements at the grid nodes of
one file, in metres and in x, y, z order (whatever order and unit the file used)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from granular_ms.dic.errors import DicError, where


@dataclass(frozen=True, eq=False)
class NodeField:
    """Displacements at the nodes of one DIC file.

    Attributes:
        source: the file read.
        format: the format variant recognised (``"spam-ldic"``, ``"spam-pixelSearch"``,
            ``"spam-old"``, ``"tomowarp2"``, ``"csv"``).
        positions: node coordinates ``(n, 3)``, m, columns x, y, z.
        displacements: node displacements ``(n, 3)``, m, columns x, y, z (NaN allowed only where
            ``good`` is false).
        good: ``(n,)`` true where the measurement is usable (status filter passed).
        lines: ``(n,)`` line number of each node in ``source``.
        status: ``(n,)`` the file's status values (spam returnStatus, TomoWarp2 Error), or None.
        info: what else the reader wants to report (voxel size used, status rule, ...).
    """

    source: Path
    format: str
    positions: np.ndarray
    displacements: np.ndarray
    good: np.ndarray
    lines: np.ndarray
    status: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    @property
    def num_nodes(self) -> int:
        return int(self.positions.shape[0])

    def __post_init__(self):
        n = self.positions.shape[0]
        for name in ("displacements", "good", "lines"):
            if getattr(self, name).shape[0] != n:
                raise DicError(f"{self.source}: {name} has {getattr(self, name).shape[0]} rows, "
                               f"positions {n}")
        bad_pos = ~np.isfinite(self.positions).all(axis=1)
        if bad_pos.any():
            line = int(self.lines[np.argmax(bad_pos)])
            raise DicError(f"{where(self.source, line)}: node position is not a finite number")
        bad = self.good & ~np.isfinite(self.displacements).all(axis=1)
        if bad.any():
            line = int(self.lines[np.argmax(bad)])
            raise DicError(f"{where(self.source, line)}: displacement is NaN or infinite at a node "
                           "whose status says the measurement is good")


def voxel_size_of(voxel_size, path, fmt: str) -> float:
    """Check the voxel size (m per voxel) a voxel-unit format needs."""
    if voxel_size is None:
        raise DicError(f"{path}: {fmt} files are in voxels; give the voxel size in m (option "
                       "voxel_size / --voxel-size, or 'voxel_size' in dic.json)")
    try:
        value = float(voxel_size)
    except (TypeError, ValueError):
        raise DicError(f"{path}: voxel size must be a number of metres, found {voxel_size!r}") from None
    if not (np.isfinite(value) and value > 0):
        raise DicError(f"{path}: voxel size must be > 0 m, found {voxel_size!r}")
    if value > 1e-2:
        raise DicError(f"{path}: voxel size {value} m is implausibly large; it is given in metres "
                       "(e.g. 15.6e-6)")
    return value


def zyx_to_xyz(a: np.ndarray) -> np.ndarray:
    """Columns (z, y, x) → (x, y, z)."""
    return np.ascontiguousarray(a[:, ::-1])
