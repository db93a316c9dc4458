"""How the package's CSV files write a number: one way for every file.

A finite value is written as ``repr(float(v))``, which reads back exactly. A value that is not
finite (NaN: undefined, e.g. β at the first stage of a history) is written ``nan``, which
``float()``, ``numpy.loadtxt``, ``numpy.genfromtxt`` and ``pandas.read_csv`` all read back as
NaN, as do the package's own readers (an empty field, by contrast, is an error to
``float()`` and ``numpy.loadtxt``).
"""

from __future__ import annotations

import math

#: How a value that is not finite is written.
NAN = "nan"


def csv_number(value) -> str:
    """``value`` as a CSV field: ``repr`` of the float, or ``nan`` if it is not finite."""
    v = float(value)
    return repr(v) if math.isfinite(v) else NAN


__all__ = ["NAN", "csv_number"]
