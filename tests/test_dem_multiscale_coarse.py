"""The DEM multiscale workflow on a coarsely recorded run: one stage after the first below the
linear-part threshold (the case that made the fit of the linear part fail on one build).

A real DEM run (300 spheres to 0.02 axial strain, recorded every 0.002) and real continuum
solves: the probe's K, G and the μ hold do not need more stages; the fit, when asked for,
fails with one line.
"""

from __future__ import annotations

import numpy as np
import pytest

import dolfinx  # noqa: F401 - a missing dolfinx fails the module here

from granular_ms.errors import InputError
from granular_ms.micro.upscale import linear_part
from granular_ms.workflows import dem_multiscale
from granular_ms.workflows.dem_multiscale import DemMultiscaleConfig

#: The continuum keeps the demo's load step (0.001 of axial strain: 2 per recorded stage); with
#: one step per coarse stage the frozen PIVs lag a whole 0.002 behind the DEM (1-cell L2 of q
#: 10.6 % against 7.0 % with 2 steps, measured on Debian 12), which is not what this tests.
COARSE = dict(particles=300, axial_strain=0.02, snapshot_spacing=0.002, inertial_number=5e-3,
              block_steps=500, steps_per_stage=2)


@pytest.fixture(scope="module")
def coarse(tmp_path_factory):
    out = tmp_path_factory.mktemp("coarse")
    summary = dem_multiscale.run(out, DemMultiscaleConfig(**COARSE))
    return out, summary


def test_one_stage_below_the_threshold_is_enough(coarse):
    _, summary = coarse
    direct_q = np.loadtxt(coarse[0] / "direct.csv", delimiter=",", skiprows=1,
                          usecols=5)  # stage, eps_a, eps_s, eps_v, p, q, ...
    threshold = summary["linear_part"]["q_threshold"]
    assert threshold == pytest.approx(0.6 * direct_q.max())
    # the case itself: only stage 1 after stage 0 lies below 0.6 of the peak
    assert np.count_nonzero(direct_q[1:] <= threshold) == 1 and direct_q[2] > threshold
    assert summary["linear_part"]["stages"] == 2
    e = summary["elastic"]
    assert e["source"] == "probe" and "only 1 stage(s) after the first" in e["fit"]["error"]
    assert e["probe"]["linearity"] < 0.05
    for cells, v in summary["variants"].items():
        assert v["step_cuts"] == 0, cells
        # within the same physical bound as the finely recorded demo (measured: 4.8 % and 7.0 %)
        assert v["relative_l2_q"] < 0.10, (cells, v["relative_l2_q"])
        assert v["peak_q_multiscale"] == pytest.approx(v["peak_q_direct"], rel=0.10), cells


def test_the_fit_of_too_short_a_linear_part_is_one_line(coarse):
    out, _ = coarse
    cfg = DemMultiscaleConfig(**COARSE, elastic="fit", cells=(1,))
    with pytest.raises(InputError, match=r"only 1 stage\(s\) after the first .*elastic = probe") as info:
        dem_multiscale.run(out, cfg)
    assert "\n" not in str(info.value)


def test_the_demo_command_reports_it_without_a_traceback(coarse, capsys):
    from granular_ms.cli import main

    out, _ = coarse
    args = ["demo", "dem-multiscale", "--out", str(out), "--cells", "1", "--elastic", "fit",
            "--particles", "300", "--axial-strain", "0.02", "--snapshot-spacing", "0.002",
            "--inertial-number", "5e-3", "--block-steps", "500", "--steps-per-stage", "2"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "only 1 stage(s) after the first" in err and "Traceback" not in err


def _history(q_kpa):
    from granular_ms.pivs import PivHistory

    s = len(q_kpa)
    eps = np.zeros((s, 3, 3))
    eps[:, 2, 2] = -np.arange(s) * 1e-3
    sig = np.tile(-1e5 * np.eye(3), (s, 1, 1))
    sig[:, 2, 2] -= np.asarray(q_kpa, float) * 1e3
    return PivHistory.from_tensors("global", np.arange(s), eps, sig)


@pytest.mark.parametrize("q_kpa, stages", [
    ([0, 30, 50, 90, 100], 3),   # two stages after the first below 60 kPa
    ([0, 40, 80, 90, 100], 2),   # one
    ([0, 80, 90, 100], 2),       # none: the hold still reaches stage 1
    ([0, 10, 20, 30], 4),        # all
])
def test_linear_part_exists_whatever_the_count_below_the_threshold(q_kpa, stages):
    assert linear_part(_history(q_kpa), 60e3) == stages


def test_linear_part_of_a_single_stage_is_one_line():
    with pytest.raises(InputError, match="1 stage"):
        linear_part(_history([0]), 60e3)
