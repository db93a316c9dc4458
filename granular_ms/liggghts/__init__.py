"""LIGGGHTS dumps: atom dumps, ``compute pair/gran/local`` and ``wall/gran/local`` dumps → snapshots."""

from granular_ms.liggghts.atoms import AtomFrame, atom_frame
from granular_ms.liggghts.errors import (
    CountMismatchError,
    DumpError,
    DumpFormatError,
    MissingColumnError,
    TimestepMismatchError,
    TruncatedDumpError,
    UnknownIdError,
)
from granular_ms.liggghts.files import expand
from granular_ms.liggghts.join import (
    UNITS, read_atoms, read_contacts, read_snapshots, read_wall_contacts, to_snapshots)
from granular_ms.liggghts.local import ColumnMap, ContactFrame, parse_columns
from granular_ms.liggghts.walls import WallFrame, parse_wall_map

__all__ = [
    "AtomFrame",
    "ColumnMap",
    "ContactFrame",
    "CountMismatchError",
    "DumpError",
    "DumpFormatError",
    "MissingColumnError",
    "TimestepMismatchError",
    "TruncatedDumpError",
    "UNITS",
    "UnknownIdError",
    "WallFrame",
    "atom_frame",
    "expand",
    "parse_columns",
    "parse_wall_map",
    "read_atoms",
    "read_contacts",
    "read_snapshots",
    "read_wall_contacts",
    "to_snapshots",
]
