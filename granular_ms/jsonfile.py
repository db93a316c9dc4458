"""Reading back the JSON files granular-ms writes (run.json, summary.json, calibration.json):
a file that is missing, not JSON, not an object, lacking a key or holding NaN or Infinity
(which Python's json reads without complaint) is named in one line instead of a bare
``JSONDecodeError`` or ``KeyError``."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

from granular_ms.errors import InputError


def _no_constants(name: str):
    raise ValueError(f"{name} is not a finite number")


def read_json(path: str | os.PathLike, required: Sequence[str] = (),
              error: type[Exception] = InputError) -> dict:
    """The JSON object in ``path``, with the ``required`` top-level keys; ``error`` otherwise."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise error(f"{path}: cannot be read: {exc.strerror or exc}") from None
    try:
        data = json.loads(text, parse_constant=_no_constants)
    except json.JSONDecodeError as exc:
        raise error(f"{path} line {exc.lineno} column {exc.colno}: not valid JSON: {exc.msg}") from None
    except ValueError as exc:
        raise error(f"{path}: {exc}") from None
    if not isinstance(data, dict):
        raise error(f"{path}: expected a JSON object, found {type(data).__name__}")
    missing = [k for k in required if k not in data]
    if missing:
        raise error(f"{path}: missing key {missing[0]!r}")
    return data


__all__ = ["read_json"]
