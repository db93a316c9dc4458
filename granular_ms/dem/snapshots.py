"""Snapshots of a DEM state in the grain-scale format of :mod:`granular_ms.micro.snapshot`.

Contacts are those with a positive overlap at the recorded step; ``contact_forces`` are the
total contact forces (spring + dashpot, on the first body) of that step's force evaluation.
Particle contacts come first, ordered by particle index, then wall contacts.
"""

from __future__ import annotations

import numpy as np

from granular_ms.dem.engine import Engine
from granular_ms.micro.snapshot import Snapshot


def engine_snapshot(engine: Engine, stage: int, reference_positions: np.ndarray | None = None,
                    meta: dict | None = None) -> Snapshot:
    """The engine's current state as a :class:`~granular_ms.micro.snapshot.Snapshot`.

    ``reference_positions`` (n, 3) are the centres at the reference stage (start of shearing);
    displacements are measured from them (zero if not given).
    """
    c = engine.contact_arrays()
    disp = np.zeros_like(engine.pos) if reference_positions is None else engine.pos - reference_positions
    info = {"source": "granular_ms.dem", "units": "SI"}
    info.update(meta or {})
    return Snapshot(
        stage=stage, time=engine.time, timestep=engine.step_count,
        ids=engine.ids, positions=engine.pos.copy(), radii=engine.radius.copy(),
        displacements=disp, box=engine.box,
        contact_ids=c["contact_ids"], contact_is_wall=c["contact_is_wall"],
        contact_forces=c["contact_forces"], contact_points=c["contact_points"],
        branch_vectors=c["branch_vectors"], periodic=np.zeros(3, bool),
        wall_forces=engine.wall_force.copy(), meta=info,
    )


__all__ = ["engine_snapshot"]
