"""A DEM triaxial that is not quasi-static is flagged in run.json and warned about; one that is
carries ``quasi_static: true``."""

from __future__ import annotations

import json

from cli_cases import run_cli

SHORT = ["--particles", "120", "--seed", "3", "--block-steps", "500", "--no-progress"]


def test_an_undamped_fast_shearing_is_flagged(tmp_path):
    # the fastest inertial number allowed, without local damping: the unbalanced-force ratio
    # reaches about 0.1 while shearing, twice the quasi-static limit
    res = run_cli(["dem", "triaxial", *SHORT, "--axial-strain", "0.02", "--snapshot-spacing", "0.01",
                   "--inertial-number", "1e-2", "--local-damping", "0", "--out", "fast"], cwd=tmp_path)
    assert res.code == 0, res.describe()
    run = json.loads((tmp_path / "fast" / "run.json").read_text())
    assert run["quasi_static"] is False
    assert run["max_unbalanced_force"] > run["quasi_static_limits"]["unbalanced_force"]
    warnings = [line for line in res.stderr.splitlines() if "not quasi-static" in line]
    assert len(warnings) == 1 and "unbalanced-force ratio up to" in warnings[0]


def test_a_damped_slow_shearing_is_quasi_static(tmp_path):
    res = run_cli(["dem", "triaxial", *SHORT, "--axial-strain", "0.004", "--snapshot-spacing", "0.002",
                   "--inertial-number", "5e-3", "--out", "slow"], cwd=tmp_path)
    assert res.code == 0, res.describe()
    run = json.loads((tmp_path / "slow" / "run.json").read_text())
    assert run["quasi_static"] is True and "not quasi-static" not in res.stderr
    assert run["max_inertial_number"] <= run["quasi_static_limits"]["inertial_number"]


def test_a_packing_below_the_stable_coordination_is_no_sample():
    """The loose cloud the consolidation starts from has no contacts: it is refused; the
    consolidated 120-sphere sample (coordination about 4 between spheres, more with the
    walls) is not."""
    from granular_ms.dem.triaxial import MIN_COORDINATION, TriaxialConfig, TriaxialRun, unstable_packing

    run = TriaxialRun(TriaxialConfig(n_particles=120, axial_strain=0.0, block_steps=500), None)
    run._setup()
    assert "mean coordination of 0.00" in unstable_packing(run.engine)
    run.run()
    assert run.engine.coordination_number(with_walls=True) > MIN_COORDINATION
    assert unstable_packing(run.engine) is None
