"""LIGGGHTS dumps: atom dumps and ``compute pair/gran/local`` dumps → grain-scale snapshots."""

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
from granular_ms.liggghts.join import UNITS, read_atoms, read_contacts, read_snapshots, to_snapshots
from granular_ms.liggghts.local import ColumnMap, ContactFrame, parse_columns
from granular_ms.liggghts.reader import dump_kind, read_dump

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
    "atom_frame",
    "dump_kind",
    "expand",
    "parse_columns",
    "read_atoms",
    "read_contacts",
    "read_dump",
    "read_snapshots",
    "to_snapshots",
]
