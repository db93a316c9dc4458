"""Built-in DEM: polydisperse spheres, linear spring-dashpot contacts with Coulomb friction,
six servo-controlled walls, numba kernels, and the quasi-static triaxial protocol."""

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
from granular_ms.dem.snapshots import engine_snapshot
from granular_ms.dem.triaxial import TriaxialConfig, TriaxialRun, run_dem_triaxial
from granular_ms.dem.walls import WALL_NAMES, wall_stress

__all__ = [
    "CheckpointError",
    "ContactParameters",
    "Engine",
    "PAPER_N_PARTICLES",
    "PARAMETER_SETS",
    "Packing",
    "RadiusDistribution",
    "TABLE1",
    "TriaxialConfig",
    "TriaxialRun",
    "WALL_NAMES",
    "andrade2011",
    "engine_snapshot",
    "load_checkpoint",
    "loose_packing",
    "parameter_set",
    "run_dem_triaxial",
    "save_checkpoint",
    "stable_time_step",
    "wall_stress",
]
