"""The ``liggghts`` provider: PIVs per unit cell from LIGGGHTS atom and local dumps.

Configuration (the ``[provider]`` table)::

    [provider]
    name = "liggghts"
    atoms = "post/atoms_%_*.dump"        # pattern(s): LIGGGHTS' * and %, shell globs, .gz
    contacts = "post/contacts_%_*.dump"  # local dumps of compute pair/gran/local
    columns = "id force contactPoint"    # the compute's keywords, or id1=1,id2=2,fx=4,...
    wall_contacts = "post/walls_%_*.dump"  # optional: local dumps of compute wall/gran/local
    wall_columns = "pos id force"        # optional: their keywords (default: from the count)
    wall_map = "0=z-,1=z+"               # optional: mesh id -> wall (default: from geometry)
    units = "si"                         # the LIGGGHTS unit style: si | cgs
    cells = "octants"                    # or "grid:NX,NY,NZ" / "labels:FILE"
    mapping = "cell"                     # cell | nearest | sets
    drive = "local"                      # local | global γ
    # optional: timestep_size, by, reference_stage, increments, mu_cv, smooth, smooth_mu,
    # elastic_range = "raw" | "hold", elastic_fraction, sets (as the dem provider)

The dumps are read by :func:`granular_ms.liggghts.read_snapshots` (one snapshot per dumped
timestep; the first is the reference), then averaged per cell as the DEM's snapshots are.
Without ``wall_contacts`` a walled box loses the wall-contact part of the stresses (the
snapshots' ``meta["wall_contacts"]`` says so).
"""

from __future__ import annotations

from granular_ms.providers.cells_field import CellPIVField, field_from_snapshots


def liggghts_field(atoms, contacts, columns: str | None = None, units: str = "si",
                   timestep_size: float | None = None, cells: str = "octants",
                   mapping: str = "cell", drive: str = "local", wall_contacts=None,
                   wall_columns: str | None = None, wall_map: str | dict | None = None,
                   **options) -> CellPIVField:
    """Factory of the ``liggghts`` provider (see the module docstring)."""
    from granular_ms.liggghts import read_snapshots

    snaps = read_snapshots(atoms, contacts, columns, walls=wall_contacts,
                           wall_columns=wall_columns, wall_map=wall_map, units=units,
                           timestep_size=timestep_size)
    return field_from_snapshots(snaps, cells=cells, mapping=mapping, drive=drive,
                                source=f"liggghts {atoms}", **options)


__all__ = ["liggghts_field"]
