"""granular_ms.staging: a result directory replaced as a unit, on real directories.

The ``mpi`` tests run again under ``mpirun -n 2``: there rank 0 does the file work, and a
failure on any one rank must leave the previous result in place on every rank's view.
"""

from __future__ import annotations

import os
import socket
import subprocess
import time

import pytest

from granular_ms.errors import InputError
from granular_ms.staging import partial_path, staged
from granular_ms.workflows.parallel import PeerFailure, on_root


def _result(path, files: dict[str, str]):
    path.mkdir(parents=True)
    for name, text in files.items():
        (path / name).parent.mkdir(parents=True, exist_ok=True)
        (path / name).write_text(text)
    return path


def _content(path) -> dict[str, str]:
    return {p.relative_to(path).as_posix(): p.read_text() for p in sorted(path.rglob("*"))
            if p.is_file()}


def _hidden(path) -> list[str]:
    return sorted(p.name for p in path.parent.glob(f".{path.name}.*"))


def test_success_replaces_the_whole_directory(tmp_path):
    out = _result(tmp_path / "out", {"a.csv": "old", "stale.csv": "old"})
    with staged(out) as stage:
        assert stage.parent == tmp_path and stage.name.startswith(".out.staging-")
        assert list(stage.iterdir()) == []
        (stage / "a.csv").write_text("new")
    assert _content(out) == {"a.csv": "new"}
    assert _hidden(out) == []


def test_failure_leaves_the_previous_result(tmp_path):
    out = _result(tmp_path / "out", {"a.csv": "old"})
    with pytest.raises(ZeroDivisionError):
        with staged(out) as stage:
            (stage / "a.csv").write_text("half")
            1 / 0
    assert _content(out) == {"a.csv": "old"}
    assert _hidden(out) == []


def test_interrupt_leaves_the_previous_result(tmp_path):
    out = _result(tmp_path / "out", {"a.csv": "old"})
    with pytest.raises(KeyboardInterrupt):
        with staged(out) as stage:
            (stage / "b.csv").write_text("half")
            raise KeyboardInterrupt
    assert _content(out) == {"a.csv": "old"} and _hidden(out) == []


def test_failure_into_new_directories_leaves_none(tmp_path):
    out = tmp_path / "x" / "y" / "out"
    with pytest.raises(RuntimeError):
        with staged(out):
            raise RuntimeError
    assert list(tmp_path.iterdir()) == []


def test_success_creates_the_parents_with_the_usual_permissions(tmp_path):
    out = tmp_path / "x" / "out"
    with staged(out) as stage:
        (stage / "f").write_text("1")
    mask = os.umask(0)
    os.umask(mask)
    assert (out / "f").read_text() == "1"
    assert out.stat().st_mode & 0o777 == 0o777 & ~mask


def test_carried_cache_survives_and_the_previous_stays_until_success(tmp_path):
    out = _result(tmp_path / "out", {"dem/run.json": "cache", "summary.json": "old"})
    with pytest.raises(ValueError):
        with staged(out, carry=("dem", "absent")) as stage:
            assert _content(stage) == {"dem/run.json": "cache"}
            (stage / "dem" / "run.json").write_text("changed in the failed run")
            raise ValueError
    assert _content(out) == {"dem/run.json": "cache", "summary.json": "old"}
    with staged(out, carry=("dem",)) as stage:
        (stage / "summary.json").write_text("new")
    assert _content(out) == {"dem/run.json": "cache", "summary.json": "new"}


def test_seed_and_partial(tmp_path):
    out = _result(tmp_path / "out", {"checkpoint.npz": "step 10"})
    with pytest.raises(KeyboardInterrupt):
        with staged(out, seed=out, keep_partial=True) as stage:
            assert _content(stage) == {"checkpoint.npz": "step 10"}
            (stage / "checkpoint.npz").write_text("step 20")
            raise KeyboardInterrupt
    partial = partial_path(out)
    assert _content(out) == {"checkpoint.npz": "step 10"}
    assert _content(partial) == {"checkpoint.npz": "step 20"}
    with staged(out, seed=partial, keep_partial=True) as stage:
        assert not partial.exists()  # moved, not copied: it is this run's own work
        (stage / "checkpoint.npz").write_text("step 30, done")
    assert _content(out) == {"checkpoint.npz": "step 30, done"} and _hidden(out) == []


def test_staging_of_a_killed_run_is_cleared(tmp_path):
    out = tmp_path / "out"
    host = socket.gethostname().replace("-", "_")
    dead = tmp_path / f".out.staging-{host}-999999999-abc"
    elsewhere = tmp_path / ".out.staging-otherhost-999999999-abc"
    elsewhere.mkdir()
    dead.mkdir()
    with staged(out) as stage:
        (stage / "f").write_text("1")
    assert not dead.exists() and _hidden(out) == [elsewhere.name]  # another machine's: kept


def test_staging_of_a_killed_run_not_yet_reaped_is_cleared(tmp_path):
    # interrupted, Open MPI 5's mpirun exits without reaping the ranks it killed
    out = tmp_path / "out"
    host = socket.gethostname().replace("-", "_")
    zombie = subprocess.Popen(["true"])
    time.sleep(0.5)  # ended, not waited for
    alive = subprocess.Popen(["sleep", "30"])
    dead = tmp_path / f".out.staging-{host}-{zombie.pid}-abc"
    running = tmp_path / f".out.staging-{host}-{alive.pid}-abc"
    dead.mkdir()
    running.mkdir()
    try:
        with staged(out) as stage:
            (stage / "f").write_text("1")
    finally:
        alive.kill()
        alive.wait()
        zombie.wait()
    assert _hidden(out) == [running.name]


@pytest.mark.parametrize("target, message", [
    ("file", "exists and is not a directory"),
    ("file/sub", "is not a directory"),
    ("/proc/granular-ms-staging", "cannot write in /proc"),
])
def test_unusable_targets_name_the_option(tmp_path, target, message):
    (tmp_path / "file").write_text("keep")
    path = target if target.startswith("/") else tmp_path / target
    with pytest.raises(InputError, match=message) as info:
        with staged(path, option="--result"):
            pytest.fail("the block must not run")
    assert str(info.value).startswith("--result ")
    assert (tmp_path / "file").read_text() == "keep"


def test_out_holding_an_input_or_the_current_directory(tmp_path, monkeypatch):
    data = _result(tmp_path / "data", {"stage_1.tsv": "x"})
    with pytest.raises(InputError, match="holds the input"):
        with staged(tmp_path, inputs=[data / "stage_1.tsv"]):
            pass
    monkeypatch.chdir(data)
    with pytest.raises(InputError, match="current directory"):
        with staged(tmp_path):
            pass
    assert _content(data) == {"stage_1.tsv": "x"}


# ------------------------------------------------------------------------------ on 2 ranks
@pytest.mark.mpi
def test_collective_success(comm, shared_tmp):
    out = shared_tmp / "out"
    if comm.rank == 0:
        _result(out, {"old": "1"})
    comm.Barrier()
    with staged(out, comm=comm) as stage:
        assert stage == comm.bcast(stage, root=0)
        on_root(comm, lambda: (stage / "new").write_text(str(comm.size)))
    assert _content(out) == {"new": str(comm.size)}
    comm.Barrier()


@pytest.mark.mpi
def test_failure_on_the_last_rank_only_keeps_the_previous_result(comm, shared_tmp):
    out = shared_tmp / "out"
    if comm.rank == 0:
        _result(out, {"old": "1"})
    comm.Barrier()
    last = comm.size - 1
    with pytest.raises((ValueError, PeerFailure)) as info:
        with staged(out, comm=comm) as stage:
            on_root(comm, lambda: (stage / "new").write_text("half"))
            if comm.rank == last:
                raise ValueError("only here")
    if comm.size > 1:
        expected = ValueError if comm.rank == last else PeerFailure
        assert info.type is expected
        agreement = info.value.granular_ms_agreement
        assert agreement.code == 1 and agreement.reporter == last
    comm.Barrier()
    assert _content(out) == {"old": "1"} and _hidden(out) == []
    comm.Barrier()


@pytest.mark.mpi
def test_unusable_target_raises_on_every_rank(comm, shared_tmp):
    (shared_tmp / "file").write_text("keep") if comm.rank == 0 else None
    comm.Barrier()
    with pytest.raises(InputError, match="not a directory"):
        with staged(shared_tmp / "file", comm=comm):
            pytest.fail("the block must not run")
    comm.Barrier()
