"""Opening and writing the versioned ``.npz`` files of granular-ms (checkpoints, PIV histories,
snapshots).

A ``.npz`` is a zip archive of ``.npy`` members, read lazily: a truncated or edited file may
open and fail only when a member is read, with ``zipfile.BadZipFile``, ``zlib.error``,
``EOFError`` or a ``ValueError`` that names no file. :func:`open_npz` returns a
:class:`CheckedNpz` whose every read turns those into the caller's error naming the file and the
member, and :func:`finite` checks that a member holds no NaN or inf.
"""

from __future__ import annotations

import os
import zipfile
import zlib

import numpy as np

#: What numpy and zipfile raise on a damaged archive or member.
DAMAGED = (zipfile.BadZipFile, zlib.error, EOFError, ValueError, OSError, KeyError)


class CheckedNpz:
    """An open ``.npz`` whose reads raise ``error`` naming ``where`` and the member."""

    def __init__(self, npz, where: str, error: type[Exception]):
        self._npz, self.where, self._error = npz, where, error

    @property
    def files(self) -> list[str]:
        return self._npz.files

    def __contains__(self, key: str) -> bool:
        return key in self._npz.files

    def __getitem__(self, key: str) -> np.ndarray:
        if key not in self._npz.files:
            raise self._error(f"{self.where}: missing field {key!r}")
        try:
            return self._npz[key]
        except DAMAGED as exc:
            raise self._error(f"{self.where}: field {key!r} cannot be read, the file is damaged "
                              f"(truncated?): {type(exc).__name__}: {exc}") from None

    def scalar(self, key: str, kind: type = float):
        """The single value of member ``key`` as ``kind`` (``int``, ``float``, ``str``)."""
        value = self[key]
        try:
            if value.ndim != 0:
                raise ValueError(f"shape {value.shape}")
            return kind(value[()]) if kind is not str else str(value)
        except (TypeError, ValueError, OverflowError) as exc:
            raise self._error(f"{self.where}: field {key!r} must be a single {kind.__name__} "
                              f"({exc})") from None

    def get(self, key: str, default=None):
        return self[key] if key in self._npz.files else default

    def close(self) -> None:
        self._npz.close()

    def __enter__(self) -> "CheckedNpz":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_npz(path: str | os.PathLike, where: str, error: type[Exception]) -> CheckedNpz:
    """``np.load(path)`` without pickles; a missing, unreadable or damaged file raises ``error``.

    ``where`` starts the message (e.g. ``"checkpoint <path>"``). Returns a :class:`CheckedNpz`,
    to be used as a context manager by the caller.
    """
    try:
        with open(path, "rb") as f:
            magic = f.read(4)
        if magic != b"PK\x03\x04":  # every zip archive, hence every .npz, starts so
            raise error(f"{where}: is not a valid .npz file (not a zip archive"
                        + (", the file is empty)" if not magic else ")"))
        npz = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise error(f"{where}: no such file") from None
    except IsADirectoryError:
        raise error(f"{where}: is a directory, not a .npz file") from None
    except PermissionError:
        raise error(f"{where}: permission denied") from None
    except DAMAGED as exc:
        raise error(f"{where}: is not a valid .npz file (truncated?): {type(exc).__name__}: {exc}") from None
    if not isinstance(npz, np.lib.npyio.NpzFile):  # a bare .npy array under a .npz name
        raise error(f"{where}: is a .npy array, not a .npz archive")
    return CheckedNpz(npz, where, error)


def finite(array: np.ndarray, where: str, key: str, error: type[Exception]) -> np.ndarray:
    """``array`` unchanged, or ``error`` when a float member holds NaN or inf."""
    if np.issubdtype(array.dtype, np.floating) and not np.all(np.isfinite(array)):
        bad = int(np.count_nonzero(~np.isfinite(array)))
        raise error(f"{where}: field {key!r} holds {bad} NaN or infinite value(s)")
    return array


class _Recording:
    """A file that keeps the first OSError of a write and lets the rest of the writes pass, so
    that numpy's zip writer finishes instead of failing again in its destructor ("seek of closed
    file"), and the system's reason is reported once."""

    def __init__(self, fh):
        self.fh, self.error = fh, None

    def _guard(self, call, fallback):
        if self.error is None:
            try:
                return call()
            except OSError as exc:
                self.error = exc
        return fallback()

    def write(self, data):
        return self._guard(lambda: self.fh.write(data), lambda: len(data))

    def flush(self):
        return self._guard(self.fh.flush, lambda: None)

    def seek(self, *args):
        return self._guard(lambda: self.fh.seek(*args), lambda: 0)

    def __getattr__(self, name):
        return getattr(self.fh, name)


def save_npz(fh, data: dict) -> None:
    """``np.savez(fh, **data)``; a failed write raises its OSError once, cleanly."""
    recording = _Recording(fh)
    np.savez(recording, **data)
    if recording.error is not None:
        raise recording.error


__all__ = ["CheckedNpz", "finite", "open_npz", "save_npz"]
