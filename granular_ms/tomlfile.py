"""Writing a run configuration as TOML (Python reads TOML, :mod:`tomllib`, but writes none).

:func:`dumps` writes the tables of a configuration as ``[table]`` sections, a table inside one
as ``[table.sub]``, and numbers as Python's shortest round-trip representation, so that
``tomllib.loads(dumps(data)) == data`` holds to the last bit of every float.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from typing import Any

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(name: str) -> str:
    return name if _BARE.match(str(name)) else json.dumps(str(name), ensure_ascii=False)


def value(v: Any) -> str:
    """One TOML value: a boolean, an integer, a finite float, a string, an array or an
    inline table (numpy scalars and arrays are taken as their Python values)."""
    if hasattr(v, "tolist") and not isinstance(v, (str, bytes)):
        v = v.tolist()
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"TOML: {v!r} is not a finite number")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{_key(k)} = {value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(value(x) for x in v) + "]"
    raise ValueError(f"TOML: cannot write a value of type {type(v).__name__}")


def _table(name: str, table: Mapping, lines: list[str]) -> None:
    lines.append(f"[{name}]")
    subtables = []
    for k, v in table.items():
        if isinstance(v, Mapping) and v and all(not isinstance(x, Mapping) for x in v.values()) \
                and _BARE.match(str(k)):
            subtables.append((k, v))
        else:
            lines.append(f"{_key(k)} = {value(v)}")
    for k, v in subtables:
        lines.append("")
        _table(f"{name}.{k}", v, lines)


def dumps(data: Mapping[str, Mapping], header: str = "") -> str:
    """``data`` (a mapping of table name → table) as TOML text, after ``header`` written as
    ``#`` comment lines."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    for name, table in data.items():
        if lines:
            lines.append("")
        _table(_key(name), table, lines)
    return "\n".join(lines) + "\n"


__all__ = ["dumps", "value"]
