"""Calibration on load curves known only at the scans: the elastic stages, G and K, μ_cv, the
localisation stage and the plastic β, on the default family (granular_ms.dic.synthesize) and on
the independently generated second one (tests/dic_family_b.py), with their answers."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from granular_ms.dic.analysis import analyse_dataset
from granular_ms.dic.calibration import calibrate
from granular_ms.dic.dataset import open_dataset
from granular_ms.dic.readers.loadcurve import read as read_curve
from granular_ms.dic.synthesize import Spec, synthesize
from granular_ms.workflows.experiment_multiscale import hostun_spec

FAMILY_B = Path(__file__).parent / "dic_family_b.py"


@pytest.fixture(scope="module")
def family_a(tmp_path_factory):
    """The demo's Hostun-like set, its load curve recorded at the scans only."""
    root = tmp_path_factory.mktemp("famA") / "data"
    spec = hostun_spec()
    truth = synthesize(root, Spec(**{**spec.__dict__, "records_per_stage": 1}))
    return root, truth, analyse_dataset(open_dataset(root))


@pytest.fixture(scope="module")
def family_b(tmp_path_factory):
    root = tmp_path_factory.mktemp("famB") / "data"
    subprocess.run([sys.executable, str(FAMILY_B), str(root)], check=True, capture_output=True)
    truth = json.loads((root / "truth.json").read_text())
    return root, truth, analyse_dataset(open_dataset(root))


def test_default_family_at_the_scans_only(family_a):
    root, truth, a = family_a
    c = a.calibration
    assert len(a.curve.q) == a.num_stages + 1  # one record per scan
    assert c.last_elastic_stage == truth["last_elastic_stage"] == 2
    assert c.elastic_rule.startswith("dilatancy")
    assert c.mu_cv == pytest.approx(truth["mu_cv"], abs=0.005)
    assert c.mu_cv_elastic_end == pytest.approx(truth["mu_cv"], rel=1e-6)
    assert c.shear_modulus == pytest.approx(truth["shear_modulus"], rel=3e-3)
    assert c.poisson == pytest.approx(truth["poisson"], abs=3e-3)
    assert a.split_stage == truth["peak_stage"] + 1
    assert not a.warnings
    summary = a.summary()
    assert "stage 2 is the last elastic stage" in summary["elastic_stages"]["reason"]
    assert "stage 5" in summary["localisation"]["reason"]
    # plastic beta of the homogeneous stages and of the band against the answer
    beta = np.array([s["beta"] for s in truth["stages"]])
    assert np.abs(a.beta_all[3:5] - beta[3:5]).max() <= 0.01
    # from the band's core (the band elements with at least the median plastic shear of the
    # increment): the elements straddling the band's edge read +0.006 to +0.008 of spurious
    # dilatancy here (the median over all band elements: 0.0376, 0.0208, 0.0135 against
    # 0.0299, 0.0153, 0.0074)
    assert np.abs(a.beta_band[5:8] - beta[5:8]).max() <= 0.002
    assert not a.outside_flowing[5:].any()
    # the unloading blocks keep the peak friction, never below mu_cv
    assert np.all(a.beta_outside[5:] == pytest.approx(c.peak_mu - c.mu_cv))


def test_second_family(family_b):
    root, truth, a = family_b
    c = a.calibration
    assert c.last_elastic_stage == truth["last_elastic_stage"]
    assert c.shear_modulus == pytest.approx(truth["shear_modulus"], rel=5e-3)
    assert c.poisson == pytest.approx(truth["poisson"], abs=5e-3)
    # the paper's -q/p at the end of the elastic stages (1.40) lies below mu_cv: the first
    # plastic stage is contractive; -q/p - beta of the homogeneous plastic stages finds it
    assert c.mu_cv_elastic_end == pytest.approx(truth["stress_ratio_end_of_elastic"], rel=1e-6)
    assert c.mu_cv == pytest.approx(truth["mu_cv"], abs=0.015)
    assert c.mu_cv_stress_dilatancy == c.mu_cv and c.homogeneous_stages == (3, 4)
    assert any("mu_cv: -q/p at the end of the elastic stages is 1.4000" in w for w in a.warnings)
    paper = analyse_dataset(open_dataset(root), mu_cv_rule="elastic-end").calibration
    assert paper.mu_cv == pytest.approx(1.40, rel=1e-6)
    assert a.split_stage == truth["band_stage"] and c.peak_stage == truth["peak_stage"]
    stages = truth["stages"]
    # homogeneous plastic beta (the total increments show about -0.45); stage 3's plastic
    # increment is a fifth of its strain increment (plastic eps_s 3e-4, the DIC noise per
    # element about as large), so its beta is known only to a few hundredths
    assert a.beta_all[4] == pytest.approx(stages[4]["homogeneous_beta"], abs=0.02)
    assert a.beta_all[3] == pytest.approx(stages[3]["homogeneous_beta"], abs=0.06)
    for k in (3, 4):
        assert a.beta_total["global"][k] < -0.4
    # the outside flows up to the peak and then keeps its peak friction
    assert list(np.flatnonzero(a.outside_flowing)) == [3, 4, 5, 6]
    # (the load curve holds q to 0.1 Pa)
    assert a.beta_outside[7] + c.mu_cv == pytest.approx(stages[6]["outside_mu"], rel=1e-6)
    for k in (6, 7):
        assert a.beta_band[k] == pytest.approx(stages[k]["band_beta"], abs=0.03)


@pytest.mark.parametrize("stage", [1, 2, 3, 4])
def test_the_elastic_stages_do_not_move_with_one_load_record(family_b, tmp_path, stage):
    """2 % more or less q at any one scan leaves the decision where it was."""
    root, truth, a = family_b
    text = (root / "load_curve.csv").read_text().splitlines()
    for factor in (0.98, 1.02):
        lines = list(text)
        for i, line in enumerate(lines):
            cells = line.split(",")
            if cells[0].strip() == str(stage):
                cells[2] = f"{float(cells[2]) * factor:.6f}"
                lines[i] = ",".join(cells)
        path = tmp_path / f"load_{factor}.csv"
        path.write_text("\n".join(lines) + "\n")
        c = calibrate(read_curve(path), a.stages, confining=truth["confining"],
                      global_strain=a.histories["global"].strain)
        assert c.last_elastic_stage == truth["last_elastic_stage"]


def test_implausible_outcomes_are_warned(family_a, caplog):
    root, truth, a = family_a
    low = analyse_dataset(open_dataset(root), elastic_stages=1)
    assert any("implausible mu_cv" in w for w in low.warnings)
    assert low.summary()["warnings"] == low.warnings
    caplog.clear()
    analyse_dataset(open_dataset(root), mu_cv=0.57)
    assert any("CALIBRATION WARNING" in r.getMessage() and "implausible" in r.getMessage()
               for r in caplog.records)


def test_load_curve_only_rule(family_a):
    """Without DIC strains the plastic fraction of the load curve decides."""
    root, truth, a = family_a
    c = calibrate(a.curve, a.stages, confining=100e3)
    assert c.elastic_rule.startswith("plastic fraction")
    assert c.last_elastic_stage == 2
    assert c.plastic_fraction[2] > 0.5 > max(c.plastic_fraction[:2])
