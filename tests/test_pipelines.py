"""The shared pipelines: one upscaling from snapshots to unit-cell PIV histories, one DEM run
cache, and the TOML the multiscale demo writes for its continuum runs.

(The demo's run.toml reproducing its curves is checked in tests/test_demo_dem_multiscale.py, on
the demo's reduced case.)
"""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from granular_ms import tomlfile
from granular_ms.cli import main
from granular_ms.errors import InputError
from granular_ms.micro.upscale import UpscaleOptions, cell_histories, hold_elastic_range, linear_part
from granular_ms.pivs import read_csv

from synthetic_snapshots import cubic_lattice

#: q of the stages, kPa: linear up to stage 3 at 0.6 of the peak (q <= 84 kPa), then hardening
Q_KPA = (0.0, 30.0, 60.0, 80.0, 110.0, 130.0, 140.0)


def lattice_test():
    """A lattice compressed in z at 100 kPa lateral stress, q as :data:`Q_KPA`."""
    return [cubic_lattice((4, 4, 4), 1e-3, stress=(-1e5, -1e5, -1e5 - 1e3 * q),
                          stretch=(2e-4 * k, 2e-4 * k, -1e-3 * k), stage=k)
            for k, q in enumerate(Q_KPA)]


def test_toml_round_trip_is_exact():
    data = {"mesh": {"kind": "box", "lengths": [0.006791429338464282, 1e-300, 3.0], "cells": [2, 2, 2]},
            "material": {"shear_modulus": 32629261.172510117, "poisson": 0.15019379203848415},
            "provider": {"name": 'a "dem"', "run": "/tmp/é x", "smooth": 1, "flag": False,
                         "triaxial": {"n_particles": 300, "spread": 1.0 / 3.0, "servo_integral_steps": 1000.0}},
            "output": {"xdmf": True}}
    text = tomlfile.dumps(data, "two\nlines")
    assert text.startswith("# two\n# lines\n")
    assert tomllib.loads(text) == data
    assert "[provider.triaxial]" in text
    for bad in (float("nan"), None):
        with pytest.raises(ValueError, match="TOML"):
            tomlfile.dumps({"t": {"x": bad}})


def test_hold_keeps_mu_over_the_linear_part_and_raw_leaves_it():
    snaps = lattice_test()
    raw = cell_histories(snaps, UpscaleOptions(cells="grid:1,1,2"))
    held = cell_histories(snaps, UpscaleOptions(cells="grid:1,1,2", elastic_range="hold",
                                                elastic_fraction=0.6))
    assert raw.linear_stages is None and set(raw.histories) == {"global", "cell_0", "cell_1"}
    assert held.linear_stages == 4 == linear_part(raw.global_history, 0.6 * 140e3)
    assert held.q_threshold == pytest.approx(84e3)
    for key, h in raw.histories.items():
        expected = hold_elastic_range(h, 4)
        np.testing.assert_array_equal(held.histories[key].mu, expected.mu)
        np.testing.assert_array_equal(held.histories[key].beta, h.beta)
        assert np.all(held.histories[key].mu[:4] == h.mu[3]) and h.mu[0] != h.mu[3]
    with pytest.raises(InputError, match=r"\[upscale\] elastic_range = \"held\""):
        UpscaleOptions(elastic_range="held")
    with pytest.raises(InputError, match="elastic_fraction"):
        UpscaleOptions(elastic_fraction=1.0)


def test_the_provider_and_the_command_take_the_same_histories(tmp_path):
    from granular_ms.micro.snapshot import save_snapshots
    from granular_ms.providers.cells_field import field_from_snapshots

    snaps = lattice_test()
    options = dict(cells="octants", smooth=3, elastic_range="hold", elastic_fraction=0.5)
    up = cell_histories(snaps, UpscaleOptions(**options))
    field = field_from_snapshots(snaps, mapping="nearest", **options)
    assert len(field.histories) == 8
    for k, h in enumerate(field.histories):
        np.testing.assert_array_equal(h.mu, up.histories[f"cell_{k}"].mu)
        np.testing.assert_array_equal(h.beta, up.histories[f"cell_{k}"].beta)
    save_snapshots(tmp_path / "s", snaps)
    assert main(["pivs", str(tmp_path / "s"), "--out", str(tmp_path / "o"), "--no-plot",
                 "--smooth", "3", "--elastic-range", "hold", "--elastic-fraction", "0.5"]) == 0
    written = read_csv(tmp_path / "o" / "global.csv")
    np.testing.assert_allclose(written.mu, up.global_history.mu, rtol=1e-12)
    assert written.meta["elastic_range"]["last_linear_stage"] == up.linear_stages - 1


def _fake_run(directory, config):
    directory.mkdir()
    (directory / "run.json").write_text(json.dumps({"completed": True, "config": config.to_dict(),
                                                    "snapshots": []}))


def test_a_finished_run_of_the_same_settings_is_reused_untouched(tmp_path):
    from granular_ms.dem.runcache import ensure_run
    from granular_ms.dem.triaxial import TriaxialConfig

    cfg = TriaxialConfig(n_particles=100, axial_strain=0.01, snapshot_spacing=0.005)
    _fake_run(tmp_path / "run", cfg)
    before = (tmp_path / "run" / "run.json").read_bytes()
    summary = ensure_run(tmp_path / "run", cfg)
    assert summary["cached"] is True and summary["config"] == cfg.to_dict()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    assert (tmp_path / "run" / "run.json").read_bytes() == before


def test_the_provider_refuses_a_run_of_other_settings(tmp_path):
    from granular_ms import providers
    from granular_ms.dem.triaxial import TriaxialConfig

    _fake_run(tmp_path / "run", TriaxialConfig(n_particles=100, seed=1))
    before = (tmp_path / "run" / "run.json").read_bytes()
    with pytest.raises(InputError, match=r"provider 'dem'.*other settings \(seed\); remove it or "
                                         r"change 'run'"):
        providers.create("dem", run=str(tmp_path / "run"), triaxial={"n_particles": 100, "seed": 2})
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == ["run.json"]
    assert (tmp_path / "run" / "run.json").read_bytes() == before
