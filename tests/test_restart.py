"""Whole-run restarts of the continuum triaxial (``[output] checkpoint``, ``granular-ms
triaxial --restart``): a run stopped after some load step and continued ends as the
uninterrupted run ends — ``curves.csv`` byte for byte, ``summary.json`` but for the wall time,
``fields.xdmf`` and its data sets — with a constant provider (MUMPS and GMRES + GAMG) and with
live built-in grain cells, serially and on 2 ranks; a damaged, edited or NaN checkpoint, or one
of another configuration or rank count, is refused in one line, the previous result untouched."""

from __future__ import annotations

import json
import logging
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from granular_ms import cli
from granular_ms.continuum import output
from granular_ms.errors import ComputationError

from cli_cases import (assert_clean_error, assert_success, assert_unchanged, copy_tree, live_box,
                       run_cli, small_triaxial_text, tree_digest)
from fields_file import assert_same_fields, datasets

COMM = MPI.COMM_WORLD

def constant(size: float, steps: int, linear: str) -> str:
    """A small plastic cylinder (μ = 0.5 is reached at the second step): Newton iterates, and
    the PIV query, the law's state and γ carry over from step to step."""
    return (small_triaxial_text(size=size, axial_strain=0.02, steps=steps, beta=0.1, mu=0.5,
                                output="checkpoint = true\n") + f'[solver]\nlinear = "{linear}"\n')


#: Two bricks, each with its live cell of 60 spheres; plastic from the second step.
LIVE = live_box(lengths=[0.01, 0.01, 0.02], cells=[1, 1, 2], axial_strain=0.03, steps=3,
                provider="particles = 60\n", output="checkpoint = true\n")

CASES = {"constant": constant(size=0.004, steps=5, linear="mumps"),
         "gamg": constant(size=0.004, steps=5, linear="gamg"),
         "live": LIVE}


def _write(path: Path, text: str) -> Path:
    if COMM.rank == 0:
        path.write_text(text, encoding="utf-8")
    COMM.Barrier()
    return path


def _stop_at(monkeypatch, step: int) -> None:
    """The fields of ``step`` fail to be written: the run fails after step ``step - 1``'s
    checkpoint, on every rank."""
    original = output.FieldWriter.write_values

    def write_values(self, values, k):
        if k == step:
            raise ComputationError(f"stopped before the fields of step {k}")
        original(self, values, k)

    monkeypatch.setattr(output.FieldWriter, "write_values", write_values)


def _summary(path: Path) -> dict:
    data = json.loads(path.read_text())
    data.pop("wall_time_s")
    return data


#: On several ranks two uninterrupted runs differ already (the parallel MUMPS solve is not
#: bitwise reproducible: the curves by about 1e-12 here, the first Newton residuals of a
#: plastic step, which depend on the committed state through the return map, by up to 0.3 %;
#: the live cells' drive is rounded, so they do not amplify it): the restarted run is compared
#: to this relative tolerance there (the residuals by their counts only), and bit for bit serially.
PARALLEL_RTOL = {"constant": 1e-9, "gamg": 1e-9, "live": 1e-9}


def _close(a, b, rtol: float, scale: float, where: str) -> None:
    if isinstance(a, dict):
        assert sorted(a) == sorted(b), where
        for k in a:
            if k == "residuals":
                assert [[len(r) for r in s] for s in a[k]] == [[len(r) for r in s] for s in b[k]], where
                continue
            _close(a[k], b[k], rtol, scale, f"{where}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), where
        scale = max([abs(x) for x in a if isinstance(x, float)] or [scale])
        for k, (x, y) in enumerate(zip(a, b)):
            _close(x, y, rtol, scale, f"{where}[{k}]")
    elif isinstance(a, float):
        assert abs(a - b) <= rtol * max(abs(a), scale), (where, a, b)
    else:
        assert a == b, (where, a, b)


def _curves(path: Path) -> dict[str, list[float]]:
    lines = path.read_text().split()
    head, rows = lines[0].split(","), [[float(v) for v in line.split(",")] for line in lines[1:]]
    return {name: [r[k] for r in rows] for k, name in enumerate(head)}


def assert_same_run(a: Path, b: Path, rtol: float | None = None) -> None:
    """``b`` holds the results of ``a``: curves byte for byte, summary but its wall time, fields
    (with ``rtol``: the numbers to that relative tolerance)."""
    assert sorted(p.name for p in b.iterdir()) == sorted(p.name for p in a.iterdir())
    if rtol is None:
        assert (a / "curves.csv").read_bytes() == (b / "curves.csv").read_bytes()
        assert _summary(a / "summary.json") == _summary(b / "summary.json")
        assert_same_fields(a / "fields.xdmf", b / "fields.xdmf")
        return
    ca, cb = _curves(a / "curves.csv"), _curves(b / "curves.csv")
    for name in ca:
        _close(ca[name], cb[name], rtol, 0.0, name)
    _close(_summary(a / "summary.json"), _summary(b / "summary.json"), rtol, 0.0, "summary")
    assert (a / "fields.xdmf").read_bytes() == (b / "fields.xdmf").read_bytes()
    da, db = datasets(a / "fields.xdmf"), datasets(b / "fields.xdmf")
    assert sorted(da) == sorted(db)
    for key in da:
        if "/Function/" in key:
            x, y = np.frombuffer(da[key], dtype=float), np.frombuffer(db[key], dtype=float)
            assert np.allclose(x, y, rtol=rtol, atol=rtol * np.abs(x).max()), key
        else:
            assert da[key] == db[key], key


def on_root(check) -> None:
    """``check()`` on rank 0; its failure fails every rank (none is left waiting)."""
    error = None
    if COMM.rank == 0:
        try:
            check()
        except AssertionError as exc:
            error = f"{exc!r}"
    error = COMM.bcast(error, root=0)
    assert error is None, error


@pytest.mark.mpi
@pytest.mark.parametrize("case", sorted(CASES))
def test_a_stopped_run_restarted_ends_as_the_uninterrupted_run(shared_tmp, monkeypatch, case):
    config = _write(shared_tmp / "run.toml", CASES[case])
    os.chdir(shared_tmp)
    assert cli.main(["triaxial", str(config), "--out", "whole"]) == 0
    with monkeypatch.context() as m:
        _stop_at(m, 3)
        assert cli.main(["triaxial", str(config), "--out", "cut"]) == 1
    partial = shared_tmp / ".cut.partial"

    def stopped():
        assert not (shared_tmp / "cut").exists()
        latest = json.loads((partial / "restart" / "latest.json").read_text())
        assert latest == {"step": 2, "directory": "step_000002"}
        if case == "live":  # the cells' set of step 3 is written, and that of the checkpoint kept
            cells = sorted(p.name for p in (partial / "restart" / "cells").glob("step_*"))
            assert cells == ["step_000002", "step_000003"]

    on_root(stopped)
    assert cli.main(["triaxial", str(config), "--out", "cut", "--restart"]) == 0

    def restarted():
        assert not partial.exists()
        assert_same_run(shared_tmp / "whole", shared_tmp / "cut",
                        None if COMM.size == 1 else PARALLEL_RTOL[case])
        summary = json.loads((shared_tmp / "cut" / "summary.json").read_text())
        assert summary["ranks"] == COMM.size and summary["steps"] == len(summary["residuals"])
        assert summary["max_newton_iterations"] > 1  # plastic: Newton iterated

    on_root(restarted)


@pytest.mark.mpi
def test_a_stopped_run_of_the_python_api_goes_on_from_its_checkpoint(shared_tmp, monkeypatch):
    """``run_continuum(..., restart=True)`` in the directory of a run that failed after its
    second step (the steps already done are not run again)."""
    from granular_ms import config as config_module
    from granular_ms.multiscale import run_continuum

    cfg = config_module.load(_write(shared_tmp / "run.toml", CASES["constant"]))
    whole = run_continuum(cfg, COMM, shared_tmp / "whole")
    with monkeypatch.context() as m:
        _stop_at(m, 3)
        with pytest.raises(ComputationError, match="stopped"):
            run_continuum(cfg, COMM, shared_tmp / "cut")
    calls = []
    original = output.FieldWriter.write_values
    monkeypatch.setattr(output.FieldWriter, "write_values",
                        lambda self, values, k: (calls.append(k), original(self, values, k)))
    again = run_continuum(cfg, COMM, shared_tmp / "cut", restart=True)
    assert calls == list(range(6))  # steps 0..2 from the checkpoint, then 3..5
    if COMM.size == 1:
        assert [r.__dict__ for r in again.records] == [r.__dict__ for r in whole.records]

    def restarted():
        assert_same_run(shared_tmp / "whole", shared_tmp / "cut", None if COMM.size == 1 else 1e-9)
        assert not (shared_tmp / "cut" / "restart").exists()  # removed once the run is complete

    on_root(restarted)


def test_ctrl_c_keeps_the_run_and_restart_finishes_it(tmp_path):
    """A real interrupt (SIGINT to the command's process group) after a few checkpoints."""
    # long enough that the interrupt comes in the middle on an idle machine too
    (tmp_path / "run.toml").write_text(constant(size=0.006, steps=100, linear="mumps"))
    os.chdir(tmp_path)
    assert cli.main(["triaxial", "run.toml", "--out", "whole"]) == 0

    def checkpointed():  # step 3 or a later one (only the last set is kept)
        return any(int(p.name.rpartition("_")[2]) >= 3 for p in tmp_path.glob(".cut.staging-*/restart/step_*"))

    res = run_cli(["triaxial", "run.toml", "--out", "cut"], cwd=tmp_path, interrupt_when=checkpointed)
    assert res.code == 130 and "Traceback" not in res.stderr, res.describe()
    assert (tmp_path / ".cut.partial" / "restart" / "latest.json").is_file(), res.describe()
    res = run_cli(["triaxial", "run.toml", "--out", "cut", "--restart"], cwd=tmp_path)
    assert_success(res)
    assert "continuing the unfinished run" in res.stderr
    assert_same_run(tmp_path / "whole", tmp_path / "cut")
    assert not (tmp_path / ".cut.partial").exists()


# ------------------------------------------------------------------------------ refused restarts
@pytest.fixture(scope="module")
def stopped(tmp_path_factory):
    """A finished result in ``out`` and, next to it, a run of 5 steps stopped after step 2."""
    root = tmp_path_factory.mktemp("restart")
    (root / "run.toml").write_text(CASES["constant"])
    mp = pytest.MonkeyPatch()
    cwd = os.getcwd()
    try:
        os.chdir(root)
        assert cli.main(["triaxial", "run.toml", "--out", "out"]) == 0
        _stop_at(mp, 3)
        assert cli.main(["triaxial", "run.toml", "--out", "out"]) == 1
    finally:
        mp.undo()
        os.chdir(cwd)
    assert (root / ".out.partial" / "restart" / "latest.json").is_file()
    return root


def _edit_json(path: Path, edit) -> None:
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))


def _nan_state(path: Path) -> None:
    with np.load(path) as npz:
        data = {k: npz[k] for k in npz.files}
    data["state/stress"] = data["state/stress"].copy()
    data["state/stress"][0, 0] = np.nan
    with open(path, "wb") as fh:
        np.savez(fh, **data)


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


STEP = Path(".out.partial/restart/step_000002")
BAD = {
    "edited-record": (STEP / "run.json", lambda p: _edit_json(p, lambda d: d["records"][1].update(q="x")),
                      "record 1, key 'q'"),
    "edited-latest": (STEP.parent / "latest.json", lambda p: p.write_text('{"step": 2, "directory": '),
                      "not valid JSON"),
    "truncated-npz": (STEP / "rank_0000.npz", _truncate, "rank_0000.npz"),
    "nan-state": (STEP / "rank_0000.npz", _nan_state, "'state/stress' holds 1 NaN"),
    "other-config": (Path("run.toml"), lambda p: p.write_text(p.read_text().replace("100e3", "120e3")),
                     "another configuration"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_checkpoint_is_refused_in_one_line(stopped, tmp_path, case):
    for name in ("out", ".out.partial"):
        copy_tree(stopped / name, tmp_path / name)
    shutil.copy(stopped / "run.toml", tmp_path / "run.toml")
    path, damage, needle = BAD[case]
    damage(tmp_path / path)
    before = tree_digest(tmp_path / "out")
    partial = tree_digest(tmp_path / ".out.partial")
    res = run_cli(["triaxial", "run.toml", "--out", "out", "--restart"], cwd=tmp_path)
    line = assert_clean_error(res, 2, needle)
    if case != "other-config":
        assert str(path.name) in line
    assert_unchanged(tmp_path / "out", before)
    assert tree_digest(tmp_path / ".out.partial") == partial  # kept, as it was


def test_a_restart_on_another_rank_count_is_refused_in_one_line(stopped, tmp_path):
    for name in ("out", ".out.partial"):
        copy_tree(stopped / name, tmp_path / name)
    shutil.copy(stopped / "run.toml", tmp_path / "run.toml")
    before = tree_digest(tmp_path / "out")
    res = run_cli(["triaxial", "run.toml", "--out", "out", "--restart"], cwd=tmp_path, ranks=2)
    assert_clean_error(res, 2, "written by a run on 1 rank(s); this run has 2")
    assert_unchanged(tmp_path / "out", before)
    assert (tmp_path / ".out.partial" / "restart" / "latest.json").is_file()


def test_restart_without_an_unfinished_run_says_so(stopped, tmp_path):
    copy_tree(stopped / "out", tmp_path / "out")
    shutil.copy(stopped / "run.toml", tmp_path / "run.toml")
    res = run_cli(["triaxial", "run.toml", "--out", "out", "--restart"], cwd=tmp_path)
    assert_clean_error(res, 2, "--restart: no unfinished run in", "holds a finished result")


def test_without_restart_the_unfinished_run_of_the_same_configuration_is_continued(stopped, tmp_path, caplog):
    """As ``granular-ms dem triaxial`` does; the result is that of the uninterrupted run."""
    copy_tree(stopped / "out", tmp_path / "out")
    copy_tree(stopped / ".out.partial", tmp_path / ".again.partial")
    shutil.copy(stopped / "run.toml", tmp_path / "run.toml")
    os.chdir(tmp_path)
    caplog.set_level(logging.INFO, logger="granular_ms")
    assert cli.main(["triaxial", "run.toml", "--out", "again"]) == 0
    assert "continuing the unfinished run" in caplog.text
    assert_same_run(tmp_path / "out", tmp_path / "again")
    assert not (tmp_path / ".again.partial").exists()
