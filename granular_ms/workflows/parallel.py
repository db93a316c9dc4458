"""Serial work inside an MPI run, and ranks agreeing that a run failed.

The built-in DEM is serial. Under ``mpirun -n N`` rank 0 runs it while the other ranks wait in
:func:`on_root`, which polls a non-blocking barrier with short sleeps: a blocking ``bcast``
would busy-poll and take a core from the DEM on a small machine. The result (anything
picklable) or the error is then broadcast, so every rank returns the same value or raises.

:func:`agree` is how ranks learn that one of them failed: every rank posts its exit code in a
non-blocking reduction on a communicator of its own (:func:`side_comm`, so that it cannot be
confused with the application's collectives) and waits for the others, a failing rank only
for a bounded time: if the others do not arrive they are stuck in a collective the failing
rank will never join, and the caller ends the job (``Abort``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

from granular_ms.errors import GranularMSError

T = TypeVar("T")

#: Seconds between two polls of a waiting rank.
POLL = 0.05
#: Seconds a failing rank waits for the others to report before the job is ended. Ranks that
#: fail together arrive within moments of each other, but on a loaded machine (more ranks than
#: cores) a rank can be descheduled for seconds; with 3 s an agreement was once missed, the job
#: aborted and its message lost.
FAILURE_WAIT = 10.0


class RootError(GranularMSError, RuntimeError):
    """Work done on rank 0 failed; raised on the ranks that did not do it.

    ``exit_code`` is the original error's. ``unexpected`` is true when the original was not a
    granular-ms error (a bug, or a failure of the system such as a full disk).
    """

    def __init__(self, message: str, exit_code: int = 1, unexpected: bool = False):
        super().__init__(message)
        self.exit_code = exit_code
        self.unexpected = unexpected


class PeerFailure(GranularMSError):
    """Another rank failed and reports it; this rank stops without a message of its own."""

    def __init__(self, exit_code: int, rank: int):
        super().__init__(f"rank {rank} failed")
        self.exit_code = exit_code
        self.rank = rank


def _wait(request, timeout: float | None) -> bool:
    """Poll ``request`` with short sleeps; false when ``timeout`` seconds pass first."""
    t0 = time.monotonic()
    while not request.Test():
        if timeout is not None and time.monotonic() - t0 > timeout:
            return False
        time.sleep(POLL)
    return True


def on_root(comm, fn: Callable[[], T], what: str = "work on rank 0") -> T:
    """``fn()`` on rank 0 of ``comm``; every rank returns its result, or raises.

    A granular-ms error of ``fn`` is re-raised as it is on rank 0 and as an error of the same
    class, message and exit code on the other ranks (a :class:`RootError` if the class cannot
    be made from a message). Any other exception becomes a
    :class:`RootError` naming ``what`` on every rank, chained to the original on rank 0.
    """
    if comm is None or comm.size == 1:
        try:
            return fn()
        except (GranularMSError, KeyboardInterrupt):
            raise
        except Exception as exc:
            raise RootError(f"{what} failed: {type(exc).__name__}: {exc}", 1, True) from exc
    result, error, original = None, None, None
    if comm.rank == 0:
        try:
            result = fn()
        except GranularMSError as exc:  # re-raised on every rank below
            error, original = (type(exc), str(exc), exc.exit_code, False), exc
        except Exception as exc:
            error, original = (RootError, f"{what} failed on rank 0: {type(exc).__name__}: {exc}",
                               1, True), exc
        except KeyboardInterrupt:
            # mpirun interrupts every rank: the others leave their barrier below too; join it,
            # so that no collective is left pending (Open MPI prints errors for one at exit)
            _ABANDONED.append(comm.Ibarrier())
            raise
    barrier = comm.Ibarrier()
    try:
        _wait(barrier, None)
    except KeyboardInterrupt:
        _ABANDONED.append(barrier)  # rank 0 joins it (above); MPI owns the request until then
        raise
    result, error = comm.bcast((result, error) if comm.rank == 0 else None, root=0)
    if error is not None:
        cls, message, code, unexpected = error
        if comm.rank == 0 and not unexpected:
            raise original
        raise _same_error(cls, message, code, unexpected) from original
    return result


def _same_error(cls, message: str, code: int, unexpected: bool) -> GranularMSError:
    """An error of rank 0's class (so that callers catch the same type on every rank)."""
    if not unexpected and cls is not RootError:
        try:
            err = cls(message)
        except TypeError:  # a class with another constructor
            pass
        else:
            err.exit_code = code
            return err
    return RootError(message, code, unexpected)


_SIDE: dict = {}
_ABANDONED: list = []


def side_comm(comm):
    """A duplicate of ``comm`` kept for :func:`agree` (collective on its first call)."""
    key = comm.py2f()
    if key not in _SIDE:
        _SIDE[key] = comm.Dup()
    return _SIDE[key]


@dataclass(frozen=True)
class Agreement:
    """What the ranks agreed on: the worst exit code and the first rank with a message."""

    code: int
    reporter: int | None


def agree(comm, code: int, has_message: bool, timeout: float | None) -> Agreement | None:
    """Every rank of ``comm`` (a :func:`side_comm`) gives its exit code; returns the largest
    one and the lowest rank that has a message to print, or None when the other ranks did not
    all arrive within ``timeout`` seconds (``None``: wait for them)."""
    import numpy as np
    from mpi4py import MPI

    mine = np.array([code, comm.size - comm.rank if has_message else 0], dtype=np.int64)
    worst = np.zeros(2, dtype=np.int64)
    request = comm.Iallreduce(mine, worst, op=MPI.MAX)
    if not _wait(request, timeout):
        # MPI may still write into the buffers: keep them alive until the process ends
        _ABANDONED.append((request, mine, worst))
        return None
    return Agreement(int(worst[0]), comm.size - int(worst[1]) if worst[1] else None)


def send_text(comm, text: str, dest: int, tag: int, timeout: float) -> bool:
    """Send ``text`` to ``dest``; false when it was not taken within ``timeout`` seconds."""
    request = comm.isend(text, dest=dest, tag=tag)
    if _wait(request, timeout):
        return True
    _ABANDONED.append((request, text))
    return False


def receive_text(comm, source: int, tag: int, timeout: float) -> str | None:
    """The text ``source`` sends with ``tag``, or None when none came within ``timeout``."""
    t0 = time.monotonic()
    while not comm.Iprobe(source=source, tag=tag):
        if time.monotonic() - t0 > timeout:
            return None
        time.sleep(POLL)
    return comm.recv(source=source, tag=tag)


def world():
    """``MPI.COMM_WORLD``, or None when mpi4py is not installed."""
    try:
        from mpi4py import MPI
    except ImportError:  # pragma: no cover - Debian's python3-mpi4py is a dependency
        return None
    return MPI.COMM_WORLD


__all__ = ["Agreement", "FAILURE_WAIT", "POLL", "PeerFailure", "RootError", "agree", "on_root",
           "receive_text", "send_text", "side_comm", "world"]
