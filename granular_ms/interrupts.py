"""Ctrl-C as one clean ``KeyboardInterrupt``, also while compiled (numba) code runs.

:func:`installed` makes SIGINT and SIGTERM (which ``mpirun`` sends its ranks when it is
interrupted) raise ``KeyboardInterrupt``, so that ``finally`` blocks run and a staged result
is discarded. Inside :func:`deferred` the signal only sets a flag, and the interrupt is raised
at the next :func:`check` or when the block ends: an exception raised while a compiled kernel
holds the interpreter comes out as chains of ``SystemError``, and one raised while a file is
being zipped leaves a broken file object behind, so the DEM runs inside :func:`deferred` and
checks between its compiled blocks.

Foreign code that would replace the SIGINT handler runs inside :func:`kept`: gmsh's Python
module sets SIGINT to the default action (gmsh 4.8, Debian 12: when it is imported; gmsh 4.13,
Debian 13: in ``gmsh.initialize``, whose ``finalize`` then fails to put the old handler back),
so that a Ctrl-C after the mesh was made killed the process outright, without a message, with
status -2 and its staging directory left behind.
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


@contextlib.contextmanager
def kept():
    """Inside the block, foreign Python code cannot replace the SIGINT handler (see the module
    docstring): ``signal.signal(SIGINT, ...)`` leaves it and returns it (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    replace = signal.signal

    def keep(signum, handler):
        if signum == signal.SIGINT:
            return signal.getsignal(signum)
        return replace(signum, handler)

    signal.signal = keep
    try:
        yield
    finally:
        signal.signal = replace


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


__all__ = ["check", "deferred", "installed", "kept"]
