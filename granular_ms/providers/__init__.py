"""Micro-data providers: sources of the PIVs μ and β at the continuum's quadrature points."""

from granular_ms.providers.base import LiveField, PIVField, PointQuery, driving_gamma
from granular_ms.providers.registry import ENTRY_POINT_GROUP, available, create, from_config, register

__all__ = [
    "ENTRY_POINT_GROUP",
    "LiveField",
    "PIVField",
    "PointQuery",
    "available",
    "create",
    "driving_gamma",
    "from_config",
    "register",
]
