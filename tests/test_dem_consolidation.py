"""Isotropic consolidation of a small polydisperse sample by servo-controlled walls.

It must reach σ_c within 1 % on every wall with an unbalanced-force ratio below 0.01, and the
stress the walls measure must agree within 2 % with the average stress computed by the micro
module from the snapshot's contacts (an independent path: per-contact forces and branch
vectors versus the summed wall forces).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from granular_ms.dem.checkpoint import load_checkpoint
from granular_ms.dem.triaxial import TriaxialConfig, TriaxialRun
from granular_ms.dem.walls import wall_areas, wall_pushes
from granular_ms.micro import average_stress, load_snapshot, wall_normal_stress

SIGMA_C = 170e3


@pytest.fixture(scope="module")
def consolidated(tmp_path_factory):
    out = tmp_path_factory.mktemp("consolidation")
    cfg = TriaxialConfig(n_particles=250, confining=SIGMA_C, axial_strain=0.0, seed=11)
    run = TriaxialRun(cfg, out)
    summary = run.run()
    return out, run, summary


def test_walls_reach_confining_stress(consolidated):
    out, run, summary = consolidated
    eng = run.engine
    stress = wall_pushes(eng.wall_pos, eng.wall_force) / wall_areas(eng.wall_pos)
    np.testing.assert_allclose(stress, SIGMA_C, rtol=0.01)
    assert eng.unbalanced_force_ratio() < 0.01
    assert summary["final_unbalanced_force"] < 0.01
    assert summary["consolidated"]["p"] == pytest.approx(-SIGMA_C, rel=0.01)
    # dense: frictionless compaction, then friction on
    assert summary["consolidated"]["solid_fraction"] > 0.55
    assert eng.contact.mu == pytest.approx(0.5)


def test_wall_stress_matches_micro_average(consolidated):
    out, run, _ = consolidated
    snap = load_snapshot(out / "snapshot_0000.npz")
    assert snap.stage == 0 and not np.any(snap.displacements)
    assert snap.contact_is_wall.any() and (~snap.contact_is_wall).any()
    micro = average_stress(snap)
    walls = wall_normal_stress(snap)
    np.testing.assert_allclose(walls, run.engine.wall_stress().diagonal(), rtol=1e-12)
    np.testing.assert_allclose(np.diag(micro), walls, rtol=0.02)
    assert np.trace(micro) / 3 == pytest.approx(walls.mean(), rel=0.02)
    # shear stresses are small (frictionless walls; finite sample)
    off = micro - np.diag(np.diag(micro))
    assert np.abs(off).max() < 0.1 * SIGMA_C
    # the engine's own contact sum is the same quantity
    np.testing.assert_allclose(run.engine.contact_stress(), micro, rtol=1e-10, atol=1e-6)


def test_run_files(consolidated):
    out, run, summary = consolidated
    data = json.loads((out / "run.json").read_text())
    for key in ("n_particles", "steps", "dt", "wall_time_s", "particle_steps_per_s", "peak_q",
                "peak_mu", "max_inertial_number", "final_unbalanced_force"):
        assert key in data
    assert data["n_particles"] == 250
    assert data["steps"] == run.engine.step_count > 0
    header = (out / "history.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["phase", "step", "time", "axial_strain"]
    eng, info, arrays = load_checkpoint(out / "checkpoint.npz")
    np.testing.assert_array_equal(eng.pos, run.engine.pos)
    np.testing.assert_array_equal(eng.spring, run.engine.spring)
    assert info["phase"] == "done"
