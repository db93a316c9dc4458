"""Built-in DEM: polydisperse spheres, linear spring-dashpot contacts with Coulomb friction,
six servo-controlled walls, numba kernels, and the quasi-static triaxial protocol; and the
triply periodic grain cell of the semi-concurrent coupling (:mod:`granular_ms.dem.periodic`)."""

from granular_ms.dem.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from granular_ms.dem.engine import Engine, stable_time_step
from granular_ms.dem.packing import PAPER_N_PARTICLES, Packing, RadiusDistribution, loose_packing
from granular_ms.dem.params import (
    PARAMETER_SETS,
    TABLE1,
    ContactParameters,
    andrade2011,
    parameter_set,
)
from granular_ms.dem.periodic import CellTooThinError, PeriodicCell, load_cell
from granular_ms.dem.periodic_loading import (
    CellSettings,
    compress_isotropically,
    deviatoric_increment,
    random_cell,
)
from granular_ms.dem.snapshots import engine_snapshot
from granular_ms.dem.triaxial import TriaxialConfig, TriaxialRun, run_dem_triaxial
from granular_ms.dem.walls import WALL_NAMES, wall_stress

__all__ = [
    "CellSettings",
    "CellTooThinError",
    "CheckpointError",
    "ContactParameters",
    "Engine",
    "PAPER_N_PARTICLES",
    "PARAMETER_SETS",
    "Packing",
    "PeriodicCell",
    "RadiusDistribution",
    "TABLE1",
    "TriaxialConfig",
    "TriaxialRun",
    "WALL_NAMES",
    "andrade2011",
    "compress_isotropically",
    "deviatoric_increment",
    "engine_snapshot",
    "load_cell",
    "load_checkpoint",
    "loose_packing",
    "parameter_set",
    "random_cell",
    "run_dem_triaxial",
    "save_checkpoint",
    "stable_time_step",
    "wall_stress",
]
