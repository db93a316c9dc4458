"""Grain-scale averaging: snapshots, unit cells, average stress (2.12) and strain (2.13).

Pure numpy/scipy. Builds on :mod:`granular_ms.tensors` and :mod:`granular_ms.pivs`.
"""

from granular_ms.micro.averaging import Averager, Averages
from granular_ms.micro.cells import (
    CellError,
    UnitCells,
    cells_from_spec,
    grid_cells,
    label_cells,
    octants,
    read_labels,
)
from granular_ms.micro.history import GLOBAL, cell_key, piv_histories
from granular_ms.micro.snapshot import (
    Snapshot,
    SnapshotError,
    load_snapshot,
    load_snapshots,
    save_snapshot,
    save_snapshots,
    snapshot_files,
)
from granular_ms.micro.strain import Hull, convex_hull
from granular_ms.micro.stress import (
    average_stress,
    cell_stresses,
    particle_moments,
    wall_normal_stress,
)

__all__ = [
    "Averager",
    "Averages",
    "CellError",
    "GLOBAL",
    "Hull",
    "Snapshot",
    "SnapshotError",
    "UnitCells",
    "average_stress",
    "cell_key",
    "cell_stresses",
    "cells_from_spec",
    "convex_hull",
    "grid_cells",
    "label_cells",
    "load_snapshot",
    "load_snapshots",
    "octants",
    "particle_moments",
    "piv_histories",
    "read_labels",
    "save_snapshot",
    "save_snapshots",
    "snapshot_files",
    "wall_normal_stress",
]
