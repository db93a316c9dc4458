"""Elastic probes of the consolidated DEM packing: linear, consistent with the shearing curve's
early slope, recorded in run.json, and without effect on the shearing run itself."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from granular_ms.dem.checkpoint import load_checkpoint
from granular_ms.dem.probe import ProbeError, ProbeSettings, _moduli, elastic_probe
from granular_ms.dem.triaxial import TriaxialConfig, TriaxialRun
from granular_ms.errors import ComputationError
from granular_ms.micro import load_snapshot

#: 300 spheres, sheared slowly (I = 1e-4) to 2e-4 axial strain with one history row every
#: 100 steps (about 1.2e-5 of axial strain): the start of the shearing curve, finely sampled.
SLOW = dict(n_particles=300, axial_strain=2e-4, inertial_number=1e-4, snapshot_spacing=1e-4,
            block_steps=100, seed=0)


@pytest.fixture(scope="module")
def slow_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("probe")
    summary = TriaxialRun(TriaxialConfig(**SLOW), out).run()
    return out, summary


def test_probe_is_recorded_in_run_json(slow_run):
    out, summary = slow_run
    probe = json.loads((out / "run.json").read_text())["elastic_probe"]
    assert probe == json.loads(json.dumps(summary["elastic_probe"]))
    assert [a["amplitude"] for a in probe["amplitudes"]] == [1e-4, 5e-5]
    assert probe["bulk_modulus"] > 0 and probe["shear_modulus"] > 0 and 0 < probe["poisson"] < 0.5
    k, g = probe["bulk_modulus"], probe["shear_modulus"]
    assert probe["young_modulus"] == pytest.approx(9 * k * g / (3 * k + g), rel=1e-12)
    tol = probe["settings"]["tolerance"]
    assert probe["base"]["unbalanced"] <= tol
    for amp in probe["amplitudes"]:
        iso, dev = amp["probes"]["isotropic"], amp["probes"]["deviatoric"]
        assert iso["unbalanced"] <= tol and dev["unbalanced"] <= tol
        # the imposed strain increments, read back from the walls
        np.testing.assert_allclose(iso["d_strain"], [-amp["amplitude"]] * 3, rtol=1e-6)
        np.testing.assert_allclose(dev["d_strain"], np.array([0.5, 0.5, -1.0]) * amp["amplitude"],
                                   rtol=1e-6)
        assert iso["d_p"] < 0 and dev["d_q"] > 0  # compression stiffens, tension positive
    # Love–Weber average stress of the contacts against the walls' normal stress (settled)
    assert probe["love_weber_mismatch"] < 1e-2


def test_probe_is_in_the_linear_regime(slow_run):
    probe = slow_run[1]["elastic_probe"]
    (a1, a2) = probe["amplitudes"]
    # measured: K within 0.5 %, G within 1-3 % between 1e-4 and 5e-5
    assert a2["bulk_modulus"] == pytest.approx(a1["bulk_modulus"], rel=0.05)
    assert a2["shear_modulus"] == pytest.approx(a1["shear_modulus"], rel=0.05)
    assert probe["linearity"] < 0.05


def test_probe_matches_the_early_slope_of_the_shearing_curve(slow_run):
    """The shearing (axial strain, lateral walls servo-held at σ_c) is an independent path: its
    secant E = Δσ_zz/Δε_zz and ν = −Δε_xx/Δε_zz at 1e-4 of axial strain, from the walls."""
    out, summary = slow_run
    with open(out / "history.csv") as fh:
        rows = [r for r in csv.DictReader(fh) if r["phase"] in ("reference", "shear")]
    ref = rows[0]
    row = min(rows[1:], key=lambda r: abs(float(r["axial_strain"]) - 1e-4))
    d_ezz = float(row["eps_zz"]) - float(ref["eps_zz"])
    young = (float(row["szz"]) - float(ref["szz"])) / d_ezz
    lateral = 0.5 * (float(row["eps_xx"]) + float(row["eps_yy"]))
    probe = summary["elastic_probe"]
    # measured on Debian 12: 77.95 MPa against the probe's 78.8 MPa (1 %)
    assert young == pytest.approx(probe["young_modulus"], rel=0.05)
    # the lateral walls held the stress, so the lateral strain gives ν (0.12 against 0.13)
    assert -lateral / d_ezz == pytest.approx(probe["poisson"], abs=0.05)


def test_probing_leaves_the_shearing_unchanged(tmp_path):
    cfg = dict(n_particles=120, axial_strain=0.002, inertial_number=5e-3, snapshot_spacing=0.002,
               block_steps=500, seed=3)
    with_probe = TriaxialRun(TriaxialConfig(**cfg), tmp_path / "a").run()
    without = TriaxialRun(TriaxialConfig(**cfg, probe_strain=0.0), tmp_path / "b").run()
    assert with_probe["elastic_probe"] is not None and without["elastic_probe"] is None
    a, b = (load_snapshot(tmp_path / d / "snapshot_0001.npz") for d in "ab")
    for name in ("positions", "contact_forces", "box", "wall_forces"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_moduli_of_an_isotropic_elastic_response():
    k, g = 3.0e7, 2.0e7
    rng = np.random.default_rng(1)
    d_eps = np.array([np.diag(rng.normal(size=3)) * 1e-4 for _ in range(3)])
    tr = np.trace(d_eps, axis1=1, axis2=2)
    d_sig = 2 * g * d_eps + (k - 2 * g / 3) * tr[:, None, None] * np.eye(3)
    assert _moduli(d_sig, d_eps) == pytest.approx((k, g), rel=1e-12)


def test_a_probe_that_cannot_settle_is_a_one_line_error(slow_run):
    engine, _, _ = load_checkpoint(slow_run[0] / "checkpoint.npz")
    settings = ProbeSettings(amplitudes=(1e-4,), tolerance=1e-12, max_settle_steps=10, block_steps=10)
    with pytest.raises(ProbeError, match=r"did not settle in 10 steps") as info:
        elastic_probe(engine, settings)
    assert isinstance(info.value, ComputationError) and "\n" not in str(info.value)
    with pytest.raises(ValueError, match="amplitudes"):
        ProbeSettings(amplitudes=(0.05,))
