"""Readers of DIC displacement fields and load curves, behind one dispatcher.

:func:`read_field` picks the reader from the file's header (or the ``format`` given):

- ``"spam"`` — spam-ldic / spam-pixelSearch TSV, current and older headers (:mod:`.spam`);
- ``"tomowarp2"`` — TomoWarp2 TSV (:mod:`.tomowarp`);
- ``"csv"`` — plain CSV ``x, y, z, ux, uy, uz`` in metres (:mod:`.plaincsv`).

Each returns a :class:`~granular_ms.dic.readers.base.NodeField` in metres, x y z order.
The load curve has its own reader, :func:`granular_ms.dic.readers.loadcurve.read`.
"""

from granular_ms.dic.readers.base import NodeField
from granular_ms.dic.readers.dispatch import FORMATS, detect_format, read_field

__all__ = ["FORMATS", "NodeField", "detect_format", "read_field"]
