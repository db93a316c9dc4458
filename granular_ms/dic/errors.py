"""The one exception of the DIC package: bad input, named by file, line and field."""

from __future__ import annotations

from pathlib import Path

from granular_ms.errors import InputError


class DicError(InputError):
    """A DIC file, data set or analysis request that cannot be used.

    The message says where: ``"FILE line N: expected X, found Y"`` for file content, the
    directory for data-set problems, the option for bad settings.
    """


def where(path: str | Path, line: int | None = None) -> str:
    """``"FILE"`` or ``"FILE line N"`` for messages."""
    return f"{path}" if line is None else f"{path} line {line}"
