"""One entry point for LIGGGHTS dumps: the kind of each file is read from its header.

:func:`read_dump` returns the frames of atom dumps (``ITEM: NUMBER OF ATOMS``) as
:class:`~granular_ms.liggghts.atoms.AtomFrame` and of local dumps (``ITEM: NUMBER OF ENTRIES``)
as :class:`~granular_ms.liggghts.local.ContactFrame`, keyed by timestep.
"""

from __future__ import annotations

from granular_ms.liggghts.errors import DumpFormatError
from granular_ms.liggghts.files import expand
from granular_ms.liggghts.frames import Rows, read_file
from granular_ms.liggghts.join import Patterns, read_atoms, read_contacts

#: Readers by dump kind (the word after ``ITEM: NUMBER OF``).
READERS = {"atoms": read_atoms, "entries": read_contacts}


def dump_kind(patterns: Patterns) -> str:
    """``"atoms"`` or ``"entries"``: the kind of the first file with a header."""
    files = expand(patterns)
    for path in files:
        result = read_file(path)
        if not isinstance(result, Rows) and result:
            return result[0].kind
    raise DumpFormatError("a dump file with an 'ITEM: TIMESTEP' header", "none", files[0])


def read_dump(patterns: Patterns, columns=None) -> dict:
    """Timestep → frame for the files of ``patterns``, whatever their kind.

    ``columns`` is the column map of local dumps (ignored for atom dumps).
    """
    kind = dump_kind(patterns)
    if kind == "atoms":
        return read_atoms(patterns)
    return read_contacts(patterns, columns)


__all__ = ["READERS", "dump_kind", "read_dump"]
