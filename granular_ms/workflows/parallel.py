"""Serial work inside an MPI run: do it on rank 0, let the other ranks wait without spinning.

The built-in DEM is serial. Under ``mpirun -n N`` rank 0 runs it while the other ranks wait in
:func:`on_root`, which polls a non-blocking barrier with short sleeps: a blocking ``bcast``
would busy-poll and take a core from the DEM on a small machine. The result (anything
picklable) or the error is then broadcast, so every rank returns the same value or raises
:class:`RootError` (on one rank too, so that callers see one error type).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")

#: Seconds between two polls of a waiting rank.
POLL = 0.05


class RootError(RuntimeError):
    """The work done on rank 0 failed; the message carries rank 0's error."""


def on_root(comm, fn: Callable[[], T], what: str = "work on rank 0") -> T:
    """``fn()`` on rank 0 of ``comm``; every rank returns its result (or raises RootError)."""
    result, error, original = None, None, None
    if comm is None or comm.size == 1:
        try:
            return fn()
        except Exception as exc:
            raise RootError(f"{what} failed: {type(exc).__name__}: {exc}") from exc
    if comm.rank == 0:
        try:
            result = fn()
        except Exception as exc:  # re-raised on every rank below
            error, original = f"{type(exc).__name__}: {exc}", exc
    request = comm.Ibarrier()
    while not request.Test():
        time.sleep(POLL)
    result, error = comm.bcast((result, error) if comm.rank == 0 else None, root=0)
    if error is not None:
        raise RootError(f"{what} failed on rank 0: {error}") from original
    return result


__all__ = ["POLL", "RootError", "on_root"]
