"""A result directory written as a unit.

A command writes its results into a fresh *staging* directory next to ``--out``
(``PARENT/.NAME.staging-HOST-PID-XXXX``) and, only when every rank has succeeded, moves it into
place: the previous result is first renamed aside (``.NAME.previous-XXXX``), the staging
directory renamed to ``NAME``, and the previous result removed last. A run that fails, is
interrupted or finds the disk full removes its staging directory and leaves ``--out`` as it
was; a rerun with fewer outputs leaves no stale files, since nothing of the old result is
kept unless asked for (``carry``: caches such as a demo's DEM run, copied into the staging
directory at the start).

A resumable run (``keep_partial``) keeps its staging directory when it fails, as
``.NAME.partial``, so that it can be continued; :func:`partial_path` names it.

Under MPI everything touching the file system happens on rank 0; the ranks learn the outcome
by broadcast, and agree on success before the rename (:func:`granular_ms.workflows.parallel.
agree`), so no rank is left waiting and no rank renames a result another rank failed to write.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import socket
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path

from granular_ms import interrupts
from granular_ms.errors import ComputationError, GranularMSError, InputError
from granular_ms.workflows import parallel

log = logging.getLogger(__name__)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def partial_path(out: str | os.PathLike) -> Path:
    """Where a failed resumable run into ``out`` keeps its work."""
    out = Path(os.path.abspath(out))
    return out.parent / f".{out.name}.partial"


def _staging_prefix(out: Path) -> str:
    return f".{out.name}.staging-"


def _owner() -> str:
    """``HOST-PID`` of this process, as staging directories are named (no dashes in HOST)."""
    return f"{socket.gethostname().replace('-', '_')}-{os.getpid()}"


def _gone(pid: int) -> bool:
    """True when process ``pid`` has ended: it does not exist, or it is a zombie (killed, and
    not yet reaped: Open MPI 5's mpirun, interrupted, exits without reaping the ranks it
    killed, and a rerun may start before init has)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as fh:
            return fh.read().rpartition(")")[2].split()[0] == "Z"
    except FileNotFoundError:
        return True
    except (OSError, IndexError):
        return False


def _remove_dead_stagings(out: Path) -> None:
    """Staging directories of runs that were killed (their process is gone) on this machine."""
    host = _owner().rsplit("-", 1)[0]
    for path in out.parent.glob(f"{_staging_prefix(out)}{host}-*"):
        pid = path.name[len(_staging_prefix(out)) + len(host) + 1:].split("-")[0]
        if pid.isdigit() and int(pid) != os.getpid() and _gone(int(pid)):
            shutil.rmtree(path, ignore_errors=True)


def check_target(out: str | os.PathLike, option: str = "--out",
                 inputs: Sequence[str | os.PathLike] = ()) -> Path:
    """``out`` as an absolute path, or an :class:`InputError` naming ``option`` when it cannot
    be a result directory: an existing file, the file system root, the current directory or
    one of its parents, or a directory holding one of ``inputs``."""
    given = out
    out = Path(os.path.abspath(out))
    if out == out.parent:
        raise InputError(f"{option} {given}: the root directory cannot be a result directory")
    if out.exists() and not out.is_dir():
        raise InputError(f"{option} {given}: exists and is not a directory")
    cwd = Path(os.path.abspath(os.getcwd()))
    if out == cwd or out in cwd.parents:
        raise InputError(f"{option} {given}: is the current directory or holds it; name a "
                         "directory of its own")
    for item in inputs:
        path = Path(os.path.abspath(item))
        if path == out or out in path.parents:
            raise InputError(f"{option} {given}: holds the input {item}; name another directory")
    return out


def _make_parents(parent: Path, option: str, given) -> list[Path]:
    """Create ``parent`` and its missing ancestors; returns those created (deepest last)."""
    missing = []
    p = parent
    while not p.exists():
        missing.append(p)
        p = p.parent
    if not p.is_dir():
        raise InputError(f"{option} {given}: {p} is not a directory")
    created = []
    for d in reversed(missing):
        try:
            d.mkdir()
        except FileExistsError:
            continue
        except OSError as exc:
            _remove_empty(created)
            raise InputError(f"{option} {given}: cannot create {d}: {exc.strerror}") from None
        created.append(d)
    return created


def _remove_empty(dirs: list[Path]) -> None:
    for d in reversed(dirs):
        try:
            d.rmdir()
        except OSError:
            break


def _copy(src: Path, dst: Path) -> None:
    if src.is_dir():
        shutil.copytree(src, dst, symlinks=True)
    else:
        shutil.copy2(src, dst)


class Stage:
    """The staging directory of one run (rank 0's file-system work; see :func:`staged`)."""

    def __init__(self, out: Path, option: str, carry: Sequence[str], seed: Path | None,
                 given):
        self.out = out
        self.given = given
        self.option = option
        parent = out.parent
        self.created = _make_parents(parent, option, given)
        _remove_dead_stagings(out)
        try:
            self.path = Path(tempfile.mkdtemp(prefix=f"{_staging_prefix(out)}{_owner()}-",
                                              dir=parent))
        except OSError as exc:
            _remove_empty(self.created)
            raise InputError(f"{option} {given}: cannot write in {parent}: {exc.strerror}") from None
        try:
            os.chmod(self.path, 0o777 & ~_umask())  # mkdtemp makes 0700
            if seed is not None:
                # a kept partial run is moved (it is this run's own work), a result copied
                if seed == partial_path(out):
                    self.path.rmdir()
                    os.rename(seed, self.path)
                else:
                    for item in seed.iterdir():
                        _copy(item, self.path / item.name)
            for name in carry:
                src = out / name
                if out.is_dir() and src.exists() and not (self.path / name).exists():
                    _copy(src, self.path / name)
        except OSError as exc:
            self.discard()
            raise InputError(f"{option} {given}: cannot prepare the staging directory "
                             f"{self.path}: {exc.strerror or exc}") from None

    def discard(self, keep_partial: bool = False) -> None:
        """Remove the staging directory (or keep it as the partial run); ``--out`` is untouched."""
        if keep_partial and self.path.is_dir() and any(self.path.iterdir()):
            partial = partial_path(self.out)
            try:
                shutil.rmtree(partial, ignore_errors=True)
                os.rename(self.path, partial)
                log.warning("the unfinished run is kept in %s; the same command continues it",
                            partial)
                return
            except OSError:
                pass
        shutil.rmtree(self.path, ignore_errors=True)
        if not self.out.exists():
            _remove_empty(self.created)

    def commit(self) -> None:
        """Move the staging directory into place; the previous result goes last."""
        out, parent = self.out, self.out.parent
        aside = None
        try:
            if out.exists():
                aside = Path(tempfile.mkdtemp(prefix=f".{out.name}.previous-", dir=parent))
                os.rename(out, aside)  # onto the empty directory mkdtemp made
            try:
                os.rename(self.path, out)
            except OSError:
                if aside is not None:
                    os.rename(aside, out)
                    aside = None
                raise
        except OSError as exc:
            if aside is not None and aside.is_dir() and not any(aside.iterdir()):
                aside.rmdir()
            self.discard()
            raise InputError(f"{self.option} {self.given}: cannot move the new result into "
                             f"place: {exc.strerror or exc}") from None
        if aside is not None:
            shutil.rmtree(aside, ignore_errors=True)
        partial = partial_path(out)
        if partial.exists():
            shutil.rmtree(partial, ignore_errors=True)
        # again at the end: a rank of an interrupted run that mpirun had not yet reaped when
        # this run started may be gone now
        _remove_dead_stagings(out)


def _describe(exc: OSError) -> str:
    where = f"{exc.filename}: " if exc.filename else ""
    return f"{where}{exc.strerror or exc}"


def _exit_code(exc: BaseException) -> int:
    if isinstance(exc, KeyboardInterrupt):
        return 130
    return int(getattr(exc, "exit_code", 1))


def _name_out(exc: BaseException, path: str, out) -> None:
    """A message naming a file in the staging directory names it in ``out`` instead (the
    staging directory is gone once the error is reported), and says that a previous result
    there is kept."""
    if isinstance(exc, GranularMSError) and exc.args and isinstance(exc.args[0], str) and path in exc.args[0]:
        kept = "; the previous result is kept" if os.path.isdir(out) else ""
        exc.args = (exc.args[0].replace(path, os.fspath(out)) + kept, *exc.args[1:])


def _mark(exc: BaseException, agreement) -> None:
    """Tell the command line that the ranks have already agreed on this failure."""
    try:
        exc.granular_ms_agreement = agreement
    except AttributeError:  # pragma: no cover - built-in exceptions take attributes
        pass


@contextlib.contextmanager
def staged(out: str | os.PathLike, *, comm=None, option: str = "--out",
           carry: Sequence[str] = (), seed: str | os.PathLike | None = None,
           keep_partial: bool = False, inputs: Sequence[str | os.PathLike] = ()) -> Iterator[Path]:
    """Write a result into a staging directory; move it to ``out`` when the block succeeds.

    Collective over ``comm`` (None: this process alone). Yields the staging directory (the same
    path on every rank). ``carry`` names entries of the previous ``out`` copied in first (caches
    that survive reruns); ``seed`` is a directory whose content the staging directory starts
    from (a run to continue; :func:`partial_path` is moved rather than copied);
    ``keep_partial`` keeps a failed run's directory as :func:`partial_path`. ``option`` and
    ``inputs`` are for :func:`check_target`. Errors about ``out`` are :class:`InputError`
    naming ``option``, raised on every rank.
    """
    size = 1 if comm is None else comm.size
    root = comm is None or comm.rank == 0
    side = parallel.side_comm(comm) if size > 1 else None

    def prepare() -> Stage:
        target = check_target(out, option, inputs)
        with interrupts.deferred():
            stage = Stage(target, option, tuple(carry),
                          None if seed is None else Path(os.path.abspath(seed)), out)
            try:
                interrupts.check()
            except KeyboardInterrupt:
                stage.discard()
                raise
        return stage

    # rank 0 prepares; a failure there is raised on every rank
    stage = parallel.on_root(comm, prepare, f"preparing {option} {out}")
    path = str(stage.path)
    try:
        try:
            yield Path(path)
        except OSError as exc:
            # the system failed while the result was written (a full disk, say): name --out
            raise ComputationError(f"{option} {out}: {_describe(exc)}; the previous result, if "
                                   "any, is kept") from exc
    except BaseException as exc:
        _name_out(exc, path, out)
        agreement = None
        # interrupted, rank 0 clears up before it waits for the others: mpirun kills the ranks
        # 0.5 s after it is interrupted (Open MPI 5), and a peer may be held in compiled code
        interrupted = root and isinstance(exc, KeyboardInterrupt)
        if interrupted:
            with interrupts.deferred():
                stage.discard(keep_partial)
        if side is not None:
            has_message = not isinstance(exc, parallel.PeerFailure)
            agreement = parallel.agree(side, _exit_code(exc), has_message, parallel.FAILURE_WAIT)
            if agreement is not None:
                _mark(exc, agreement)
        if root and not interrupted:
            with interrupts.deferred():
                stage.discard(keep_partial)
        elif agreement is None:
            # rank 0 waits in a collective and the job is about to be ended: clear up for it
            shutil.rmtree(path, ignore_errors=True)
        raise
    if side is not None:
        agreement = parallel.agree(side, 0, False, None)
        if agreement.code != 0:
            if root:
                with interrupts.deferred():
                    stage.discard(keep_partial)
            failure = parallel.PeerFailure(agreement.code, agreement.reporter)
            _mark(failure, agreement)
            raise failure
    error = None
    if root:
        try:
            with interrupts.deferred():  # the renames are not to be cut in half
                stage.commit()
        except InputError as exc:
            error = str(exc)
    if size > 1:
        error = comm.bcast(error, root=0)
    if error is not None:
        raise InputError(error)


__all__ = ["Stage", "check_target", "partial_path", "staged"]

