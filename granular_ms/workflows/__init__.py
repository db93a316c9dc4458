"""End-to-end jobs of the paper: the DEM multiscale comparison and the experiment multiscale
prediction, with their comparisons and figures. They glue the layers below (DEM, micro,
providers, continuum, DIC) and are what the demos and ``granular-ms demo`` call."""

from granular_ms.workflows.compare import CurveDifference, common_axis, relative_l2
from granular_ms.workflows.parallel import RootError, on_root

__all__ = [
    "CurveDifference",
    "RootError",
    "common_axis",
    "on_root",
    "relative_l2",
]
