"""demos/experiment_multiscale.py end to end on a coarse case (tetrahedra of the diameter/2.75,
one load step per DIC stage), serially and under ``mpirun -n 2``, on both manufactured
families: the default Hostun-like set (granular_ms.dic.synthesize) and the independently
generated second family (tests/dic_family_b.py)."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

import dolfinx

from granular_ms.workflows import experiment_multiscale as em
from demo_scripts import load_demo, reduced_run

COMM = MPI.COMM_WORLD


FAMILY_B = Path(__file__).parent / "dic_family_b.py"


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    return reduced_run(tmp_path_factory, "experiment_multiscale.py", "exp_demo")


@pytest.fixture(scope="module")
def family_b_run(tmp_path_factory):
    import subprocess
    import sys

    root = Path(COMM.bcast(str(tmp_path_factory.mktemp("exp_demo_b")) if COMM.rank == 0 else None))
    if COMM.rank == 0:
        subprocess.run([sys.executable, str(FAMILY_B), str(root / "data")], check=True,
                       capture_output=True)
    COMM.Barrier()
    demo = load_demo("experiment_multiscale.py")
    return demo, root, demo.main(["--reduced", "--out", str(root / "out"), "--data", str(root / "data")])


@pytest.mark.mpi
def test_reduced_experiment_demo_writes_its_files(demo_run):
    _, out, summary = demo_run
    assert summary["ranks"] == COMM.size and summary["stages"] == 8
    if COMM.rank == 0:
        for name in ("summary.json", "experiment.csv", "comparison.csv", "band_stage_7.csv",
                     "model/curves.csv", "analysis/calibration.json", "analysis/band_beta.csv",
                     "data/truth.json", *summary["figures"].values()):
            assert (out / name).stat().st_size > 0, name
        assert sorted(summary["figures"]) == ["fig10", "fig11", "fig12", "fig13"]
        for name in summary["figures"].values():
            assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        json.loads((out / "summary.json").read_text())  # valid JSON (no NaN)
        with open(out / "model" / "curves.csv") as f:
            steps = list(csv.DictReader(f))
        with open(out / "experiment.csv") as f:
            stages = list(csv.DictReader(f))
        # one load step per DIC stage (the schedule lands on the stages' axial strains:
        # test_schedule_lands_on_the_stages); the model's eps_a is its volume-average ε_zz,
        # which on the cylinder meshed along the band's faces is not exactly the platen's
        # shortening over the height (2e-4 relative here, 3e-3 on the second family, measured)
        assert len(steps) == len(stages) == 9
        for s, e in zip(steps, stages):
            assert float(s["eps_a"]) == pytest.approx(float(e["eps_a"]), rel=1e-3, abs=1e-15)


def _pinned(demo, name, summary):
    cmp, band = summary["comparison"], summary["band"]
    got = {"relative_l2_q": cmp["relative_l2_q"], "peak_q_multiscale": cmp["peak_q_multiscale"],
           "final_q_multiscale": cmp["final_q_multiscale"], "band_overlap": band["overlap"],
           "mean_eps_s_model": band["mean_eps_s_model"]}
    # deterministic; Debian 12 and 13 (gmsh 4.8 / 4.13, numpy 1.24 / 2.2) differ by up to ~6e-4 (final q),
    # more for the L2 below
    for key, value in demo.PINNED[name].items():
        if isinstance(value, dict):  # measured apart on Debian 12 and 13
            value = value["0.9" if dolfinx.__version__.startswith("0.9") else "0.5"]
        # the overlap counts elements: one element more or less moves it by ~0.005
        # the relative L2 of q, a difference of curves, moves most: 2.7e-3 relative between
        # the two releases (0.073532 on Debian 12, 0.073337 on Debian 13)
        tol = ({"abs": 0.02} if key == "band_overlap" else
               {"rel": 5e-3} if key == "relative_l2_q" else {"rel": 2e-3})
        assert got[key] == pytest.approx(value, **tol), (name, key, got[key])


@pytest.mark.mpi
def test_reduced_demo_meets_the_figures_on_both_sets(demo_run, family_b_run):
    """The issue's figures on the reduced case (one step per stage, elements of D/2.75), with
    the defaults (the slip band on linear tetrahedra, looked up by the travel): L2 of q at
    most 5 %, final q within 5 %, band overlap at stage 7 at least 0.6 on the default set and
    0.5 on the second family, the default set's mean band ε_s within 20 %."""
    runs = {"default": demo_run[2], "family_b": family_b_run[2]}
    for name, summary in runs.items():
        cmp, band = summary["comparison"], summary["band"]
        assert summary["model"]["displacement_degree"] == 1, name
        assert cmp["relative_l2_q"] <= 0.05, name
        assert abs(cmp["final_q_relative_difference"]) <= 0.05, name
        assert band["overlap"] >= (0.6 if name == "default" else 0.5), name
    assert runs["default"]["band"]["mean_eps_s_ratio"] == pytest.approx(1.0, abs=0.2)


@pytest.fixture(scope="module")
def other_band_laws(tmp_path_factory):
    """The reduced default set with the other band laws, looked up by the model's γ."""
    demo = load_demo("experiment_multiscale.py")
    runs = {}
    for law in ("drucker-prager", "cone-slip"):
        out = Path(COMM.bcast(str(tmp_path_factory.mktemp(f"law_{law}")) if COMM.rank == 0 else None))
        runs[law] = demo.main(["--reduced", "--band-law", law, "--drive", "sample", "--out", str(out)])
    return demo, runs


@pytest.mark.mpi
def test_reduced_demo_with_the_other_band_laws(other_band_laws):
    demo, runs = other_band_laws
    assert runs["drucker-prager"]["model"]["displacement_degree"] == 2
    assert runs["cone-slip"]["model"]["displacement_degree"] == 1
    for law, summary in runs.items():
        assert summary["config"]["band_law"] == law and summary["config"]["drive"] == "sample"
        _pinned(demo, law, summary)


def test_the_displacement_degree_follows_the_band_law():
    assert em.displacement_degree(em.ExperimentConfig(band_law="slip")) == 1
    assert em.displacement_degree(em.ExperimentConfig(band_law="slip", displacement_degree=2)) == 2
    assert em.displacement_degree(em.ExperimentConfig(band_law="slip", cell="hexahedron")) is None
    assert em.displacement_degree(em.ExperimentConfig(band_law="cone-slip")) == 1
    assert em.displacement_degree(em.ExperimentConfig()) == 1
    assert em.displacement_degree(em.ExperimentConfig(band_law="drucker-prager")) is None
    with pytest.raises(ValueError, match="displacement_degree"):
        em.ExperimentConfig(displacement_degree=3)


@pytest.mark.mpi
def test_reduced_experiment_demo_numbers(demo_run):
    demo, _, summary = demo_run
    c = summary["calibration"]
    # the manufactured answer: G = 2.6 MPa with nu = 0.3, mu_cv = 1.5, peak at stage 4, band
    # from stage 5
    assert c["shear_modulus"] == pytest.approx(2.6e6, rel=3e-3)
    assert c["poisson"] == pytest.approx(0.3, abs=3e-3)
    assert c["mu_cv"] == pytest.approx(1.5, abs=5e-3) and c["peak_stage"] == 4
    assert c["last_elastic_stage"] == 2 and c["split_stage"] == 5
    cmp = summary["comparison"]
    for key in ("relative_l2_q", "relative_l2_q_axial", "peak_q_multiscale", "peak_q_experiment"):
        assert math.isfinite(cmp[key]) and cmp[key] > 0, key
    assert cmp["peak_q_experiment"] == pytest.approx(462.9e3, rel=1e-3)
    assert cmp["final_q_experiment"] == pytest.approx(379.3e3, rel=1e-3)
    assert summary["band"]["elements_measured"] > 0
    assert summary["warnings"] == [] and not any(summary["flags"].values())
    # the band forms after the peak: it softens from its formation, no hardening band
    assert summary["band_hardening"] is None
    _pinned(demo, "default", summary)


@pytest.mark.mpi
def test_reduced_experiment_demo_on_the_second_family(family_b_run):
    demo, root, summary = family_b_run
    truth = json.loads((root / "data" / "truth.json").read_text())
    c = summary["calibration"]
    assert c["shear_modulus"] == pytest.approx(truth["shear_modulus"], rel=5e-3)
    assert c["mu_cv"] == pytest.approx(truth["mu_cv"], abs=0.015)
    assert c["last_elastic_stage"] == truth["last_elastic_stage"]
    assert c["split_stage"] == truth["band_stage"] and c["peak_stage"] == truth["peak_stage"]
    # the contractive first plastic stage: -q/p at the end of the elastic stages is warned of
    assert any("contractive" in w for w in summary["warnings"])
    assert summary["comparison"]["final_q_experiment"] == pytest.approx(truth["final_q"], rel=1e-9)
    # the band forms one stage before the peak: from the stage before it to the peak its plane
    # hardens by its own γ, on rising friction and γ
    hardening = summary["band_hardening"]
    assert hardening["stages"] == list(range(truth["band_stage"] - 1, truth["peak_stage"] + 1))
    assert np.all(np.diff(hardening["gamma"]) > 0) and np.all(np.diff(hardening["friction"]) > 0)
    _pinned(demo, "family_b", summary)


def test_schedule_lands_on_the_stages():
    stages = np.array([0.0, 0.02, 0.05, 0.06])
    s = em.schedule(stages, 3)
    assert s.shape == (9,) and np.all(np.diff(s) > 0)
    assert np.array_equal(s[2::3], stages[1:])
    assert s[:3] == pytest.approx([0.02 / 3, 0.04 / 3, 0.02])


def test_loading_schedule_is_checked():
    from granular_ms.settings import Loading

    ok = Loading(100e3, 0.06, 3, schedule=(0.01, 0.03, 0.06))
    assert ok.axial_strains() == pytest.approx([0.0, 0.01, 0.03, 0.06])
    assert Loading(100e3, 0.06, 3).axial_strains() == pytest.approx([0.0, 0.02, 0.04, 0.06])
    for bad in ((0.01, 0.03), (0.03, 0.01, 0.06), (0.01, 0.03, 0.05)):
        with pytest.raises(ValueError, match="schedule"):
            Loading(100e3, 0.06, 3, schedule=bad)


def test_travel_drive_hands_the_field_the_dic_gamma_at_the_step_end():
    """Steps of half a stage: each is looked up at the DIC's γ at its end axial strain (linear
    between the stages), not at the model's own γ; the band forms with the split stage's first
    step."""
    from granular_ms.providers.base import PointQuery
    from granular_ms.providers.dic import DicField

    centres = np.array([[0.0, 0.0, 0.005], [0.0, 0.0, 0.015]])
    gamma = np.array([0.0, 0.01, 0.02, 0.04])
    field = DicField(centres, np.array([False, True]), gamma, np.array([0.0, 0.0, 0.2, 0.1]),
                     np.array([0.0, 0.0, 0.2, 0.0]), np.array([0.0, 0.0, 0.2, 0.2]), 1.2, 2)
    stage_strains = np.array([0.0, 0.002, 0.004, 0.006])
    drive = em.TravelDrive(field, np.linspace(0.0, 0.006, 7), stage_strains, gamma)
    points = centres.copy()
    for step, g, formed in ((1, 0.005, False), (3, 0.015, False), (4, 0.02, False), (5, 0.03, True)):
        q = PointQuery(points, points, np.full(2, 0.5), 0.9, step, np.array([[-1, -1, 0], [1, 1, 0.02]]))
        mu, beta = drive(q)
        assert beta == pytest.approx([field.curve("beta_outside", g), field.curve("beta_band", g)])
        assert mu == pytest.approx(beta + 1.2)
        assert field.formed is formed
    with pytest.raises(ValueError, match="predict"):
        em.TravelDrive(dataclasses.replace(field, predict=True), np.linspace(0.0, 0.006, 7), stage_strains, gamma)


def test_measured_region_drive_hands_the_field_the_region_gamma():
    from granular_ms.providers.base import PointQuery
    from granular_ms.providers.dic import DicField

    centres = np.array([[0.0, 0.0, 0.005], [0.0, 0.0, 0.015]])
    gamma = np.array([0.0, 0.01, 0.02, 0.04])
    field = DicField(centres, np.array([False, True]), gamma, np.array([0.0, 0.0, 0.2, 0.1]),
                     np.array([0.0, 0.0, 0.2, 0.0]), np.array([0.0, 0.0, 0.2, 0.2]), 1.2, 2)
    drive = em.MeasuredRegionDrive(field, centres, 0.002, MPI.COMM_SELF)
    points = np.array([[0.0, 0.0, 0.0055], [0.0, 0.0, 0.0145], [0.0, 0.0, 0.0125]])
    point_gamma = np.array([0.01, 0.03, 0.5])  # the last point lies outside the region
    q = PointQuery(points, points, point_gamma, 0.9, 3, np.array([[-1, -1, 0], [1, 1, 0.02]]))
    _, beta = drive(q)
    g = 0.02  # mean of the two points in the region, not the sample's 0.9
    assert beta == pytest.approx([field.curve("beta_outside", g), field.curve("beta_band", g),
                                  field.curve("beta_band", g)])


def test_the_band_hardening_can_be_turned_off_on_the_command_line():
    import argparse

    from granular_ms.commands.demo import add_experiment_arguments, experiment_config

    parser = argparse.ArgumentParser()
    add_experiment_arguments(parser, "out")
    assert experiment_config(parser.parse_args([])).band_hardening is True
    assert experiment_config(parser.parse_args(["--no-band-hardening"])).band_hardening is False
