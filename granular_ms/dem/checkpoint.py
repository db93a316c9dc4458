"""Checkpoint files of a DEM run: the engine state plus the protocol's own state, one ``.npz``.

Arrays are stored under ``engine/<name>`` and ``extra/<name>``; everything else (engine scalars,
protocol state, history) as one JSON string ``info``. No pickles. Files are written atomically,
so a crash while writing leaves the previous checkpoint intact, and a write that fails (a full
disk, a file-size limit) is reported with the system's reason, naming the file.

Reading checks everything a restart relies on, so that an edited or damaged checkpoint is named
and refused rather than restarted: the JSON, its keys, every engine array's presence, dtype,
shape (``n`` particles, ``m`` contact pairs, 6 walls) and finiteness, and the contact pair indices
(in ``0..n−1``). A state holding NaN or inf is never restarted.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
from pathlib import Path

import numpy as np

from granular_ms.atomic import atomic_write
from granular_ms.dem.engine import STATE_ARRAYS, Engine
from granular_ms.errors import ComputationError, InputError
from granular_ms.npzformat import finite, open_npz, save_npz

FORMAT = "granular-ms-dem-checkpoint"
FORMAT_VERSION = 1

#: Shape of every engine array: "n" particles, "m" contact pairs, or a fixed length.
SHAPES = {
    "ids": ("n",), "pos": ("n", 3), "vel": ("n", 3), "omega": ("n", 3), "force": ("n", 3),
    "torque": ("n", 3), "radius": ("n",), "mass": ("n",), "inv_mass": ("n",),
    "inv_inertia": ("n",), "pos_nb": ("n", 3), "pair_i": ("m",), "pair_j": ("m",),
    "spring": ("m", 3), "pair_force": ("m", 3), "wall_pos": (6,), "wall_vel": (6,),
    "wall_mode": (6,), "wall_target": (6,), "wall_force": (6, 3), "wall_nc": (6,),
    "wall_fn": ("n", 6), "wall_int": (6,), "counters": (2,),
}
#: Engine scalars of ``info["engine"]``.
SCALARS = ("dt", "density", "skin", "servo_gain", "servo_vmax", "servo_integral_steps",
           "walls_active", "step_count", "contact")


class CheckpointError(InputError):
    """A checkpoint file is missing, of another format, or incomplete (the message names it)."""


class CheckpointWriteError(ComputationError):
    """A checkpoint could not be written (full disk, file-size limit, permissions)."""


def _os_error(exc: BaseException) -> OSError | None:
    """The OSError behind ``exc``: numpy's zip writer may hide it behind a ValueError."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, OSError):
            return exc
        exc = exc.__context__ or exc.__cause__
    return None


def save_checkpoint(path: str | os.PathLike, engine: Engine, info: dict,
                    arrays: dict[str, np.ndarray] | None = None) -> Path:
    """Write ``engine``'s state, the JSON-serialisable ``info`` and extra ``arrays`` to ``path``."""
    path = Path(path)
    state = engine.state_dict()
    data = {f"engine/{k}": v for k, v in state.items() if k != "scalars"}
    for k, v in (arrays or {}).items():
        data[f"extra/{k}"] = np.asarray(v)
    payload = {"engine": state["scalars"], "info": info}
    data["format"] = np.array(FORMAT)
    data["format_version"] = np.array(FORMAT_VERSION)
    data["info"] = np.array(json.dumps(payload))
    try:
        return atomic_write(path, lambda fh: save_npz(fh, data))
    except (OSError, ValueError) as exc:
        cause = _os_error(exc)
        if cause is None:
            raise
        reason = os.strerror(cause.errno) if cause.errno else str(cause)
        if cause.errno in (errno.ENOSPC, errno.EDQUOT):
            try:
                reason += f" ({shutil.disk_usage(path.parent).free / 2 ** 20:.1f} MB free)"
            except OSError:
                pass
        raise CheckpointWriteError(f"checkpoint {path}: could not be written: {reason}; the "
                                   "previous checkpoint is kept") from None


def _require(mapping, key: str, where: str, kind=None):
    if not isinstance(mapping, dict) or key not in mapping:
        raise CheckpointError(f"{where}: missing key {key!r}")
    value = mapping[key]
    if kind is not None and not isinstance(value, kind):
        raise CheckpointError(f"{where}: key {key!r} must be {getattr(kind, '__name__', kind)}, "
                              f"found {type(value).__name__}")
    return value


def _engine_state(npz, where: str) -> dict:
    state = {}
    for name, dtype in STATE_ARRAYS.items():
        a = npz[f"engine/{name}"]
        if not np.can_cast(a.dtype, np.dtype(dtype), casting="same_kind") or a.dtype.kind not in "iuf":
            raise CheckpointError(f"{where}: field 'engine/{name}' has dtype {a.dtype}, expected {np.dtype(dtype)}")
        state[name] = finite(np.asarray(a, dtype=dtype), where, f"engine/{name}", CheckpointError)
    n, m = len(state["ids"]), len(state["pair_i"])  # the particle ids and the pair list count
    for name, shape in SHAPES.items():
        want = tuple(n if d == "n" else m if d == "m" else d for d in shape)
        if state[name].shape != want:
            raise CheckpointError(f"{where}: field 'engine/{name}' has shape {state[name].shape}, "
                                  f"expected {want} ({n} particles, {m} contact pairs)")
    if n == 0:
        raise CheckpointError(f"{where}: no particles")
    for name in ("pair_i", "pair_j"):
        idx = state[name]
        if len(idx) and (idx.min() < 0 or idx.max() >= n):
            raise CheckpointError(f"{where}: field 'engine/{name}' holds particle indices outside "
                                  f"0..{n - 1}")
    if np.any(state["radius"] <= 0) or np.any(state["mass"] <= 0):
        raise CheckpointError(f"{where}: radii and masses must be > 0")
    return state


def load_checkpoint(path: str | os.PathLike) -> tuple[Engine, dict, dict[str, np.ndarray]]:
    """Read a checkpoint; returns ``(engine, info, arrays)``. Every problem is a
    :class:`CheckpointError` naming the file and the field or key."""
    path = Path(path)
    where = f"checkpoint {path}"
    with open_npz(path, where, CheckpointError) as npz:
        if "format" not in npz.files or npz.scalar("format", str) != FORMAT:
            raise CheckpointError(f"{where}: not a {FORMAT} file")
        version = npz.scalar("format_version", int)
        if version != FORMAT_VERSION:
            raise CheckpointError(f"{where}: format_version {version}, expected {FORMAT_VERSION}")
        missing = [k for k in STATE_ARRAYS if f"engine/{k}" not in npz.files]
        if missing:
            raise CheckpointError(f"{where}: missing engine array {missing[0]!r}")
        try:
            payload = json.loads(npz.scalar("info", str))
        except json.JSONDecodeError as exc:
            raise CheckpointError(f"{where}: field 'info' is not valid JSON ({exc})") from None
        scalars = _require(payload, "engine", f"{where}: field 'info'", dict)
        info = _require(payload, "info", f"{where}: field 'info'", dict)
        for key in SCALARS:
            _require(scalars, key, f"{where}: field 'info', table 'engine'")
        state = _engine_state(npz, where)
        state["scalars"] = scalars
        arrays = {k[len("extra/"):]: finite(npz[k], where, k, CheckpointError)
                  for k in npz.files if k.startswith("extra/")}
    try:
        engine = Engine.from_state_dict(state)
    except InputError as exc:
        raise CheckpointError(f"{where}: engine scalars: {exc}") from None
    except (TypeError, ValueError, KeyError) as exc:
        raise CheckpointError(f"{where}: engine scalars are malformed ({type(exc).__name__}: {exc})") from None
    for key in ("dt", "density", "skin", "servo_gain", "servo_vmax", "servo_integral_steps"):
        value = getattr(engine, key)
        if not np.isfinite(value) or (key in ("dt", "density") and value <= 0):
            raise CheckpointError(f"{where}: engine scalar {key!r} = {value!r} is not usable")
    if engine.step_count < 0:
        raise CheckpointError(f"{where}: engine scalar 'step_count' = {engine.step_count} is negative")
    return engine, info, arrays


__all__ = ["CheckpointError", "CheckpointWriteError", "FORMAT", "FORMAT_VERSION", "SHAPES",
           "load_checkpoint", "save_checkpoint"]
