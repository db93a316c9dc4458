"""``type=`` functions of the command-line options: a bad value gives argparse's one-line usage
error (exit 2) naming the option, before anything runs.

Each function parses the text and checks it with a kind of :mod:`granular_ms.validation`, so an
option and the configuration key it stands for have the same range (:func:`of` builds the type
of a configuration key, e.g. ``type=of(DEM_TRIAXIAL, "confining")``).
"""

from __future__ import annotations

import argparse

from granular_ms.validation import Integer, Invalid, Real


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    return value


def _integer(text: str) -> int:
    try:
        return int(text, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def checked(kind, name: str | None = None, key: str | None = None):
    """An argparse type parsing a number (an integer for :class:`Integer`) checked by ``kind``.

    With ``key`` (the configuration key the option sets) the message reads
    ``"argument --opt: key = value: reason"``, otherwise ``"argument --opt: value: reason"``.
    """
    parse = _integer if isinstance(kind, Integer) else _number
    shown = (lambda text: f"{key} = {text}") if key else (lambda text: text)

    def convert(text: str):
        value = parse(text)
        try:
            return kind.check(value)
        except Invalid as exc:
            raise argparse.ArgumentTypeError(f"{shown(text)}: {exc}") from None

    convert.__name__ = name or ("integer" if isinstance(kind, Integer) else "number")
    convert.kind = kind  # its unit shows in --help (granular_ms.commands.options)
    return convert


def of(keys, name: str):
    """The argparse type of the configuration key ``name`` in the list ``keys``."""
    key = next(k for k in keys if k.name == name)
    return checked(key.kind, name, key=name)


#: A finite number > 0.
positive_float = checked(Real(gt=0.0), "positive number")
#: A finite number ≥ 0.
non_negative_float = checked(Real(ge=0.0), "non-negative number")
#: A finite number.
finite_float = checked(Real(), "finite number")
#: A number in [0, 1].
fraction = checked(Real(ge=0.0, le=1.0), "fraction")
#: A number in (0, 1).
open_fraction = checked(Real(gt=0.0, lt=1.0), "fraction")
#: A finite number < 0.
negative_float = checked(Real(lt=0.0), "negative number")
#: A number in (0, 1].
unit_fraction = checked(Real(gt=0.0, le=1.0), "fraction")
#: An integer ≥ 1.
positive_int = checked(Integer(ge=1), "positive integer")
#: An integer ≥ 0.
non_negative_int = checked(Integer(ge=0), "non-negative integer")
#: Poisson's ratio, in (−1, 0.5).
poisson = checked(Real(gt=-1.0, lt=0.5), "Poisson's ratio")
#: A length, > 0 and at most 100 m.
length = checked(Real("m", gt=0.0, le=100.0), "length")
#: A stress magnitude, > 0 and at most 10 GPa.
stress = checked(Real("Pa", gt=0.0, le=1e10), "stress")
#: An elastic modulus, > 0 and at most 1e12 Pa (diamond: 5e11).
modulus = checked(Real("Pa", gt=0.0, le=1e12), "modulus")
#: A friction coefficient μ of the Drucker–Prager cone, in [0, 3).
friction = checked(Real(ge=0.0, lt=3.0), "friction coefficient")
#: An angle in degrees, in [−360, 360].
degrees = checked(Real("degrees", ge=-360.0, le=360.0), "angle")


def odd_positive_int(text: str) -> int:
    """An odd integer ≥ 1 (a smoothing window)."""
    value = positive_int(text)
    if value % 2 == 0:
        raise argparse.ArgumentTypeError(f"{text}: must be odd")
    return value


__all__ = ["checked", "degrees", "finite_float", "fraction", "friction",
           "length", "modulus", "negative_float", "non_negative_float", "non_negative_int", "odd_positive_int", "of",
           "open_fraction", "stress", "unit_fraction",
           "poisson", "positive_float", "positive_int"]
