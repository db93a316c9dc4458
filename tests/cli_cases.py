"""Run the ``granular-ms`` command line as a user does, and check how it fails.

A case runs the CLI in a subprocess, serially or under ``mpirun -n 2``, with a timeout that
fails the test (and kills the whole process group) instead of hanging the suite:

    res = run_cli(["triaxial", cfg, "--out", out], cwd=tmp_path, ranks=2)
    assert_clean_error(res, 2, "--out", str(out))

and a previous result is checked file by file:

    before = tree_digest(out)
    ...
    assert_unchanged(out, before)
    assert_no_leftovers(out)

Tests that call these launch ``mpirun`` themselves: they run once, in the serial pass, and
carry no ``mpi`` marker.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest

#: Seconds a case may take before it counts as a hang.
TIMEOUT = 180
#: The Open MPI launcher, as the Makefile calls it.
MPIRUN = ("mpirun", "--allow-run-as-root", "--oversubscribe")
#: The names the launcher's process may have (Open MPI 5's mpirun runs prterun).
LAUNCHERS = (b"mpirun", b"mpiexec", b"orterun", b"prterun", b"prte")

#: The material and the load of the test configurations below (Hostun-like sand at 100 kPa).
_MATERIAL_AND_LOADING = """\
[material]
shear_modulus = 2.6e6
poisson = 0.3
[loading]
confining = 100e3
axial_strain = {axial_strain}
steps = {steps}
"""

#: ``demos/triaxial_constant.toml`` made small (a few seconds on one core).
SMALL_TRIAXIAL = """\
[mesh]
kind = "cylinder"
diameter = 0.011
height = 0.022
cell = "hexahedron"
size = {size}
""" + _MATERIAL_AND_LOADING + """\
[provider]
name = "constant"
mu = {mu}
beta = {beta}
[output]
dir = "out"
{output}"""

#: A box of bricks whose PIVs come from live grain cells (``{provider}``: more [provider]
#: keys), with a constant fallback; ``{output}``: the [output] table's keys.
LIVE_BOX = """\
[mesh]
kind = "box"
lengths = {lengths}
cells = {cells}
""" + _MATERIAL_AND_LOADING + """\
[provider]
name = "live"
{provider}[provider.fallback]
name = "constant"
mu = 0.9
beta = 0.1
[output]
{output}"""


@dataclasses.dataclass
class Result:
    """What a command line run gave: exit code, output streams, the command, the time taken."""

    argv: list[str]
    code: int
    stdout: str
    stderr: str
    seconds: float

    @property
    def error_lines(self) -> list[str]:
        """The lines of stderr that report an error of granular-ms."""
        return [line for line in self.stderr.splitlines() if line.startswith("granular-ms ")
                and (": error: " in line or line.endswith(": interrupted"))]

    def describe(self) -> str:
        return (f"$ {' '.join(self.argv)}\nexit {self.code} after {self.seconds:.1f} s\n"
                f"--- stdout\n{self.stdout[-4000:]}\n--- stderr\n{self.stderr[-4000:]}")


def cli_command(ranks: int = 1) -> list[str]:
    """The argv prefix that starts ``granular-ms`` on ``ranks`` MPI processes."""
    script = Path(sys.executable).parent / "granular-ms"
    base = [str(script)] if script.exists() else [sys.executable, "-m", "granular_ms.cli"]
    if ranks == 1:
        return base
    return [*MPIRUN, "-n", str(ranks), *base]


def environment(extra: dict | None = None) -> dict:
    """The test run's environment, with caches inside the tree and no interactive backend."""
    env = dict(os.environ)
    env.setdefault("MPLBACKEND", "Agg")
    env.setdefault("OMPI_MCA_rmaps_base_oversubscribe", "1")
    # one node: Open MPI's TCP transport on the loopback only; on a machine whose other
    # interfaces it cannot pair (Open MPI 5) it otherwise prints warnings on every rank's stderr
    env.setdefault("OMPI_MCA_btl_tcp_if_include", "lo")
    env["PYTHONUNBUFFERED"] = "1"
    # a test run under pytest-mpi must not leak its own MPI job into the child's
    for key in [k for k in env if k.startswith(("OMPI_COMM_WORLD", "PMIX_", "PMI_"))]:
        del env[key]
    env.update(extra or {})
    return env


def _kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


def run_cli(args: Sequence, *, cwd: str | os.PathLike, ranks: int = 1, timeout: float = TIMEOUT,
            env: dict | None = None, interrupt_when: Callable[[], bool] | None = None,
            interrupt_signal: int = signal.SIGINT) -> Result:
    """Run ``granular-ms ARGS`` in ``cwd`` on ``ranks`` processes; fail the test on a hang.

    With ``interrupt_when``, the function is polled while the command runs; once it returns
    true, ``interrupt_signal`` (Ctrl-C by default) goes to the command's process group, as a
    terminal sends it. The test fails if the command ends before that happens.
    """
    argv = [*cli_command(ranks), *map(str, args)]
    t0 = time.monotonic()
    proc = subprocess.Popen(argv, cwd=cwd, env=environment(env), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        if interrupt_when is not None:
            while not interrupt_when():
                if proc.poll() is not None:
                    out, err = proc.communicate()
                    res = Result(argv, proc.returncode, out, err, time.monotonic() - t0)
                    pytest.fail("the command ended before it could be interrupted\n" + res.describe())
                if time.monotonic() - t0 > timeout:
                    _kill_group(proc)
                    pytest.fail(f"the interruption point was not reached in {timeout:g} s: {argv}")
                time.sleep(0.05)
            os.killpg(proc.pid, interrupt_signal)
        remaining = max(1.0, timeout - (time.monotonic() - t0))
        out, err = proc.communicate(timeout=remaining)
    except subprocess.TimeoutExpired:
        _kill_group(proc)
        out, err = proc.communicate()
        res = Result(argv, -9, out, err, time.monotonic() - t0)
        pytest.fail(f"hang: no exit within {timeout:g} s (killed)\n" + res.describe())
    except BaseException:
        _kill_group(proc)
        raise
    return Result(argv, proc.returncode, out, err, time.monotonic() - t0)


def catching_interrupts(marker: str, count: int = 1, mpi: bool = False) -> Callable[[], bool]:
    """For ``interrupt_when``: true once ``count`` granular-ms processes whose command line
    holds ``marker`` (a path of the case's own) catch SIGTERM, as the kernel shows in
    ``/proc/PID/status``: the command line installs its interrupt handler first thing, and an
    interrupt from then on is to be reported (the launcher, which catches it too, is not
    counted). ``mpi``: and have started MPI (a socket to the launcher among their descriptors):
    Open MPI 5's launcher itself may crash when it is interrupted before (libpmix, -11)."""
    needle = os.fsencode(marker)

    def socket(path: str) -> bool:
        try:
            return os.readlink(path).startswith("socket:")
        except OSError:  # closed meanwhile
            return False

    def started(pid: str) -> bool:
        with os.scandir(f"/proc/{pid}/fd") as fds:
            return any(socket(fd.path) for fd in fds)

    def ready() -> bool:
        found = 0
        for pid in filter(str.isdigit, os.listdir("/proc")):
            try:
                with open(f"/proc/{pid}/cmdline", "rb") as fh:
                    argv = fh.read().split(b"\0")
                if needle not in argv or os.path.basename(argv[0]) in LAUNCHERS:
                    continue
                with open(f"/proc/{pid}/status", encoding="ascii") as fh:
                    caught = next(int(line.split()[1], 16) for line in fh
                                  if line.startswith("SigCgt:"))
                found += bool(caught >> (signal.SIGTERM - 1) & 1) and (not mpi or started(pid))
            except (OSError, StopIteration):
                continue
        return found >= count

    return ready


def assert_clean_error(res: Result, code: int, *needles: str) -> str:
    """Exit ``code``, no traceback anywhere, exactly one error line on stderr holding every
    needle (the file, key or option it names); returns that line (and records the case in
    the table of :data:`TABLE_VARIABLE`)."""
    assert "Traceback" not in res.stdout + res.stderr, res.describe()
    assert res.code == code, res.describe()
    lines = res.error_lines
    assert len(lines) == 1, "expected one error line\n" + res.describe()
    for needle in needles:
        assert str(needle) in lines[0], f"{needle!r} not in the error line\n" + res.describe()
    record(res, lines[0])
    return lines[0]


#: Environment variable naming a file to which every checked case appends a table row.
TABLE_VARIABLE = "GRANULAR_MS_CASE_TABLE"


def record(res: Result, message: str) -> None:
    """Append ``| case | command | exit | message |`` to the file named by TABLE_VARIABLE."""
    path = os.environ.get(TABLE_VARIABLE)
    if not path:
        return
    case = os.environ.get("PYTEST_CURRENT_TEST", "").split(" ")[0].split("::")[-1]
    argv = list(res.argv)
    ranks = ""
    if argv[0] == MPIRUN[0]:
        ranks = f"mpirun -n {argv[argv.index('-n') + 1]} "
        argv = argv[argv.index("-n") + 2:]
    if argv[0] == sys.executable:
        argv = argv[2:]
    command = ranks + " ".join(["granular-ms", *argv[1:]])
    cell = message.replace("|", "\\|")
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(f"| {case} | `{command}` | {res.code} | {cell} |\n")


def assert_success(res: Result) -> None:
    assert res.code == 0 and "Traceback" not in res.stderr, res.describe()


def tree_digest(root: str | os.PathLike) -> dict[str, str]:
    """SHA-256 of every file under ``root`` (and a marker for every directory), by relative
    path; a missing ``root`` gives an empty dict."""
    root = Path(root)
    digest = {}
    if not root.exists():
        return digest
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root).as_posix()
        if path.is_dir():
            digest[rel + "/"] = "dir"
        else:
            digest[rel] = hashlib.sha256(path.read_bytes()).hexdigest()
    return digest


def assert_unchanged(root: str | os.PathLike, before: dict[str, str]) -> None:
    """Every file of ``root`` is byte-identical to ``before`` (:func:`tree_digest`), none added
    and none lost."""
    after = tree_digest(root)
    changed = sorted(k for k in before.keys() & after.keys() if before[k] != after[k])
    lost = sorted(before.keys() - after.keys())
    added = sorted(after.keys() - before.keys())
    assert not (changed or lost or added), (f"{root} changed: changed {changed}, lost {lost}, "
                                            f"added {added}")


def leftovers(out: str | os.PathLike) -> list[Path]:
    """Hidden staging or set-aside directories of ``out`` in its parent (``.NAME.*``)."""
    out = Path(out)
    if not out.parent.is_dir():
        return []
    return sorted(out.parent.glob(f".{out.name}.*"))


def assert_no_leftovers(out: str | os.PathLike, allowed: Sequence[str] = ()) -> None:
    """No staging directory of ``out`` is left next to it (names in ``allowed`` excepted)."""
    left = [p for p in leftovers(out) if p.name not in allowed]
    assert not left, f"left behind next to {out}: {[p.name for p in left]}"


def copy_tree(src: str | os.PathLike, dst: str | os.PathLike) -> Path:
    """A copy of a prepared result, so that one slow run serves many cases."""
    shutil.copytree(src, dst, copy_function=shutil.copy2)
    return Path(dst)


def small_triaxial_text(*, size: float = 0.004, axial_strain: float = 0.01, steps: int = 3,
                        beta: float = 0.2, mu: float = 1.2, output: str = "") -> str:
    """The small triaxial configuration (``output``: more [output] keys, as TOML lines)."""
    return SMALL_TRIAXIAL.format(size=size, axial_strain=axial_strain, steps=steps, beta=beta, mu=mu,
                                 output=output)


def small_triaxial(path: str | os.PathLike, *, extra: str = "", **kw) -> Path:
    """Write :func:`small_triaxial_text` of ``kw`` (``extra`` is appended as TOML text)."""
    path = Path(path)
    path.write_text(small_triaxial_text(**kw) + extra, encoding="utf-8")
    return path


def live_box(*, lengths, cells, axial_strain: float, steps: int, provider: str = "",
             output: str = "") -> str:
    """:data:`LIVE_BOX` for box ``lengths`` (m) and ``cells`` (lists)."""
    return LIVE_BOX.format(lengths=list(lengths), cells=list(cells), axial_strain=axial_strain,
                           steps=steps, provider=provider, output=output)


__all__ = ["LIVE_BOX", "MPIRUN", "Result", "SMALL_TRIAXIAL", "TABLE_VARIABLE", "TIMEOUT", "assert_clean_error",
           "assert_no_leftovers", "assert_success", "assert_unchanged", "catching_interrupts",
           "cli_command", "copy_tree", "environment", "leftovers", "record", "run_cli",
           "live_box", "small_triaxial", "small_triaxial_text", "tree_digest"]
