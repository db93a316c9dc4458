"""DEM checkpoints: written on a time interval as well as a step interval, and a checkpoint that
cannot be written (a full disk, a file-size limit) is reported with the system's reason, naming
the file, and the previous checkpoint is kept.

The failure is real: the write runs in a subprocess whose file-size limit (RLIMIT_FSIZE) is
below the checkpoint's size, so the kernel refuses the write with EFBIG, as it refuses one
with ENOSPC on a full disk; both used to come out as numpy's "seek of closed file".
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent("""
    import os, resource, signal, sys
    from granular_ms.dem.checkpoint import CheckpointWriteError, save_checkpoint
    from granular_ms.dem.triaxial import TriaxialConfig, TriaxialRun

    path = sys.argv[1]
    run = TriaxialRun(TriaxialConfig(n_particles=100, block_steps=100), None)
    run.run(stop_after_steps=100)
    save_checkpoint(path, run.engine, run._info())
    good = open(path, "rb").read()
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write fails with EFBIG instead
    resource.setrlimit(resource.RLIMIT_FSIZE, (len(good) // 2, resource.RLIM_INFINITY))
    run.engine.run(100)
    try:
        save_checkpoint(path, run.engine, run._info())
    except CheckpointWriteError as exc:
        print("ERROR", exc)
    print("KEPT", open(path, "rb").read() == good)
    print("FILES", sorted(os.listdir(os.path.dirname(path))))
""")


def test_a_failed_checkpoint_write_names_the_reason_and_keeps_the_previous(tmp_path):
    path = tmp_path / "checkpoint.npz"
    done = subprocess.run([sys.executable, "-c", SCRIPT, str(path)], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    lines = dict(line.split(" ", 1) for line in done.stdout.splitlines() if " " in line)
    assert lines["ERROR"].startswith(f"checkpoint {path}: could not be written: File too large")
    assert "seek of closed file" not in done.stdout + done.stderr
    assert "Traceback" not in done.stderr and "Exception ignored" not in done.stderr
    assert lines["KEPT"] == "True"
    assert lines["FILES"] == "['checkpoint.npz']"  # no temporary file left


def _checkpoint_steps(stderr: str) -> list[int]:
    return [int(line.split("checkpoint at step ")[1].split()[0]) for line in stderr.splitlines()
            if "checkpoint at step " in line]


def test_checkpoints_come_on_a_time_interval_too(tmp_path):
    """With blocks of 100 steps, the step interval alone checkpoints every 50 blocks (5000
    steps); a wall-time interval shorter than a block checkpoints at every block end."""
    from cli_cases import run_cli

    args = ["-v", "dem", "triaxial", "--particles", "120", "--block-steps", "100",
            "--stop-after-steps", "1000", "--no-progress"]
    timed = run_cli([*args, "--checkpoint-every", "1e-9", "--out", "timed"], cwd=tmp_path)
    assert timed.code == 0, timed.describe()
    assert _checkpoint_steps(timed.stderr) == list(range(100, 1001, 100)) + [1000]
    stepped = run_cli([*args, "--out", "stepped"], cwd=tmp_path)
    assert stepped.code == 0, stepped.describe()
    assert _checkpoint_steps(stepped.stderr) == [1000]  # only the one at the stop
