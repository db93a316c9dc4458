"""Typed values with physical and numerical ranges, for run configurations and the command line.

A *kind* (:class:`Real`, :class:`Integer`, :class:`Flag`, :class:`Choice`, :class:`Text`,
:class:`Reals`, :class:`Table`) checks one value as TOML hands it over and returns it converted,
or raises :class:`Invalid` with the reason alone (``"must be > 0 (Pa)"``); the caller adds
where the value came from. TOML types are enforced: a string is never a boolean
(``xdmf = "no"``), a boolean never a number (``steps = true``), a float never an integer
(``steps = 3.0``). Every number must be finite and inside its range; the ranges' upper bounds
keep values such as 1e300 from overflowing to inf or NaN further on.

A :class:`Key` is a named kind with a default and a line of documentation, and
:func:`check_table` checks a whole table of keys, refusing unknown and missing ones, with
messages ``"FILE: [section] key = value: reason"``. :func:`describe` gives the type and range of
a kind in words, which ``docs/configuration.md`` is generated from.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from granular_ms.errors import InputError


class Invalid(ValueError):
    """A value outside its kind; the message is the reason only (no file, no key)."""


def toml_repr(value: Any) -> str:
    """``value`` written as in a TOML file (``"no"``, ``true``, ``0.1``, ``[1, 2]``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{k} = {toml_repr(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        text = "[" + ", ".join(toml_repr(v) for v in value[:6]) + (", ...]" if len(value) > 6 else "]")
        return text
    return repr(value)


def _is_number(value: Any) -> bool:
    import numbers

    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _unit(unit: str) -> str:
    return f" ({unit})" if unit else ""


@dataclass(frozen=True)
class Real:
    """A finite real number, optionally bounded: ``gt`` < x, ``ge`` ≤ x, x < ``lt``, x ≤ ``le``.

    ``unit`` is the SI unit (empty for a dimensionless number); ``why`` explains a bound.
    """

    unit: str = ""
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    why: str = ""

    def _bounds(self) -> list[tuple[str, float]]:
        return [(op, b) for op, b in ((">", self.gt), (">=", self.ge), ("<", self.lt), ("<=", self.le))
                if b is not None]

    def _in_range(self, x: float) -> str | None:
        tests = {">": x > (self.gt or 0), ">=": x >= (self.ge or 0), "<": x < (self.lt or 0),
                 "<=": x <= (self.le or 0)}
        for op, bound in self._bounds():
            if not tests[op]:
                reason = f"must be {op} {bound:g}{_unit(self.unit)}"
                return reason + (f": {self.why}" if self.why else "")
        return None

    def check(self, value: Any) -> float:
        if not _is_number(value):
            raise Invalid(f"must be a number{_unit(self.unit)}, not {_type_name(value)}")
        try:
            x = float(value)
        except OverflowError:
            raise Invalid("must be a finite number") from None
        if not math.isfinite(x):
            raise Invalid(f"must be a finite number{_unit(self.unit)}")
        problem = self._in_range(x)
        if problem:
            raise Invalid(problem)
        return x

    def describe(self) -> str:
        parts = [f"{op} {b:g}" for op, b in self._bounds()]
        return "real" + (", " + " and ".join(parts) if parts else ", finite")


@dataclass(frozen=True)
class Integer(Real):
    """An integer (TOML integer; no float, no boolean), optionally bounded as :class:`Real`."""

    def check(self, value: Any) -> int:
        import numbers

        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise Invalid(f"must be an integer, not {_type_name(value)}")
        problem = self._in_range(int(value))
        if problem:
            raise Invalid(problem)
        return int(value)

    def describe(self) -> str:
        parts = [f"{op} {b:g}" for op, b in self._bounds()]
        return "integer" + (", " + " and ".join(parts) if parts else "")


@dataclass(frozen=True)
class Flag:
    """``true`` or ``false`` (a TOML boolean; the strings "yes", "no", "false" are refused)."""

    unit: str = ""

    def check(self, value: Any) -> bool:
        if not isinstance(value, bool):
            raise Invalid(f"must be true or false (a TOML boolean, without quotes), not {_type_name(value)}")
        return value

    def describe(self) -> str:
        return "boolean"


@dataclass(frozen=True)
class Choice:
    """One of the listed strings."""

    values: tuple[str, ...]
    unit: str = ""

    def check(self, value: Any) -> str:
        if not isinstance(value, str) or value not in self.values:
            raise Invalid(f"must be one of {', '.join(map(toml_repr, self.values))}")
        return value

    def describe(self) -> str:
        return "one of " + ", ".join(f'"{v}"' for v in self.values)


@dataclass(frozen=True)
class Text:
    """A non-empty string (a path, a pattern, a specification parsed further on)."""

    unit: str = ""
    what: str = "string"

    def check(self, value: Any) -> str:
        if not isinstance(value, str) or not value.strip():
            raise Invalid(f"must be a non-empty {self.what}, not {_type_name(value)}")
        if "\x00" in value:
            raise Invalid(f"must be a {self.what} without NUL characters")
        return value

    def describe(self) -> str:
        return self.what


@dataclass(frozen=True)
class Texts:
    """A non-empty string or a non-empty list of them."""

    unit: str = ""
    what: str = "string"

    def check(self, value: Any):
        if isinstance(value, (list, tuple)) and value:
            return [Text(what=self.what).check(v) for v in value]
        return Text(what=self.what).check(value)

    def describe(self) -> str:
        return f"{self.what} or list of them"


@dataclass(frozen=True)
class Reals:
    """A list of numbers of the kind ``item``: exactly ``length`` of them, or at least
    ``min_length``; ``increasing`` asks for strictly increasing values."""

    item: Real = Real()
    length: int | None = None
    min_length: int = 1
    increasing: bool = False

    @property
    def unit(self) -> str:
        return self.item.unit

    def check(self, value: Any) -> list:
        if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
            raise Invalid(f"must be a list of numbers{_unit(self.unit)}, not {_type_name(value)}")
        if self.length is not None and len(value) != self.length:
            raise Invalid(f"must hold {self.length} values, found {len(value)}")
        if len(value) < self.min_length:
            raise Invalid(f"must hold at least {self.min_length} values, found {len(value)}")
        out = []
        for i, v in enumerate(value):
            try:
                out.append(self.item.check(v))
            except Invalid as exc:
                raise Invalid(f"entry {i + 1} ({toml_repr(v)}) {exc}") from None
        if self.increasing and any(b <= a for a, b in zip(out, out[1:])):
            raise Invalid("must increase strictly")
        return out

    def describe(self) -> str:
        n = f"{self.length} " if self.length else (f"≥ {self.min_length} " if self.min_length > 1 else "")
        inc = ", strictly increasing" if self.increasing else ""
        return f"list of {n}{self.item.describe().replace('real', 'reals').replace('integer', 'integers')}{inc}"


@dataclass(frozen=True)
class Table:
    """A TOML table (checked further by whoever reads it)."""

    unit: str = ""
    what: str = "table"

    def check(self, value: Any) -> dict:
        if not isinstance(value, Mapping):
            raise Invalid(f"must be a table, not {_type_name(value)}")
        return dict(value)

    def describe(self) -> str:
        return self.what


def _type_name(value: Any) -> str:
    if isinstance(value, bool):
        return f"the boolean {toml_repr(value)}"
    if isinstance(value, str):
        return f"the string {toml_repr(value)}"
    if isinstance(value, float):
        return f"the float {value!r}"
    if isinstance(value, int):
        return f"the integer {value!r}"
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, (list, tuple)):
        return "a list"
    return type(value).__name__


@dataclass(frozen=True)
class Key:
    """A key of a configuration table: its kind, default (``REQUIRED`` if none) and meaning."""

    name: str
    kind: Any
    default: Any
    doc: str
    optional: bool = False  # the value may be absent without a default (None)


#: Default of a key that must be given.
REQUIRED = object()


def where(source: str, section: str, key: str | None = None, value: Any = None) -> str:
    """``"FILE: [section] key = value"`` (the start of every message about a value)."""
    text = f"{source}: [{section}]"
    if key is not None:
        text += f" {key}"
        if value is not None:
            text += f" = {toml_repr(value)}"
    return text


def check_value(kind, value: Any, source: str, section: str, key: str):
    """``kind.check(value)`` with the reason turned into an :class:`InputError` naming the key."""
    try:
        return kind.check(value)
    except Invalid as exc:
        raise InputError(f"{where(source, section, key, value)}: {exc}") from None


def check_table(table: Any, keys: Sequence[Key], source: str, section: str,
                error: type[InputError] = InputError) -> dict:
    """Check every key of ``table`` against ``keys``; returns the values, with the defaults of
    the keys not given (``REQUIRED`` keys must be given, optional ones are left out)."""
    if not isinstance(table, Mapping):
        raise error(f"{source}: [{section}] must be a table, not {_type_name(table)}")
    known = {k.name: k for k in keys}
    unknown = sorted(k for k in table if k not in known)
    if unknown:
        raise error(f"{where(source, section)} unknown key(s) {unknown}; allowed: "
                    f"{', '.join(sorted(known))}")
    out = {}
    for key in keys:
        if key.name in table:
            try:
                out[key.name] = key.kind.check(table[key.name])
            except Invalid as exc:
                raise error(f"{where(source, section, key.name, table[key.name])}: {exc}") from None
        elif key.default is REQUIRED:
            raise error(f"{where(source, section, key.name)}: missing (required, "
                        f"{describe(key.kind)})")
        elif key.default is not None:
            out[key.name] = key.default
    return out


def describe(kind) -> str:
    """Type and range of a kind in words, with its unit."""
    unit = getattr(kind, "unit", "")
    return kind.describe() + (f" ({unit})" if unit else "")


def first_non_finite(value: Any, path: str = "") -> str | None:
    """The dotted path of the first NaN or infinite number inside nested tables and lists."""
    if isinstance(value, float) and not math.isfinite(value):
        return path or "value"
    if isinstance(value, Mapping):
        for k, v in value.items():
            found = first_non_finite(v, f"{path}.{k}" if path else str(k))
            if found:
                return found
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            found = first_non_finite(v, f"{path}[{i}]")
            if found:
                return found
    return None


__all__ = ["Choice", "check_fields", "Flag", "Integer", "Invalid", "Key", "REQUIRED", "Real", "Reals", "Table",
           "Text", "Texts", "check_table", "check_value", "describe", "first_non_finite",
           "toml_repr", "where"]


def check_fields(obj: Any, keys: Sequence[Key], section: str) -> None:
    """Check (and convert in place) the fields of a dataclass ``obj`` named by ``keys``:
    the dataclasses of the API check what a configuration file would, with messages
    ``"[section] key = value: reason"``. Optional keys may be None."""
    for key in keys:
        value = getattr(obj, key.name)
        if value is None and (key.optional or key.default is None):
            continue
        try:
            sequence = isinstance(value, tuple) or type(value).__name__ == "ndarray"
            converted = key.kind.check(list(value) if sequence else value)
        except Invalid as exc:
            shown = list(value) if sequence else value
            raise InputError(f"[{section}] {key.name} = {toml_repr(shown)}: {exc}") from None
        if sequence:
            converted = tuple(converted)
        object.__setattr__(obj, key.name, converted)
