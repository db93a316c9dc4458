"""granular_ms.interrupts: Ctrl-C as one KeyboardInterrupt at a moment where it is safe.

Signals are sent to this process itself, inside :func:`interrupts.installed`, which puts the
previous handlers back afterwards.
"""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import time

import pytest

from granular_ms import interrupts


def _wait_for_interrupt(seconds: float = 5.0) -> None:
    """Let the interpreter run until the interrupt comes (or fail after ``seconds``)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        time.sleep(0.01)
    pytest.fail("no interrupt came")


def test_sigterm_is_an_interrupt_and_the_handlers_come_back():
    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):
        with interrupts.installed():
            os.kill(os.getpid(), signal.SIGTERM)
            _wait_for_interrupt()
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before


def test_foreign_code_cannot_take_sigint_inside_kept():
    # gmsh's Python module sets SIGINT to the default action, when imported (4.8) or initialised
    with interrupts.installed():
        mine = signal.getsignal(signal.SIGINT)
        with interrupts.kept():
            assert signal.signal(signal.SIGINT, signal.SIG_DFL) is mine
            assert signal.getsignal(signal.SIGINT) is mine
            previous = signal.signal(signal.SIGUSR1, signal.SIG_IGN)  # other signals: as usual
            assert signal.getsignal(signal.SIGUSR1) == signal.SIG_IGN
            signal.signal(signal.SIGUSR1, previous)
        assert signal.signal is not None and signal.getsignal(signal.SIGINT) is mine


def test_an_interrupt_is_held_until_the_deferred_block_ends():
    done = []
    with pytest.raises(KeyboardInterrupt):
        with interrupts.installed(), interrupts.deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            done.append(True)
    assert done == [True]


def test_an_error_ending_a_deferred_block_while_an_interrupt_is_held_is_the_interrupt():
    # Ctrl-C reaches the whole process group: a compiler FFCx runs dies of it, and FFCx raises
    with pytest.raises(KeyboardInterrupt) as info:
        with interrupts.installed(), interrupts.deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            raise RuntimeError("the compiler was killed")
    assert isinstance(info.value.__cause__, RuntimeError)
    with interrupts.installed(), interrupts.deferred():  # nothing is left pending
        pass


def test_an_interrupt_during_an_import_comes_once_the_import_is_over(tmp_path, monkeypatch):
    # numpy turns an exception raised while its C extension loads into an ImportError
    (tmp_path / "slow_module_for_interrupts.py").write_text(
        "import os, signal, time\n"
        "os.kill(os.getpid(), signal.SIGINT)\n"
        "time.sleep(0.2)\n"
        "COMPLETE = True\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(KeyboardInterrupt):
        with interrupts.installed():
            import slow_module_for_interrupts  # noqa: F401 - imported for the SIGINT its import sends
            _wait_for_interrupt()
    assert sys.modules["slow_module_for_interrupts"].COMPLETE


def test_an_interrupt_in_a_repr_comes_once_the_repr_is_over():
    # pybind11 turns it into the TypeError of a call whose arguments match no overload, and
    # dolfinx 0.5 catches that to try the next one
    class Slow:
        sent = []

        def __repr__(self):
            if not self.sent:  # once: pytest shows the object again when the test fails
                self.sent.append(True)
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.2)
            return "slow"

    with pytest.raises(KeyboardInterrupt):
        with interrupts.installed():
            try:
                text = repr(Slow())
            except KeyboardInterrupt:
                pytest.fail("the interrupt came inside the repr")
            assert text == "slow"
            _wait_for_interrupt()


def _read(fd: int, until: bytes | None, seconds: float = 10.0) -> bytes:
    """What arrives on ``fd`` until ``until`` is in it, or until end of file (``until`` None)."""
    data, t0 = b"", time.monotonic()
    while time.monotonic() - t0 < seconds and (until is None or until not in data):
        if select.select([fd], [], [], 0.1)[0]:
            chunk = os.read(fd, 4096)
            if not chunk:
                break
            data += chunk
    return data


@pytest.fixture
def launcher():
    """A stand-in for mpirun: a process group of its own in this session, its stderr a pipe;
    yields (pid, read end)."""
    read, write = os.pipe()
    proc = subprocess.Popen(["sleep", "60"], stderr=write, process_group=0)
    os.close(write)
    yield proc.pid, read
    proc.kill()
    proc.wait()
    os.close(read)


def test_the_helper_writes_the_line_once_when_the_launcher_is_interrupted(launcher):
    pid, stderr = launcher
    with interrupts.installed("granular-ms x: interrupted", pid):
        time.sleep(0.5)  # the helper starts with the signals blocked: none is lost meanwhile
        os.killpg(pid, signal.SIGINT)  # the terminal's Ctrl-C, to the launcher's group
        assert _read(stderr, b"\n") == b"granular-ms x: interrupted\n"
        os.killpg(pid, signal.SIGTERM)
    assert not interrupts.announced()  # this process was not interrupted
    assert _read(stderr, None) == b""  # once; the helper ended with the block


def test_the_helper_is_silent_when_only_the_ranks_are_signalled(launcher):
    # mpirun ending the job after a rank's MPI_Abort: the rank has printed its own message
    pid, stderr = launcher
    with pytest.raises(KeyboardInterrupt):
        with interrupts.installed("granular-ms x: interrupted", pid):
            os.kill(os.getpid(), signal.SIGTERM)
            _wait_for_interrupt()
    assert interrupts.announced()  # this process leaves the line to the helper
    os.kill(pid, signal.SIGKILL)
    assert _read(stderr, None) == b""


def test_an_interrupt_while_the_handler_is_put_in_place_is_one_line():
    # the signals are blocked meanwhile; the interrupt comes as the block is entered
    code = """if True:
        import os, signal, sys
        from granular_ms import cli
        real = signal.signal
        def signal_meanwhile(sig, handler):
            signal.signal = real
            os.kill(os.getpid(), signal.SIGINT)
            return real(sig, handler)
        signal.signal = signal_meanwhile
        sys.exit(cli.main(["info"]))
    """
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 130, res.stderr
    assert res.stderr == "granular-ms info: interrupted\n"
