"""Ctrl-C as one clean ``KeyboardInterrupt``, also while compiled (numba) code runs.

:func:`installed` makes SIGINT and SIGTERM (which ``mpirun`` sends its ranks when it is
interrupted) raise ``KeyboardInterrupt``, so that ``finally`` blocks run and a staged result
is discarded. Inside :func:`deferred` the signal only sets a flag, and the interrupt is raised
at the next :func:`check` or when the block ends: an exception raised while a compiled kernel
holds the interpreter comes out as chains of ``SystemError``, and one raised while a file is
being zipped leaves a broken file object behind, so the DEM runs inside :func:`deferred` and
checks between its compiled blocks. An interrupt while a module is being imported is raised
once the import is over: numpy, for one, turns an exception raised while its C extension loads
into an ``ImportError`` with a traceback (the command line imports its commands, MPI and dolfinx
at start-up or on first use).

Foreign code that would replace the SIGINT handler runs inside :func:`kept`: gmsh's Python
module sets SIGINT to the default action (gmsh 4.8, Debian 12: when it is imported; gmsh 4.13,
Debian 13: in ``gmsh.initialize``, whose ``finalize`` then fails to put the old handler back),
so that a Ctrl-C after the mesh was made killed the process outright, without a message, with
status -2 and its staging directory left behind.

Under ``mpirun``, rank 0 runs inside :func:`announcing`: the interrupt's one line is written at
the moment the signal arrives, by a helper process, straight to the launcher's own standard
error. Open MPI's launcher, once interrupted, no longer forwards what the ranks print (Open MPI
5: from that moment on; it sends them SIGTERM 0.25 s later and SIGKILL 0.5 s later; Open MPI 4:
SIGTERM after 1 s, SIGKILL after 2 s), and a rank whose interpreter is held by compiled code or
blocked in an MPI collective cannot print in time anyway. Python's own C-level handler writes
the signal's number to its wakeup descriptor at once, without the interpreter; the helper
waits on that pipe, in a session of its own so that the launcher's kill does not reach it.
"""

from __future__ import annotations

import _thread
import contextlib
import os
import signal
import subprocess
import sys
import threading

_depth = 0
_pending = False
_helper = None
_announced = False

#: The helper of :func:`announcing`: writes the line (argv[1]) once a SIGINT or SIGTERM number
#: arrives on stdin, and reads on to the end of file (a closed pipe would make Python complain
#: of every later signal).
_HELPER = """import os, sys
line = sys.argv[1].encode() + b"\\n"
for chunk in iter(lambda: os.read(0, 64), b""):
    if line and {2, 15} & set(chunk):
        os.write(2, line)
        line = b""
"""


def _importing(frame) -> bool:
    """True while a module is being imported (importlib's machinery is on the stack)."""
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib._bootstrap"):
            return True
        frame = frame.f_back
    return False


def _handler(signum, frame):
    global _pending, _announced
    if _helper is not None:
        _announced = True
    if _depth:
        _pending = True
        return
    if _importing(frame):  # the same signal again in a moment, until the import is over
        again = threading.Timer(0.05, _thread.interrupt_main, (signum,))
        again.daemon = True
        again.start()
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


@contextlib.contextmanager
def announcing(line: str, fd: int | None):
    """Inside the block, the first SIGINT or SIGTERM writes ``line`` to the descriptor ``fd``
    at once, whatever this process is doing (see the module docstring); ``fd`` is closed here.
    Nothing is done with ``fd`` None, off the main thread, or inside another such block."""
    global _helper, _announced
    if fd is None or _helper is not None or threading.current_thread() is not threading.main_thread():
        if fd is not None:
            os.close(fd)
        yield
        return
    read, write = os.pipe()
    try:
        os.set_blocking(write, False)
        helper = subprocess.Popen([sys.executable, "-I", "-S", "-c", _HELPER, line], stdin=read,
                                  stdout=subprocess.DEVNULL, stderr=fd, start_new_session=True)
    except OSError:
        helper = None
        os.close(write)
    finally:
        os.close(read)
        os.close(fd)
    if helper is None:
        yield
        return
    previous = signal.set_wakeup_fd(write, warn_on_full_buffer=False)
    _helper, _announced = helper, False
    try:
        yield
    finally:
        # not waited for: it ends at end of file, and a wait here could itself be interrupted
        _helper = None
        signal.set_wakeup_fd(previous)
        os.close(write)


def announced() -> bool:
    """True when an interrupt this process received was written out by :func:`announcing`."""
    return _announced


def check() -> None:
    """Raise the interrupt held by :func:`deferred` now (a safe point between two steps)."""
    global _pending
    if _pending:
        _pending = False
        raise KeyboardInterrupt


@contextlib.contextmanager
def deferred():
    """Hold an interrupt arriving inside the block until the block ends, then raise it; also
    in place of an error that ends the block meanwhile, which it most likely caused (Ctrl-C
    reaches the whole process group: a compiler that FFCx runs dies of it, say)."""
    global _depth, _pending
    _depth += 1
    try:
        yield
    except BaseException as exc:
        _depth -= 1
        if _depth == 0 and _pending:
            _pending = False
            if not isinstance(exc, KeyboardInterrupt):
                raise KeyboardInterrupt from exc
        raise
    _depth -= 1
    if _depth == 0 and _pending:
        _pending = False
        raise KeyboardInterrupt


__all__ = ["announced", "announcing", "check", "deferred", "installed", "kept"]
