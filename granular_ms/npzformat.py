"""Opening the versioned ``.npz`` files of granular-ms (checkpoints, PIV histories, snapshots)."""

from __future__ import annotations

import os

import numpy as np


def open_npz(path: str | os.PathLike, where: str, error: type[Exception]):
    """``np.load(path)`` without pickles; a missing or unreadable file raises ``error``.

    ``where`` starts the message (e.g. ``"checkpoint <path>"``). Returns the open
    :class:`numpy.lib.npyio.NpzFile`, to be used as a context manager by the caller.
    """
    try:
        return np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise error(f"{where}: no such file") from None
    except (OSError, ValueError) as exc:
        raise error(f"{where}: not a readable .npz file ({exc})") from None


__all__ = ["open_npz"]
