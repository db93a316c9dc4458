"""Bad input, failed runs and Ctrl-C, through the command line as a user runs it.

Every case runs ``granular-ms`` in a subprocess (serially or under ``mpirun -n 2``, with a
timeout that fails the test) and checks the exit code, the one error line naming the file,
key or option, that no traceback is printed, and that a previous result in ``--out`` is
byte-identical afterwards, with no staging directory left next to it. The cases launch
``mpirun`` themselves, so they carry no ``mpi`` marker and run once, in the serial pass (the
in-process cases of the error path at the end run in the MPI pass too).

``GRANULAR_MS_CASE_TABLE=FILE`` writes the table of cases (command, exit code, message) to
``FILE`` (``scripts/bad-input-table``).
"""

from __future__ import annotations

import glob
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from granular_ms import cli
from granular_ms.errors import ComputationError, InputError

from cli_cases import (assert_clean_error, assert_no_leftovers, assert_success, assert_unchanged,
                       catching_interrupts, copy_tree, leftovers, run_cli, small_triaxial,
                       tree_digest)

DEM = ["--particles", "120", "--axial-strain", "0.004", "--snapshot-spacing", "0.002",
       "--inertial-number", "5e-3", "--seed", "3", "--block-steps", "500", "--no-progress"]
#: A longer run of the same sample, to be interrupted while it shears.
DEM_LONG = [*DEM[:2], "--axial-strain", "0.02", *DEM[4:]]
#: A small manufactured DIC data set (a few seconds to analyse).
DIC = ["--spacing", "40", "--seed", "2"]


def _staging_holds(out: Path, name: str):
    """True once a staging directory of ``out`` holds ``name``: the run is under way."""
    return lambda: any(os.path.exists(os.path.join(p, name))
                       for p in glob.glob(str(out.parent / f".{out.name}.staging-*")))


# ------------------------------------------------------------------------------ prepared results
@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """Configurations and one good result of each command, made once."""
    root = tmp_path_factory.mktemp("bad_input")
    small_triaxial(root / "small.toml")
    assert_success(run_cli(["triaxial", "small.toml", "--out", "triaxial"], cwd=root))
    assert_success(run_cli(["dem", "triaxial", *DEM, "--out", "dem"], cwd=root))
    assert_success(run_cli(["pivs", "dem", "--out", "pivs", "--no-plot"], cwd=root))
    assert_success(run_cli(["dic", "synthesize", "data", *DIC], cwd=root))
    assert_success(run_cli(["dic", "analyse", "data", "--out", "analysis", "--no-xdmf"], cwd=root))
    return root


@pytest.fixture
def work(base, tmp_path):
    """A fresh directory with copies of the good results (each case may damage its own)."""
    for name in ("triaxial", "dem", "pivs", "data", "analysis"):
        copy_tree(base / name, tmp_path / name)
    shutil.copy(base / "small.toml", tmp_path / "small.toml")
    return tmp_path


def _config(work: Path, name: str, **kw) -> Path:
    return small_triaxial(work / name, **kw)


# ------------------------------------------------------------------------------ --out
OUT_CASES = {
    "under-proc": ("/proc/granular-ms-out", "cannot write in /proc"),
    "an-existing-file": ("small.toml", "exists and is not a directory"),
    "below-a-file": ("small.toml/sub", "is not a directory"),
    "the-current-directory": (".", "is the current directory"),
    "the-root-directory": ("/", "root directory"),
}


@pytest.mark.parametrize("ranks", [1, 2])
@pytest.mark.parametrize("case", sorted(OUT_CASES))
def test_triaxial_unusable_out(work, case, ranks):
    out, message = OUT_CASES[case]
    before = tree_digest(work)
    res = run_cli(["triaxial", "small.toml", "--out", out], cwd=work, ranks=ranks)
    assert_clean_error(res, 2, "--out", message)
    assert_unchanged(work, before)


def test_triaxial_out_holding_its_configuration(work):
    (work / "cfg").mkdir()
    _config(work, "cfg/run.toml")
    before = tree_digest(work)
    res = run_cli(["triaxial", "cfg/run.toml", "--out", "cfg"], cwd=work)
    assert_clean_error(res, 2, "--out cfg", "holds the input cfg/run.toml")
    assert_unchanged(work, before)


def test_triaxial_output_dir_of_the_configuration_unwritable(work):
    cfg = work / "out.toml"
    cfg.write_text((work / "small.toml").read_text().replace('dir = "out"', 'dir = "/proc/x"'))
    res = run_cli(["triaxial", "out.toml"], cwd=work, ranks=2)
    assert_clean_error(res, 2, "out.toml: [output] dir", "/proc/x")


@pytest.mark.parametrize("command", [
    ["pivs", "dem", "--no-plot"],
    ["dic", "analyse", "data", "--no-xdmf"],
    ["dem", "triaxial", *DEM],
    ["demo", "experiment-multiscale"],
    ["demo", "dem-multiscale"],
], ids=["pivs", "dic-analyse", "dem-triaxial", "demo-experiment", "demo-dem"])
@pytest.mark.parametrize("ranks", [1, 2])
def test_other_commands_unusable_out(work, command, ranks):
    before = tree_digest(work)
    res = run_cli([*command, "--out", "/proc/granular-ms-out"], cwd=work, ranks=ranks)
    assert_clean_error(res, 2, "--out /proc/granular-ms-out")
    assert_unchanged(work, before)


def test_dic_synthesize_out_is_a_file(work):
    res = run_cli(["dic", "synthesize", "small.toml", *DIC], cwd=work)
    assert_clean_error(res, 2, "OUT small.toml", "not a directory")


# ------------------------------------------------------------------------------ configuration files
CONFIG_CASES = {
    "missing": (None, "no such configuration file"),
    "a-directory": ("dir", "is a directory"),
    "not-utf-8": (b"[mesh]\nkind = \"cyl\xe9nder\"\n", "not UTF-8"),
    "not-toml": ("[mesh\nkind = 1\n", "not valid TOML"),
    "unknown-table": ("small+[extra]\na = 1\n", "unknown table(s) ['extra']"),
    "unknown-key": ("small:steps = 3:steps = 3\nsweeps = 2", "unknown key(s) ['sweeps']"),
    "unknown-mesh-kind": ('small:kind = "cylinder":kind = "sphere"', "[mesh]"),
    "unknown-provider": ('small:name = "constant":name = "oracle"', "[provider] unknown provider 'oracle'"),
    "text-for-a-number": ("small:mu = 1.2:mu = \"1,2\"", "[provider]"),
    "missing-table-file": ('small:name = "constant"\nmu = 1.2\nbeta = 0.2:name = "table"\nfile = "nope.csv"',
                           "[provider] nope.csv: No such file or directory"),
}


def _write_case(work: Path, spec) -> Path:
    path = work / "case.toml"
    if spec is None:
        return path
    if spec == "dir":
        path.mkdir()
    elif isinstance(spec, bytes):
        path.write_bytes(spec)
    elif spec.startswith("small+"):
        path.write_text((work / "small.toml").read_text() + spec[len("small+"):])
    elif spec.startswith("small:"):
        _, old, new = spec.split(":", 2)
        text = (work / "small.toml").read_text()
        assert old in text
        path.write_text(text.replace(old, new))
    else:
        path.write_text(spec)
    return path


@pytest.mark.parametrize("case", sorted(CONFIG_CASES))
def test_triaxial_bad_configuration_into_a_good_result(work, case):
    spec, message = CONFIG_CASES[case]
    _write_case(work, spec)
    before = tree_digest(work / "triaxial")
    res = run_cli(["triaxial", "case.toml", "--out", "triaxial"], cwd=work)
    assert_clean_error(res, 2, "case.toml", message)
    assert_unchanged(work / "triaxial", before)
    assert_no_leftovers(work / "triaxial")


def test_triaxial_bad_configuration_on_two_ranks_is_reported_once(work):
    _write_case(work, CONFIG_CASES["unknown-key"][0])
    res = run_cli(["triaxial", "case.toml", "--out", "triaxial"], cwd=work, ranks=2)
    assert_clean_error(res, 2, "case.toml", "sweeps")


def test_verbose_shows_the_traceback(work):
    res = run_cli(["-v", "triaxial", "missing.toml"], cwd=work)
    assert res.code == 2 and "Traceback" in res.stderr
    assert len(res.error_lines) == 1 and "missing.toml" in res.error_lines[0]


def test_usage_error_exits_2(work):
    res = run_cli(["triaxial"], cwd=work, ranks=2)
    assert res.code == 2 and "Traceback" not in res.stderr
    assert len(res.error_lines) == 1 and "config" in res.error_lines[0]


# ------------------------------------------------------------------------------ failed runs
@pytest.mark.parametrize("ranks", [1, 2])
def test_triaxial_refused_value_leaves_the_previous_result(work, ranks):
    _config(work, "bad.toml", beta=-10.0)
    before = tree_digest(work / "triaxial")
    res = run_cli(["triaxial", "bad.toml", "--out", "triaxial"], cwd=work, ranks=ranks)
    assert_clean_error(res, 2, "bad.toml", "beta")
    assert_unchanged(work / "triaxial", before)
    assert_no_leftovers(work / "triaxial")


@pytest.mark.parametrize("ranks", [1, 2])
def test_triaxial_newton_failure_leaves_the_previous_result(work, ranks):
    # plastic steps of 0.017 axial strain need more than two Newton iterations
    _config(work, "newton.toml", axial_strain=0.05, extra="[solver]\nmax_iterations = 2\nmax_cuts = 0\n")
    before = tree_digest(work / "triaxial")
    res = run_cli(["triaxial", "newton.toml", "--out", "triaxial"], cwd=work, ranks=ranks)
    assert_clean_error(res, 1, "Newton")
    assert_unchanged(work / "triaxial", before)
    assert_no_leftovers(work / "triaxial")


def test_triaxial_failure_into_a_new_directory_creates_nothing(work):
    _config(work, "bad.toml", beta=-10.0)
    res = run_cli(["triaxial", "bad.toml", "--out", "new/deeper/out"], cwd=work)
    assert_clean_error(res, 2, "bad.toml")
    assert not (work / "new").exists()


def test_triaxial_rerun_with_fewer_outputs_leaves_no_stale_files(work):
    _config(work, "noxdmf.toml", extra="")
    cfg = work / "noxdmf.toml"
    cfg.write_text(cfg.read_text().replace('dir = "out"', 'dir = "out"\nxdmf = false'))
    assert {p.name for p in (work / "triaxial").iterdir()} >= {"fields.xdmf", "fields.h5"}
    assert_success(run_cli(["triaxial", "noxdmf.toml", "--out", "triaxial"], cwd=work))
    assert {p.name for p in (work / "triaxial").iterdir()} == {"curves.csv", "summary.json"}
    assert_no_leftovers(work / "triaxial")


#: Load steps of the run that is interrupted in the middle: long enough for an idle machine too
#: (40 steps are solved in 1.6 s there, and an interrupt sent when the field file appears may
#: then come after the ranks have agreed on success: the new result rightly replaces the old).
INTERRUPTED_STEPS = 400


def _interrupted_triaxial(work, ranks):
    _config(work, "long.toml", size=0.002, steps=INTERRUPTED_STEPS, axial_strain=0.03)
    out = work / "triaxial"
    before = tree_digest(out)
    res = run_cli(["triaxial", "long.toml", "--out", "triaxial"], cwd=work, ranks=ranks,
                  interrupt_when=_staging_holds(out, "fields.h5"))
    return res, out, before


@pytest.mark.parametrize("ranks", [1, 2])
def test_triaxial_ctrl_c_in_the_middle_leaves_the_previous_result(work, ranks):
    res, out, before = _interrupted_triaxial(work, ranks)
    assert res.code != 0, res.describe()
    assert "Traceback" not in res.stdout + res.stderr, res.describe()
    assert "SystemError" not in res.stderr
    assert_unchanged(out, before)
    # a process ended by the signal itself cannot remove its staging directory; the next run
    # clears the staging directories of dead processes
    assert_success(run_cli(["triaxial", "small.toml", "--out", "triaxial"], cwd=work, ranks=ranks))
    assert_no_leftovers(out)


def _assert_interrupted(res, ranks: int, command: str = "triaxial") -> None:
    """Exit 130 (under mpirun: mpirun's own 1, whatever the ranks return), and on stderr one
    line ``granular-ms COMMAND: interrupted`` besides the log, no traceback."""
    line = assert_clean_error(res, 130 if ranks == 1 else 1)
    assert line == f"granular-ms {command}: interrupted", res.describe()
    others = [x for x in res.stderr.splitlines()
              if not x.startswith(("INFO ", "WARNING ", "DEBUG ")) and x != line]
    assert others == [], res.describe()


@pytest.mark.parametrize("ranks", [1, 2])
def test_triaxial_ctrl_c_reports_one_line(work, ranks):
    res, out, _ = _interrupted_triaxial(work, ranks)
    _assert_interrupted(res, ranks)
    if ranks == 1:  # under mpirun the launcher may kill rank 0 first; the next run clears up
        assert_no_leftovers(out)


@pytest.mark.parametrize("ranks", [1, 2])
def test_ctrl_c_at_start_up_reports_one_line(work, ranks):
    # the moment is the program's own: every rank has installed its interrupt handler, first
    # thing (before that, Python is starting: see docs/errors-and-outputs.md), and under mpirun
    # has started MPI; the configuration's name is the case's own, to find its processes
    cfg = _config(work, f"startup-{os.getpid()}-{time.monotonic_ns()}.toml")
    out = work / "triaxial"
    before = tree_digest(out)
    res = run_cli(["triaxial", cfg, "--out", "triaxial"], cwd=work, ranks=ranks,
                  interrupt_when=catching_interrupts(str(cfg), ranks, mpi=ranks > 1))
    _assert_interrupted(res, ranks)
    assert_unchanged(out, before)


def _compiling(cache: Path):
    """True while FFCx compiles into ``cache``: a C file without its ``.c.cached`` marker."""
    return lambda: any(not os.path.exists(f"{c}.cached")
                       for c in glob.glob(str(cache / "fenics" / "*.c")))


@pytest.mark.parametrize("ranks", [1, 2])
def test_ctrl_c_during_a_jit_compile_and_the_next_run_compiles(work, ranks):
    # a JIT cache of its own, so that the forms are compiled; under mpirun rank 0 is killed in
    # the middle of the compile, and the rerun waits for it (FFCx's timeout), then compiles
    env = {"XDG_CACHE_HOME": str(work / "xdg")}
    out = work / "triaxial"
    before = tree_digest(out)
    command = ["triaxial", "small.toml", "--out", "triaxial"]
    res = run_cli(command, cwd=work, ranks=ranks, env=env,
                  interrupt_when=_compiling(work / "xdg"))
    _assert_interrupted(res, ranks)
    assert_unchanged(out, before)
    assert_success(run_cli(command, cwd=work, ranks=ranks, env=env))
    assert_no_leftovers(out)


# ------------------------------------------------------------------------------ dem triaxial
def test_dem_bad_option_keeps_the_snapshots_of_a_directory(work):
    snaps = work / "snaps"
    snaps.mkdir()
    for p in (work / "dem").glob("snapshot_*.npz"):
        shutil.copy(p, snaps / p.name)
    before = tree_digest(snaps)
    res = run_cli(["dem", "triaxial", *DEM, "--kappa", "-1", "--out", "snaps"], cwd=work)
    assert_clean_error(res, 2, "kappa")
    assert_unchanged(snaps, before)


def test_dem_bad_option_creates_no_directory(work):
    res = run_cli(["dem", "triaxial", "--particles", "1", "--out", "new", "--no-progress"], cwd=work)
    assert_clean_error(res, 2, "n_particles")
    assert not (work / "new").exists()
    assert_no_leftovers(work / "new")


def test_dem_restart_without_a_checkpoint(work):
    (work / "empty").mkdir()
    res = run_cli(["dem", "triaxial", "--restart", "--out", "empty", "--no-progress"], cwd=work)
    assert_clean_error(res, 2, "--restart", "checkpoint.npz")
    assert list((work / "empty").iterdir()) == []


def test_dem_other_settings_into_a_run_need_overwrite(work):
    before = tree_digest(work / "dem")
    res = run_cli(["dem", "triaxial", *DEM, "--seed", "4", "--out", "dem"], cwd=work)
    assert_clean_error(res, 2, "--out dem", "--overwrite")
    assert_unchanged(work / "dem", before)


def test_dem_leftover_checkpoint_does_not_block_a_rerun(work):
    snaps = sorted(p.name for p in (work / "dem").glob("snapshot_*.npz"))
    res = run_cli(["dem", "triaxial", *DEM, "--out", "dem"], cwd=work)
    assert_success(res)
    assert "reusing the finished run with the same settings" in res.stderr
    assert sorted(p.name for p in (work / "dem").glob("snapshot_*.npz")) == snaps
    assert_no_leftovers(work / "dem")


def test_dem_unreadable_kept_run_is_run_anew(work):
    partial = work / ".fresh.partial"
    partial.mkdir()
    (partial / "checkpoint.npz").write_bytes(b"not a zip file")
    res = run_cli(["dem", "triaxial", *DEM, "--out", "fresh"], cwd=work)
    assert_success(res)
    assert json.loads((work / "fresh" / "run.json").read_text())["completed"]
    assert_no_leftovers(work / "fresh")


def test_dem_ctrl_c_keeps_the_previous_run_and_the_same_command_continues(work):
    out = work / "dem"
    before = tree_digest(out)
    command = ["dem", "triaxial", *DEM_LONG, "--overwrite", "--out", "dem"]
    res = run_cli(command, cwd=work, interrupt_when=_staging_holds(out, "snapshot_0002.npz"))
    assert_clean_error(res, 130)
    assert "SystemError" not in res.stderr and "Exception ignored" not in res.stderr
    assert_unchanged(out, before)
    assert [p.name for p in leftovers(out)] == [".dem.partial"]
    res = run_cli(command, cwd=work)
    assert_success(res)
    assert "continuing the run with the same settings in" in res.stderr
    run = json.loads((out / "run.json").read_text())
    assert run["completed"] and len(run["snapshots"]) == 11
    assert_no_leftovers(out)


def test_dem_on_two_ranks_runs_once(work):
    res = run_cli(["dem", "triaxial", *DEM, "--out", "two"], cwd=work, ranks=2)
    assert_success(res)
    assert res.stdout.count('"n_particles"') == 1
    assert sorted(p.name for p in (work / "two").glob("snapshot_*.npz")) == [
        "snapshot_0000.npz", "snapshot_0001.npz", "snapshot_0002.npz"]


# ------------------------------------------------------------------------------ pivs
def test_pivs_rerun_with_fewer_cells_leaves_no_stale_cell_files(work):
    assert (work / "pivs" / "cell_7.csv").exists()
    assert_success(run_cli(["pivs", "dem", "--cells", "grid:1,1,2", "--out", "pivs", "--no-plot"],
                           cwd=work))
    assert sorted(p.name for p in (work / "pivs").iterdir()) == [
        "cell_0.csv", "cell_1.csv", "global.csv", "pivs.npz"]


@pytest.mark.parametrize("ranks", [1, 2])
def test_pivs_bad_cells_leave_the_previous_result(work, ranks):
    before = tree_digest(work / "pivs")
    res = run_cli(["pivs", "dem", "--cells", "grid:2,2", "--out", "pivs"], cwd=work, ranks=ranks)
    assert_clean_error(res, 2, "grid:2,2")
    assert_unchanged(work / "pivs", before)
    assert_no_leftovers(work / "pivs")


def test_pivs_missing_snapshots(work):
    res = run_cli(["pivs", "nowhere", "--out", "p"], cwd=work)
    assert_clean_error(res, 2, "nowhere")
    assert not (work / "p").exists()


def test_pivs_out_is_the_snapshot_directory(work):
    before = tree_digest(work / "dem")
    res = run_cli(["pivs", "dem", "--out", "dem"], cwd=work)
    assert_clean_error(res, 2, "--out dem", "holds the input")
    assert_unchanged(work / "dem", before)


# ------------------------------------------------------------------------------ dic
def test_dic_analyse_of_a_coarse_synthesized_set(work):
    """``dic synthesize --spacing 100`` then ``dic analyse``: no crash in the figures."""
    assert_success(run_cli(["dic", "synthesize", "coarse", "--spacing", "100"], cwd=work))
    res = run_cli(["dic", "analyse", "coarse", "--out", "coarse_analysis", "--no-xdmf"], cwd=work)
    assert_success(res)
    assert (work / "coarse_analysis" / "dic.png").stat().st_size > 0


@pytest.mark.parametrize("ranks", [1, 2])
def test_dic_analyse_bad_option_leaves_the_previous_analysis(work, ranks):
    before = tree_digest(work / "analysis")
    res = run_cli(["dic", "analyse", "data", "--out", "analysis", "--voxel-size", "20"],
                  cwd=work, ranks=ranks)
    assert_clean_error(res, 2, "implausibly large")
    assert_unchanged(work / "analysis", before)
    assert_no_leftovers(work / "analysis")


def test_dic_analyse_of_a_shorter_set_leaves_no_mix(work):
    assert_success(run_cli(["dic", "synthesize", "short", *DIC, "--band-stages", "3"], cwd=work))
    stages = len(json.loads((work / "short" / "truth.json").read_text())["files"])
    old = len(list((work / "analysis").glob("elements_stage_*.csv")))
    assert stages < old
    assert_success(run_cli(["dic", "analyse", "short", "--out", "analysis", "--no-xdmf"], cwd=work))
    assert sorted(p.name for p in (work / "analysis").glob("elements_stage_*.csv")) == sorted(
        f"elements_stage_{k}.csv" for k in range(1, stages + 1))
    assert_no_leftovers(work / "analysis")


def test_dic_analyse_failure_leaves_no_calibration_for_the_provider(work):
    (work / "broken").mkdir()
    for p in (work / "data").iterdir():
        if p.name != "stage_03.tsv":
            shutil.copy(p, work / "broken" / p.name)
    res = run_cli(["dic", "analyse", "broken", "--out", "fresh"], cwd=work, ranks=2)
    assert_clean_error(res, 2, "broken", "stage 3 is missing")
    assert not (work / "fresh").exists()
    assert_no_leftovers(work / "fresh")


def test_dic_analyse_out_is_the_data_set(work):
    before = tree_digest(work / "data")
    res = run_cli(["dic", "analyse", "data", "--out", "data"], cwd=work)
    assert_clean_error(res, 2, "--out data", "holds the input")
    assert_unchanged(work / "data", before)


def test_dic_analyse_missing_data_set(work):
    res = run_cli(["dic", "analyse", "nowhere", "--out", "a"], cwd=work)
    assert_clean_error(res, 2, "nowhere")
    assert not (work / "a").exists()


def test_dic_synthesize_refuses_a_data_set_without_force(work):
    before = tree_digest(work / "data")
    res = run_cli(["dic", "synthesize", "data", *DIC, "--seed", "5"], cwd=work)
    assert_clean_error(res, 2, "data", "--force")
    assert_unchanged(work / "data", before)


def test_dic_synthesize_bad_beta_curve(work):
    res = run_cli(["dic", "synthesize", "new", "--beta-curve", "0:0.1,x"], cwd=work)
    assert_clean_error(res, 2, "--beta-curve")
    assert not (work / "new").exists()


# ------------------------------------------------------------------------------ demos
@pytest.mark.parametrize("ranks", [1, 2])
def test_demo_dem_bad_option(work, ranks):
    res = run_cli(["demo", "dem-multiscale", "--out", "demo", "--elastic-fraction", "2"],
                  cwd=work, ranks=ranks)
    assert_clean_error(res, 2, "elastic_fraction")
    assert not (work / "demo").exists()


def test_demo_experiment_missing_data(work):
    res = run_cli(["demo", "experiment-multiscale", "--out", "demo", "--data", "nowhere"],
                  cwd=work, ranks=2)
    assert_clean_error(res, 2, "nowhere")
    assert not (work / "demo").exists()
    assert_no_leftovers(work / "demo")


def test_demo_experiment_out_is_its_data_set(work):
    before = tree_digest(work / "data")
    res = run_cli(["demo", "experiment-multiscale", "--out", "data", "--data", "data"], cwd=work)
    assert_clean_error(res, 2, "--out data", "holds the input")
    assert_unchanged(work / "data", before)


# ------------------------------------------------------------------------------ a full disk
@pytest.fixture
def small_disk(tmp_path):
    """A 300 kB file system (tmpfs) holding a good triaxial result. Mounting needs root: a
    developer's unprivileged run skips the full-disk cases; as root (CI, the Debian chroots,
    this project's machines) the mount must work."""
    disk = tmp_path / "disk"
    disk.mkdir()
    if os.geteuid() != 0:
        pytest.skip("a full disk is made by mounting a small tmpfs, which needs root")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(disk)],
                          capture_output=True, text=True)
    assert done.returncode == 0, f"mounting a tmpfs as root failed: {done.stderr}"
    try:
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


@pytest.mark.parametrize("ranks", [1, 2])
def test_triaxial_full_disk_leaves_the_previous_result(work, small_disk, ranks):
    assert_success(run_cli(["triaxial", "small.toml", "--out", small_disk / "good"], cwd=work))
    before = tree_digest(small_disk / "good")
    _config(work, "long.toml", size=0.002, steps=40, axial_strain=0.03)  # outgrows the disk
    res = run_cli(["triaxial", "long.toml", "--out", small_disk / "good"], cwd=work, ranks=ranks)
    # named as the user gave it, with the reason; HDF5's own error stack is not printed
    line = assert_clean_error(res, 1, f"{small_disk / 'good'}/fields.xdmf", "no space left on device",
                              "previous result is kept")
    assert ".staging-" not in line and "HDF5-DIAG" not in res.stderr
    assert_unchanged(small_disk / "good", before)
    assert_no_leftovers(small_disk / "good")


def test_dem_full_disk_at_a_checkpoint(work, small_disk):
    res = run_cli(["dem", "triaxial", *DEM, "--out", small_disk / "run"], cwd=work)
    assert_clean_error(res, 1, "No space left on device", str(small_disk))
    assert "Exception ignored" not in res.stderr and "seek of closed file" not in res.stderr
    assert not (small_disk / "run").exists()


# ------------------------------------------------------------------------------ the error path
def _raise(exc):
    def fn():
        raise exc
    return fn


@pytest.mark.parametrize("exc, code, text", [
    (InputError("run.toml: [loading] steps: expected an integer"), 2, "error: run.toml: [loading]"),
    (ComputationError("step 3: Newton did not converge"), 1, "error: step 3: Newton"),
    (OSError(28, "No space left on device", "out/fields.h5"), 1,
     "error: out/fields.h5: No space left on device"),
    (KeyboardInterrupt(), 130, "interrupted"),
], ids=["input", "computation", "system", "interrupt"])
def test_one_line_per_kind_of_failure(capsys, exc, code, text):
    assert cli.guarded("triaxial", _raise(exc), comm=None) == code
    err = capsys.readouterr().err
    assert err.startswith(f"granular-ms triaxial: {text}")
    assert err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize("status, code, err", [
    (None, 0, ""),
    (3, 3, ""),
    ("cannot go on", 1, "granular-ms triaxial: error: cannot go on\n"),
], ids=["none", "integer", "message"])
def test_sys_exit_inside_a_command_is_read_as_python_reads_it(capsys, status, code, err):
    # sys.exit(None) is a success, and a message is printed: kept silent, a library's
    # sys.exit("...") ended a rank with status 1 and no word
    def fn():
        sys.exit(status)
    assert cli.guarded("triaxial", fn, comm=None) == code
    assert capsys.readouterr().err == err


@pytest.mark.mpi
def test_a_status_without_a_message_on_several_ranks_is_still_reported(capsys):
    # the last rank fails without a word; on one rank (the serial pass) that is rank 0 itself
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    assert cli.guarded("triaxial", lambda: 4 if comm.rank == comm.size - 1 else 0, comm=comm) == 4
    err = capsys.readouterr().err
    assert err == ("granular-ms: failed with status 4 and no message\n" if comm.rank == 0 else "")


def test_a_failure_at_start_up_is_reported_too(capsys, monkeypatch):
    """An error before the command's own error handling (starting MPI, building the parser) is
    one line as well, with the traceback of a bug (it was Python's bare traceback)."""
    monkeypatch.setattr(cli, "build_parser", _raise(InputError("the parser: a broken plug-in")))
    assert cli.main(["triaxial", "run.toml"]) == 2
    err = capsys.readouterr().err
    assert err == "granular-ms triaxial: error: the parser: a broken plug-in\n"
    monkeypatch.setattr(cli, "build_parser", _raise(ZeroDivisionError("division by zero")))
    assert cli.main(["triaxial", "run.toml"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err
    assert err.splitlines()[-1].startswith("granular-ms triaxial: internal error (ZeroDivisionError)")


def test_a_bug_shows_its_traceback(capsys):
    assert cli.guarded("triaxial", _raise(ZeroDivisionError("division by zero")), comm=None) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and "ZeroDivisionError" in err
    assert err.splitlines()[-1].startswith("granular-ms triaxial: internal error (ZeroDivisionError)")
