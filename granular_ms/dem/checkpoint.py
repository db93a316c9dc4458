"""Checkpoint files of a DEM run: the engine state plus the protocol's own state, one ``.npz``.

Arrays are stored under ``engine/<name>`` and ``extra/<name>``; everything else (engine scalars,
protocol state, history) as one JSON string ``info``. No pickles. Files are written atomically,
so a crash while writing leaves the previous checkpoint intact.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from granular_ms.atomic import atomic_write
from granular_ms.dem.engine import STATE_ARRAYS, Engine
from granular_ms.errors import InputError
from granular_ms.npzformat import open_npz

FORMAT = "granular-ms-dem-checkpoint"
FORMAT_VERSION = 1


class CheckpointError(InputError):
    """A checkpoint file is missing, of another format, or incomplete (the message names it)."""


def save_checkpoint(path: str | os.PathLike, engine: Engine, info: dict,
                    arrays: dict[str, np.ndarray] | None = None) -> Path:
    """Write ``engine``'s state, the JSON-serialisable ``info`` and extra ``arrays`` to ``path``."""
    state = engine.state_dict()
    data = {f"engine/{k}": v for k, v in state.items() if k != "scalars"}
    for k, v in (arrays or {}).items():
        data[f"extra/{k}"] = np.asarray(v)
    payload = {"engine": state["scalars"], "info": info}
    data["format"] = np.array(FORMAT)
    data["format_version"] = np.array(FORMAT_VERSION)
    data["info"] = np.array(json.dumps(payload))
    return atomic_write(path, lambda fh: np.savez(fh, **data))


def load_checkpoint(path: str | os.PathLike) -> tuple[Engine, dict, dict[str, np.ndarray]]:
    """Read a checkpoint; returns ``(engine, info, arrays)``."""
    path = Path(path)
    with open_npz(path, f"checkpoint {path}", CheckpointError) as npz:
        if "format" not in npz.files or str(npz["format"]) != FORMAT:
            raise CheckpointError(f"checkpoint {path}: not a {FORMAT} file")
        if int(npz["format_version"]) != FORMAT_VERSION:
            raise CheckpointError(f"checkpoint {path}: format_version {int(npz['format_version'])}, "
                                  f"expected {FORMAT_VERSION}")
        missing = [k for k in STATE_ARRAYS if f"engine/{k}" not in npz.files]
        if missing:
            raise CheckpointError(f"checkpoint {path}: missing engine array {missing[0]!r}")
        payload = json.loads(str(npz["info"]))
        state = {k: npz[f"engine/{k}"] for k in STATE_ARRAYS}
        state["scalars"] = payload["engine"]
        arrays = {k[len("extra/"):]: npz[k] for k in npz.files if k.startswith("extra/")}
    return Engine.from_state_dict(state), payload["info"], arrays


__all__ = ["CheckpointError", "FORMAT", "FORMAT_VERSION", "load_checkpoint", "save_checkpoint"]
