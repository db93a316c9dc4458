"""A short triaxial run through the command line: files, snapshots, determinism and restart."""

from __future__ import annotations

import json

import numpy as np
import pytest

from granular_ms.cli import main
from granular_ms.dem.triaxial import TriaxialConfig, TriaxialRun
from granular_ms.micro import load_snapshot, load_snapshots

ARGS = ["--particles", "120", "--axial-strain", "0.004", "--snapshot-spacing", "0.002",
        "--inertial-number", "5e-3", "--seed", "3", "--block-steps", "500", "--no-progress"]


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("triaxial")
    assert main(["dem", "triaxial", *ARGS, "--out", str(out)]) == 0
    return out


def test_cli_writes_run_json_and_snapshots(cli_run, capsys):
    data = json.loads((cli_run / "run.json").read_text())
    for key in ("n_particles", "steps", "dt", "wall_time_s", "particle_steps_per_s", "peak_q",
                "peak_mu", "max_inertial_number", "final_unbalanced_force"):
        assert data[key] is not None, key
    assert data["n_particles"] == 120 and data["completed"]
    assert data["axial_strain"] == pytest.approx(0.004, rel=1e-6)
    assert data["peak_q"] > 0 and data["peak_mu"] > 0
    # the strain rate follows the requested inertial number (measured one within a factor 2)
    assert 2.5e-3 < data["max_inertial_number"] < 1e-2
    snaps = load_snapshots(cli_run)
    assert [s.stage for s in snaps] == [0, 1, 2]
    axial = [s.meta["axial_strain"] for s in snaps]
    np.testing.assert_allclose(axial, [0.0, 0.002, 0.004], atol=1e-9)
    last = snaps[-1]
    lz0 = snaps[0].lengths[2]
    assert (lz0 - last.lengths[2]) / lz0 == pytest.approx(0.004, rel=1e-6)
    np.testing.assert_allclose(last.displacements, last.positions - snaps[0].positions)
    assert last.wall_forces is not None and last.num_contacts > 0


def test_cli_refuses_a_run_with_other_settings(cli_run, capsys):
    before = {p.name: p.read_bytes() for p in cli_run.iterdir()}
    assert main(["dem", "triaxial", *ARGS, "--seed", "4", "--out", str(cli_run)]) == 2
    assert "--overwrite replaces it" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in cli_run.iterdir()} == before


@pytest.mark.parametrize("phase", ["compaction", "shear"])
def test_restart_is_bit_identical(cli_run, tmp_path, phase):
    data = json.loads((cli_run / "run.json").read_text())
    cfg = TriaxialConfig.from_dict(data["config"])
    full_steps = data["steps"]
    stop = 1000 if phase == "compaction" else data["consolidation_steps"] + data["shear_steps"] // 2
    first = TriaxialRun(cfg, tmp_path).run(stop_after_steps=stop)
    assert not first["completed"]
    info = json.loads((tmp_path / "run.json").read_text())
    assert info["steps"] < full_steps
    if phase == "shear":
        assert info["steps"] > data["consolidation_steps"]
    resumed = TriaxialRun.resume(tmp_path).run()
    assert resumed["completed"] and resumed["steps"] == full_steps
    a = load_snapshot(cli_run / "snapshot_0002.npz")
    b = load_snapshot(tmp_path / "snapshot_0002.npz")
    for name in ("positions", "displacements", "contact_ids", "contact_forces", "box", "wall_forces"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_cli_restart_of_finished_run_is_harmless(cli_run):
    before = (cli_run / "snapshot_0002.npz").read_bytes()
    assert main(["dem", "triaxial", "--out", str(cli_run), "--restart", "--no-progress"]) == 0
    assert (cli_run / "snapshot_0002.npz").read_bytes() == before


def test_bad_input_is_reported(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:  # argparse's usage error
        main(["dem", "triaxial", "--particles", "1", "--out", str(tmp_path / "x"), "--no-progress"])
    assert exc.value.code == 2
    assert "argument --particles: n_particles = 1: must be >= 64" in capsys.readouterr().err
    assert main(["dem", "triaxial", "--restart", "--out", str(tmp_path / "none"),
                 "--no-progress"]) == 2
    assert "no such file" in capsys.readouterr().err
    assert not (tmp_path / "x").exists() and not (tmp_path / "none").exists()
