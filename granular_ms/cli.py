"""The ``granular-ms`` command line: a thin layer over the public API.

Errors are reported here, once, for every command: a granular-ms error (bad input, exit 2;
failed computation, exit 1) or a system error (``OSError``, exit 1) as one line
``granular-ms COMMAND: error: MESSAGE`` (the traceback only with ``-v``), Ctrl-C as
``granular-ms COMMAND: interrupted`` (exit 130), anything else — a bug — with its traceback
(exit 1). Under ``mpirun`` the ranks agree on the outcome before they exit: the message of the
first rank that has one is printed once, by rank 0, and every rank exits with the worst code; a
rank whose peers do not answer (they wait in a collective it will never join) prints its message
and ends the job with ``MPI_Abort``, so no rank is left waiting. ``docs/errors-and-outputs.md`` has the details.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import logging
import os
import sys
import time
import traceback

from granular_ms import __version__, interrupts
from granular_ms.errors import GranularMSError

#: Sub-command modules under ``granular_ms.commands``, in the order ``--help`` lists them.
COMMANDS = ("info", "triaxial", "pivs", "dem", "dic", "demo")

#: Environment variables in which MPI launchers give the number of ranks.
_SIZE_VARIABLES = ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE", "MPI_LOCALNRANKS")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="granular-ms",
        description="Multiscale modelling of granular matter: grain-scale data (DEM, LIGGGHTS, "
        "3D-DIC) feeding a FEniCSx Drucker-Prager continuum.",
    )
    parser.add_argument("--version", action="version", version=f"granular-ms {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="log at DEBUG level; tracebacks with error messages")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"granular_ms.commands.{name}").register(sub)
    return parser


def _several_ranks() -> bool:
    """True when the launcher's environment says this process is one of several MPI ranks."""
    sizes = [os.environ.get(v, "") for v in _SIZE_VARIABLES]
    return any(s.isdigit() and int(s) > 1 for s in sizes)


def _mpi_world():
    """``MPI.COMM_WORLD`` when this process is one of several MPI ranks, else None."""
    if not _several_ranks():
        return None
    from mpi4py import MPI

    return MPI.COMM_WORLD if MPI.COMM_WORLD.size > 1 else None


def _rank() -> int | None:
    """This process's rank from the launcher's environment (None: not one of several ranks)."""
    if not _several_ranks():
        return None
    for variable in ("OMPI_COMM_WORLD_RANK", "PMIX_RANK", "PMI_RANK"):
        if os.environ.get(variable, "").isdigit():
            return int(os.environ[variable])
    return None


#: Open MPI's launchers, as ``/proc/PID/comm`` names them (the parent of the ranks on its machine).
_LAUNCHERS = ("mpirun", "mpiexec", "orterun", "prterun", "prte")


def _launcher() -> int | None:
    """The pid of Open MPI's ``mpirun`` when this process is rank 0 of several and ``mpirun``
    started it on this machine (its parent), else None: an interrupt is then reported through
    ``mpirun``'s own standard error (:func:`granular_ms.interrupts.installed`), since ``mpirun``
    drops the ranks' output once interrupted."""
    if _rank() != 0:
        return None
    parent = os.getppid()
    try:
        with open(f"/proc/{parent}/comm", encoding="utf-8") as fh:
            return parent if fh.read().strip() in _LAUNCHERS else None
    except OSError:
        return None


def _command_name(argv) -> str:
    """The command ``argv`` names (``dem triaxial``), for an interrupt before it is parsed."""
    words = [a for a in argv if not a.startswith("-")][:2]
    return " ".join(words if words[:1] in (["dem"], ["dic"], ["demo"]) else words[:1])


def _interrupted(name: str) -> str:
    return f"granular-ms {name}: interrupted" if name else "granular-ms: interrupted"


def _parse(parser: argparse.ArgumentParser, argv, comm) -> argparse.Namespace:
    """Parse ``argv``; under MPI only rank 0 prints usage errors (every rank exits)."""
    if comm is None or comm.rank == 0:
        return parser.parse_args(argv)
    with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
        return parser.parse_args(argv)


def _report(exc: BaseException, name: str, verbose: bool) -> tuple[int, str]:
    """Exit code and the text to print for ``exc`` (a traceback only for a bug or with -v)."""

    def tb() -> str:
        return "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))

    def line(text: str) -> str:
        return (tb() if verbose else "") + f"granular-ms {name}: {text}"

    def bug() -> str:
        return tb() + (f"granular-ms {name}: internal error ({type(exc).__name__}); please report "
                       "it with the traceback above")

    if isinstance(exc, KeyboardInterrupt):
        return 130, line("interrupted")
    if isinstance(exc, GranularMSError):
        cause = exc.__cause__
        if getattr(exc, "unexpected", False) and cause is not None and not isinstance(cause, OSError):
            return 1, bug()
        return exc.exit_code, line(f"error: {exc}")
    if isinstance(exc, OSError):
        where = f"{exc.filename}: " if exc.filename else ""
        return 1, line(f"error: {where}{exc.strerror or exc}")
    return 1, bug()


def _exit_status(exc: SystemExit, name: str) -> tuple[int, str | None]:
    """Exit code and text of a ``sys.exit`` inside a command, as Python itself reads it: None is
    success, an integer is the code, anything else is a message and exit 1 (Python prints it;
    kept silent, a failing rank would end with status 1 and no word)."""
    if exc.code is None:
        return 0, None
    if isinstance(exc.code, int):
        return exc.code, None
    return 1, f"granular-ms {name}: error: {exc.code}"


def _print(text: str | None) -> None:
    if text:
        print(text, file=sys.stderr, flush=True)


#: Tag of the message a reporting rank sends to rank 0.
_MESSAGE_TAG = 17


def _finish(comm, code: int, text: str | None, agreement, shown: bool = False) -> int:
    """Agree with the other ranks on the outcome, print once, exit with the worst code.

    Rank 0 prints the message (of the first rank that has one): ``mpirun`` forwards the output
    of the first rank that exits with an error, but may drop another rank's once it ends the
    job. Rank 0 leaves first, the others a moment later. ``shown``: this rank's interrupt line
    is another process's to print (:func:`granular_ms.interrupts.installed`); only a traceback
    (-v) is left.
    """
    from granular_ms.workflows import parallel

    if shown and text:
        text = text.rpartition("\n")[0] or None
    side = parallel.side_comm(comm)
    if agreement is None:
        agreement = parallel.agree(side, code, text is not None or shown,
                                   None if code == 0 else parallel.FAILURE_WAIT)
    if agreement is None:
        # the others wait in a collective this rank will never join: end the job
        _print(text)
        sys.stdout.flush()
        comm.Abort(code or 1)
    if agreement.code == 0:
        return 0
    reporter = agreement.reporter
    if reporter is None and comm.rank == 0:
        # no rank has a word to say (a code without a message): say that much, never nothing
        _print(f"granular-ms: failed with status {agreement.code} and no message")
    elif reporter == comm.rank == 0:
        _print(text)
    elif reporter == comm.rank:
        parallel.send_text(side, text, 0, _MESSAGE_TAG, parallel.FAILURE_WAIT)
    elif comm.rank == 0 and reporter is not None:
        got = parallel.receive_text(side, reporter, _MESSAGE_TAG, parallel.FAILURE_WAIT)
        _print(got if got is not None else f"granular-ms: rank {reporter} failed")
    # leave together, once the message is out (an agreement again, so that nothing can mix)
    parallel.agree(side, 0, False, parallel.FAILURE_WAIT)
    if comm.rank != 0:
        time.sleep(0.5)  # rank 0's exit decides what mpirun shows and returns
    sys.stdout.flush()
    return agreement.code


def main(argv: list[str] | None = None) -> int:
    """The command line; an interrupt from the start on (importing the commands, starting MPI)
    is reported as one line too."""
    argv = sys.argv[1:] if argv is None else list(argv)
    line = _interrupted(_command_name(argv))
    try:
        with interrupts.installed(line, _launcher()):
            code = _main(argv)
    except KeyboardInterrupt:  # before the command ran (or while the handler was put in place)
        code = _interrupted_exit(line, _rank() in (None, 0))
    except Exception as exc:  # start-up (MPI, the parser) failed before guarded ran
        code = _startup_failure(exc, _command_name(argv), "-v" in argv or "--verbose" in argv)
    return leave(code)


def _startup_failure(exc: Exception, name: str, verbose: bool) -> int:
    """Report a failure before the command's own error handling ran (starting MPI, building the
    parser) as every failure is reported, on the rank it happened on; under MPI the job is then
    ended, since the other ranks may wait in a collective this rank never joins."""
    code, text = _report(exc, name or "", verbose)
    _print(text.replace("granular-ms : ", "granular-ms: "))
    if _several_ranks():
        try:
            from mpi4py import MPI

            if MPI.Is_initialized() and not MPI.Is_finalized():
                MPI.COMM_WORLD.Abort(code)
        except ImportError:  # pragma: no cover - Debian's python3-mpi4py is a dependency
            pass
    return code


def leave(code: int) -> int:
    """``code``; but a rank of several that was interrupted (130) leaves at once, without
    ``MPI_Finalize``: ``mpirun`` is ending the job, and Open MPI 4's ``mpirun`` crashed now
    and then (a segmentation fault in ``PMIx_server_finalize``, status -11) when the ranks
    finalised MPI while it tore the job down. For the end of a program (``sys.exit(leave(...))``)."""
    if code == 130 and _several_ranks():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


def _interrupted_exit(line: str, reporter: bool) -> int:
    """Status 130 for an interrupt outside the command itself; ``line`` printed by the process
    that reports (rank 0: mpirun interrupts every rank, and they may not have met yet), unless
    a helper of :func:`granular_ms.interrupts.installed` has."""
    if reporter and not interrupts.announced():
        _print(line)
    return 130


def _main(argv: list[str]) -> int:
    comm = _mpi_world()
    if comm is not None:
        from granular_ms.workflows import parallel

        parallel.side_comm(comm)  # collective: every rank makes it now, at the same point
    parser = build_parser()
    args = _parse(parser, argv, comm)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
    )
    if not getattr(args, "func", None):
        if comm is None or comm.rank == 0:
            parser.print_help()
        return 2
    name = " ".join(filter(None, [args.command, getattr(args, f"{args.command}_command", None)]))
    return guarded(name, lambda: args.func(args), verbose=args.verbose, comm=comm)


def guarded(name: str, fn, verbose: bool = False, comm=False) -> int:
    """Run ``fn()`` as the command ``name`` and return its exit status, reporting a failure
    as the command line does (one line, once, every rank ending; see the module docstring).
    ``comm``: the MPI world when several ranks run (default: found from the environment)."""
    from granular_ms.workflows.parallel import PeerFailure, side_comm

    if comm is False:
        comm = _mpi_world()
        if comm is not None:
            side_comm(comm)
    code, text, agreement, shown = 0, None, None, False
    try:
        with interrupts.installed(_interrupted(name), None if comm is None else _launcher()):
            try:
                code = int(fn() or 0)
            except SystemExit as exc:  # sys.exit(None | int | message), also from a library
                code, text = _exit_status(exc, name)
            except BaseException as exc:  # every failure is reported, Ctrl-C too
                code, text = _report(exc, name, verbose)
                agreement = getattr(exc, "granular_ms_agreement", None)
                shown = isinstance(exc, KeyboardInterrupt) and interrupts.announced()
                if isinstance(exc, PeerFailure):
                    text = None  # the rank that failed reports it
            if comm is None:
                _print(text)
                return code
            return _finish(comm, code, text, agreement, shown)
    except KeyboardInterrupt:  # as the handler was put in place, or while the ranks agreed
        return _interrupted_exit(_interrupted(name), comm is None or comm.rank == 0)


if __name__ == "__main__":
    sys.exit(main())
