"""Ctrl-C as one clean ``KeyboardInterrupt``, also while compiled (numba) code runs.

:func:`installed` makes SIGINT and SIGTERM (which ``mpirun`` sends its ranks when it is
interrupted) raise ``KeyboardInterrupt``, so that ``finally`` blocks run and a staged result
is discarded. Inside :func:`deferred` the signal only sets a flag, and the interrupt is raised
at the next :func:`check` or when the block ends: an exception raised while a compiled kernel
holds the interpreter comes out as chains of ``SystemError``, and one raised while a file is
being zipped leaves a broken file object behind, so the DEM runs inside :func:`deferred` and
checks between its compiled blocks.
"""

from __future__ import annotations

import contextlib
import signal
import threading

_depth = 0
_pending = False


def _handler(signum, frame):
    global _pending
    if _depth:
        _pending = True
        return
    raise KeyboardInterrupt


@contextlib.contextmanager
def installed():
    """Route SIGINT and SIGTERM to :func:`_handler` inside the block (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, _handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def check() -> None:
    """Raise the interrupt held by :func:`deferred` now (a safe point between two steps)."""
    global _pending
    if _pending:
        _pending = False
        raise KeyboardInterrupt


@contextlib.contextmanager
def deferred():
    """Hold an interrupt arriving inside the block until the block ends, then raise it."""
    global _depth, _pending
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
    if _depth == 0 and _pending:
        _pending = False
        raise KeyboardInterrupt


__all__ = ["check", "deferred", "installed"]
