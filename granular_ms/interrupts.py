"""Ctrl-C as one clean ``KeyboardInterrupt``, also while compiled (numba) code runs.

:func:`installed` makes SIGINT and SIGTERM (which ``mpirun`` sends its ranks when it is
interrupted) raise ``KeyboardInterrupt``, so that ``finally`` blocks run and a staged result
is discarded. Inside :func:`deferred` the signal only sets a flag, and the interrupt is raised
at the next :func:`check` or when the block ends: an exception raised while a compiled kernel
holds the interpreter comes out as chains of ``SystemError``, and one raised while a file is
being zipped leaves a broken file object behind, so the DEM runs inside :func:`deferred` and
checks between its compiled blocks. An interrupt is also raised a moment later when it comes
where the code around would turn it into something else (:data:`_HELD_IN`): while a module is
imported (numpy makes an ``ImportError`` with a traceback of an exception raised while its C
extension loads; the command line imports its commands, MPI and dolfinx at start-up or on first
use), while a ``__repr__`` runs (pybind11 makes it the ``TypeError`` of a call whose arguments
match no overload, with their reprs in the message, and dolfinx 0.5 catches that to try the
next overload: creating a mesh, a function space or a boundary condition lost the interrupt),
or a ``__del__`` (Python reports it as ignored).

Foreign code that would replace the SIGINT handler runs inside :func:`kept`: gmsh's Python
module sets SIGINT to the default action (gmsh 4.8, Debian 12: when it is imported; gmsh 4.13,
Debian 13: in ``gmsh.initialize``, whose ``finalize`` then fails to put the old handler back),
so that a Ctrl-C after the mesh was made killed the process outright, without a message, with
status -2 and its staging directory left behind.

Under ``mpirun``, rank 0 passes :func:`installed` the launcher's pid: the interrupt's one line
is then written by a helper process, straight to the launcher's own standard error. Open MPI's
launcher, once interrupted, no longer forwards what the ranks print (Open MPI 5: from that
moment on; it sends them SIGTERM 0.25 s later and SIGKILL 0.5 s later; Open MPI 4: SIGTERM
after 1 s, SIGKILL after 2 s), and a rank whose interpreter is held by compiled code or blocked
in an MPI collective cannot print in time anyway. The helper joins the launcher's process
group, so it receives the terminal's Ctrl-C together with the launcher, and only that: when
the launcher ends the job for another reason (a rank's ``MPI_Abort`` after its own message, a
rank that failed) it signals the ranks alone, and nothing is added to their report. Rank 0 then
leaves the interrupt line to the helper.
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
_ended: list = []

#: The helper of :func:`installed`: in the launcher's process group, it writes the line
#: (argv[1]) once SIGINT or SIGTERM reaches that group, until rank 0 ends (end of file on stdin).
#: It starts with the signals blocked (inherited), so that none is lost while Python starts.
_HELPER = """import os, signal, sys
line = [sys.argv[1].encode() + b"\\n"]
def say(signum, frame):
    try:
        os.write(2, line.pop())
    except (IndexError, OSError):  # said once already, or nowhere to say it
        pass
for sig in (signal.SIGINT, signal.SIGTERM):
    signal.signal(sig, say)
signal.pthread_sigmask(signal.SIG_UNBLOCK, (signal.SIGINT, signal.SIGTERM))
while os.read(0, 64):
    pass
"""


#: Functions inside which an interrupt is not raised but sent again a moment later (see the
#: module docstring); numpy's arrays are represented by ``_array_repr_implementation``.
_HELD_IN = frozenset({"__repr__", "__str__", "__del__", "_array_repr_implementation",
                      "_array_str_implementation"})


def _held_here(frame) -> bool:
    """True while a module is imported (importlib's machinery is on the stack) or a function of
    :data:`_HELD_IN` runs."""
    while frame is not None:
        code = frame.f_code
        if code.co_name in _HELD_IN or code.co_filename.startswith("<frozen importlib._bootstrap"):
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
    if _held_here(frame):  # the same signal again in a moment, until that is over
        again = threading.Timer(0.05, _thread.interrupt_main, (signum,))
        again.daemon = True
        again.start()
        return
    raise KeyboardInterrupt


def _start_helper(line: str, launcher: int):
    """The helper of :func:`installed` and the write end of its stdin, or None."""
    try:
        stderr = os.open(f"/proc/{launcher}/fd/2", os.O_WRONLY | os.O_APPEND | os.O_CLOEXEC)
    except OSError:
        return None
    read, write = os.pipe()
    try:
        helper = subprocess.Popen([sys.executable, "-I", "-S", "-c", _HELPER, line], stdin=read,
                                  stdout=subprocess.DEVNULL, stderr=stderr,
                                  process_group=os.getpgid(launcher))
    except (OSError, subprocess.SubprocessError):
        os.close(write)
        return None
    finally:
        os.close(read)
        os.close(stderr)
    return helper, write


@contextlib.contextmanager
def installed(line: str | None = None, launcher: int | None = None):
    """Route SIGINT and SIGTERM to :func:`_handler` inside the block (main thread only).

    ``launcher``: the pid of the ``mpirun`` that started this process, rank 0, on this machine;
    a helper then writes ``line`` to its standard error when it is interrupted (see the module
    docstring), and :func:`announced` tells this process that the line is not its to print.
    The signals are blocked while this is set up: one that came meanwhile is raised as the
    block is entered, so the caller catches ``KeyboardInterrupt`` around the ``with``.
    """
    global _helper, _announced
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    signals = (signal.SIGINT, signal.SIGTERM)
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, signals)  # none is lost in between
    try:
        helper = None
        if line is not None and launcher is not None and _helper is None:
            helper = _start_helper(line, launcher)
            if helper is not None:
                _helper, _announced = helper, False
        previous = {sig: signal.signal(sig, _handler) for sig in signals}
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if helper is not None:
            _helper = None
            os.close(helper[1])  # the helper ends; it is not waited for (a wait could be cut)
            _ended.append(helper[0])  # nor dropped: Popen warns of a child it has not waited for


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


def announced() -> bool:
    """True when this process was interrupted while a helper of :func:`installed` was there to
    write the line (it has, if the launcher was interrupted; else the launcher ends the job
    for a reason another rank reports)."""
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


__all__ = ["announced", "check", "deferred", "installed", "kept"]
