"""PIV histories: μ and β from known histories, smoothing, elastic calibration, files, the CLI."""

import csv

import numpy as np
import pytest

from granular_ms import tensors
from granular_ms.cli import main
from granular_ms.micro.snapshot import save_snapshot, save_snapshots
from granular_ms.pivs import (
    CSV_COLUMNS,
    ElasticConstants,
    PivError,
    PivHistory,
    elastic_constants,
    load_histories,
    read_csv,
    save_histories,
    write_csv,
)

from synthetic_snapshots import affine_snapshot, cubic_lattice, random_packing

#: Unit deviatoric strain direction of a triaxial compression (ε_s = 1, z axial).
D_STRAIN = np.diag([0.5, 0.5, -1.0])
#: Unit deviatoric stress direction of a triaxial compression (q = 1).
D_STRESS = np.diag([1.0, 1.0, -2.0]) / 3.0


def strain_path(gamma, eps_v):
    """Strain tensors with ε_s = γ along a fixed direction and the given ε_v."""
    return gamma[:, None, None] * D_STRAIN + (eps_v / 3.0)[:, None, None] * np.eye(3)


def test_unit_directions():
    assert tensors.deviatoric_strain(D_STRAIN) == pytest.approx(1.0)
    assert tensors.deviator_stress(D_STRESS) == pytest.approx(1.0)
    assert tensors.volumetric_strain(D_STRAIN) == 0.0


def test_beta_of_a_linear_dilatancy_is_its_slope():
    gamma = np.linspace(0, 0.1, 11)
    eps_v = -0.002 + 0.3 * gamma  # ε_v(γ) with slope 0.3 (and an offset: not at the origin)
    h = PivHistory.from_tensors("r", np.arange(11), strain_path(gamma, eps_v))
    np.testing.assert_allclose(h.gamma, gamma, atol=1e-15)
    np.testing.assert_allclose(h.eps_v, eps_v, atol=1e-15)
    assert np.isnan(h.beta[0])
    np.testing.assert_allclose(h.beta[1:], 0.3, rtol=1e-12)
    assert not h.has_stress and np.all(np.isnan(h.mu))


def test_beta_of_a_quadratic_dilatancy_is_the_chord_slope():
    gamma = np.cumsum(np.r_[0, np.random.default_rng(0).uniform(0.002, 0.01, 20)])
    a, b = -0.4, 12.0
    h = PivHistory.from_tensors("r", np.arange(21), strain_path(gamma, a * gamma + b * gamma**2))
    np.testing.assert_allclose(h.beta[1:], a + b * (gamma[1:] + gamma[:-1]), rtol=1e-10)


def test_mu_from_stress_and_from_stress_dilatancy():
    s = 6
    p = -np.linspace(100e3, 150e3, s)
    q = np.linspace(0, 120e3, s)
    stress = p[:, None, None] * np.eye(3) + q[:, None, None] * D_STRESS
    gamma = np.linspace(0, 0.05, s)
    h = PivHistory.from_tensors("r", np.arange(s) * 10, strain_path(gamma, 0.1 * gamma), stress)
    np.testing.assert_allclose(h.p, p, rtol=1e-14)
    np.testing.assert_allclose(h.q, q, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(h.mu, -q / p, rtol=1e-12, atol=1e-14)
    assert h.meta["mu_source"] == "stress"
    sd = h.stress_dilatancy(0.6)
    np.testing.assert_allclose(sd.mu[1:], 0.1 + 0.6, rtol=1e-12)
    assert np.isnan(sd.mu[0]) and sd.meta == {**h.meta, "mu_source": "stress-dilatancy",
                                              "mu_cv": 0.6}
    np.testing.assert_allclose(h.mu, -q / p, rtol=1e-12, atol=1e-14)  # the original is kept


def test_increment_invariants_are_not_differences_of_invariants():
    # Shear one way, then back: ε_s of the total strain returns to 0, γ keeps growing.
    g = np.array([0.0, 0.01, 0.02, 0.01, 0.0])
    h = PivHistory.from_tensors("r", np.arange(5), strain_path(g, np.zeros(5)))
    np.testing.assert_allclose(h.eps_s, g, atol=1e-15)
    np.testing.assert_allclose(h.gamma, [0, 0.01, 0.02, 0.03, 0.04], atol=1e-15)
    np.testing.assert_allclose(h.beta[1:], 0.0, atol=1e-12)


def test_zero_deviatoric_increment_leaves_beta_undefined():
    g = np.array([0.0, 0.0, 0.01])
    h = PivHistory.from_tensors("r", np.arange(3), strain_path(g, np.array([0, -0.001, 0.0])))
    assert np.isnan(h.beta[1]) and h.beta[2] == pytest.approx(0.1)


def test_smoothing_is_exact_for_linear_data_and_reduces_noise():
    rng = np.random.default_rng(1)
    gamma = np.linspace(0, 0.2, 81)
    exact = 0.25
    noisy = exact * gamma + rng.normal(scale=2e-4, size=gamma.size)
    h = PivHistory.from_tensors("r", np.arange(81), strain_path(gamma, exact * gamma))
    np.testing.assert_allclose(h.smoothed(7).beta[1:], exact, rtol=1e-10)
    hn = PivHistory.from_tensors("r", np.arange(81), strain_path(gamma, noisy))
    sm = hn.smoothed(9)
    err_raw = np.nanstd(hn.beta - exact)
    err_sm = np.nanstd(sm.beta[5:-5] - exact)
    assert err_sm < err_raw / 4
    assert sm.meta["smoothing"]["window"] == 9 and hn.meta["smoothing"] is None
    assert sm.beta[1] == hn.beta[1]  # the window shrinks to the raw value at the ends
    np.testing.assert_array_equal(sm.smoothed(1).beta, hn.beta)  # always from raw data
    with pytest.raises(PivError, match="positive odd number, found 4"):
        hn.smoothed(4)


def test_mu_smoothing_and_lookup():
    s = 11
    gamma = np.linspace(0, 0.1, s)
    p = np.full(s, -1e5)
    q = 1e5 * np.r_[0, 0.3, 0.5, 0.2, 0.6, 0.4, 0.5, 0.5, 0.5, 0.5, 0.5]
    stress = p[:, None, None] * np.eye(3) + q[:, None, None] * D_STRESS
    h = PivHistory.from_tensors("r", np.arange(s), strain_path(gamma, -0.2 * gamma), stress)
    sm = h.smoothed(3, mu=True)
    np.testing.assert_allclose(sm.mu[2], np.mean(q[1:4] / 1e5), rtol=1e-12)
    assert sm.mu[0] == pytest.approx(h.mu[0], abs=1e-15)
    # Look-ups: μ linear in γ, β piecewise constant on increments.
    assert h.mu_at(0.015) == pytest.approx(0.5 * (h.mu[1] + h.mu[2]))
    assert h.mu_at(1.0) == pytest.approx(h.mu[-1])
    np.testing.assert_allclose(h.beta_at(np.array([0.0, 0.005, 0.05, 3.0])), -0.2, rtol=1e-12)


def test_bad_histories():
    with pytest.raises(PivError, match="stages must increase, found 3 then 3"):
        PivHistory.from_tensors("cell_2", [1, 3, 3], np.zeros((3, 3, 3)))
    eps = np.zeros((3, 6))
    eps[1, 0] = np.nan
    with pytest.raises(PivError, match="PIV history cell_2: strain is not finite at stage 8"):
        PivHistory.from_tensors("cell_2", [4, 8, 9], eps)
    with pytest.raises(PivError, match=r"stress must have shape \(3, 3, 3\) or \(3, 6\)"):
        PivHistory.from_tensors("x", [0, 1, 2], np.zeros((3, 6)), np.zeros((2, 6)))


def elastic_history(K=50e6, G=30e6, yield_q=80e3, s=20, shear0=0.0):
    """Linear elastic triaxial compression, then a much softer branch beyond ``yield_q``.

    The initial state is isotropic plus a shear stress ``shear0`` (yz), as a finite sample in
    frictionless walls may carry.
    """
    eps_axial = np.linspace(0, -4e-3, s)
    sigma_r = -100e3
    # Constant lateral stress: Δσ_r = 0 gives the lateral strain from the axial one.
    lam = K - 2 * G / 3
    eps_r = -lam * eps_axial / (2 * (lam + G))
    eps = np.zeros((s, 3, 3))
    eps[:, 0, 0] = eps[:, 1, 1] = eps_r
    eps[:, 2, 2] = eps_axial
    tr = np.trace(eps, axis1=1, axis2=2)
    dev = eps - tr[:, None, None] / 3 * np.eye(3)
    stress = sigma_r * np.eye(3) + K * tr[:, None, None] * np.eye(3) + 2 * G * dev
    stress[:, 1, 2] += shear0
    stress[:, 2, 1] += shear0
    q = tensors.deviator_stress(stress)
    beyond = np.flatnonzero(q > yield_q)  # beyond yield: a tenth of the elastic stiffness
    k0 = beyond[0] - 1
    stress[beyond] = stress[k0] + 0.1 * (stress[beyond] - stress[k0])
    return PivHistory.from_tensors("global", np.arange(s), eps, stress), q


def test_elastic_calibration_recovers_k_and_g():
    h, _ = elastic_history()
    c = elastic_constants(h, q_max=80e3)
    assert c.bulk == pytest.approx(50e6, rel=1e-10)
    assert c.shear == pytest.approx(30e6, rel=1e-10)
    assert c.young == pytest.approx(9 * 50e6 * 30e6 / (150e6 + 30e6))
    assert c.stages_used < h.num_stages
    with pytest.raises(PivError, match="need at least 2 for the elastic fit"):
        elastic_constants(h, q_max=1.0)
    no_stress = PivHistory.from_tensors("g", h.stage, h.strain)
    with pytest.raises(PivError, match="no stress"):
        elastic_constants(no_stress, 1e5)
    assert c.method == "tensor"


def test_elastic_calibration_with_initial_shear_and_from_csv(tmp_path):
    h, _ = elastic_history(shear0=15e3)
    c = elastic_constants(h, q_max=65e3)  # below the softer branch, whose q starts at ~69 kPa
    assert c.stages_used == 4
    assert (c.bulk, c.shear) == (pytest.approx(50e6, rel=1e-10), pytest.approx(30e6, rel=1e-10))
    iso, _ = elastic_history()
    c_csv = elastic_constants(read_csv(write_csv(tmp_path / "g.csv", iso)), q_max=80e3)
    assert c_csv.method == "invariants"
    assert (c_csv.bulk, c_csv.shear) == (pytest.approx(50e6, rel=1e-10),
                                         pytest.approx(30e6, rel=1e-10))
    e = ElasticConstants.from_shear(10e6, 0.3)
    assert e.poisson == pytest.approx(0.3) and e.shear == 10e6


def sample_histories():
    gamma = np.linspace(0, 0.05, 6)
    stress = -1e5 * np.eye(3) + (np.linspace(0, 5e4, 6))[:, None, None] * D_STRESS
    a = PivHistory.from_tensors("global", np.arange(6), strain_path(gamma, 0.1 * gamma), stress,
                                time=np.linspace(0, 1, 6), meta={"name": "the whole sample"})
    b = PivHistory.from_tensors("cell_0", np.arange(6), strain_path(gamma, -gamma), stress,
                                mu_cv=0.55).smoothed(3)
    return {"global": a, "cell_0": b}


def test_npz_round_trip(tmp_path):
    hs = sample_histories()
    back = load_histories(save_histories(tmp_path / "p.npz", hs))
    assert list(back) == ["global", "cell_0"]
    for key, h in hs.items():
        for name in ("stage", "time", "strain", "stress", "gamma", "eps_v", "eps_s", "p", "q",
                     "mu", "beta"):
            np.testing.assert_array_equal(getattr(back[key], name), getattr(h, name))
        assert back[key].meta == h.meta and back[key].region == key


def test_csv_round_trip_and_header(tmp_path):
    h = sample_histories()["cell_0"]
    path = write_csv(tmp_path / "cell_0.csv", h)
    text = path.read_text()
    assert "tension positive" in text and "in Pa" in text and "Eq. 2.16" in text
    assert '"window": 3' in text
    back = read_csv(path)
    for name in ("stage", "gamma", "eps_v", "eps_s", "p", "q", "mu", "beta"):
        np.testing.assert_array_equal(getattr(back, name), getattr(h, name))
    np.testing.assert_array_equal(back.stress, h.stress)
    assert back.region == "cell_0" and back.meta == h.meta and np.all(np.isnan(back.strain))


def test_csv_errors_name_the_line(tmp_path):
    path = write_csv(tmp_path / "g.csv", sample_histories()["global"])
    lines = path.read_text().splitlines()
    lines[-2] = lines[-2] + ",1"
    path.write_text("\n".join(lines))
    with pytest.raises(PivError, match=rf"PIV csv {path} line {len(lines) - 1}: expected 14"):
        read_csv(path)
    path.write_text("a,b\n1,2\n")
    with pytest.raises(PivError, match="line 1: expected '# granular-ms-pivs csv"):
        read_csv(path)


# -- the command line -----------------------------------------------------------------------
def triaxial_lattice(directory, stages=6, shape=(4, 4, 6)):
    """Snapshots of a lattice under a triaxial-like path with known μ and β (written to disk)."""
    snaps, known = [], []
    for k in range(stages):
        ez, er = -0.002 * k, 0.0015 * k
        sz, sr = -1e5 - 2e4 * k, -1e5
        snaps.append(cubic_lattice(shape, 1e-3, stress=(sr, sr, sz), stretch=(er, er, ez),
                                   stage=k))
        p, q = (sz + 2 * sr) / 3, abs(sz - sr)
        known.append((k, -q / p, (ez + 2 * er) / (2 / 3 * abs(ez - er)) if k else np.nan))
    save_snapshots(directory, snaps)
    return np.array(known)


def read_rows(path):
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]
    return list(csv.reader(lines))


@pytest.mark.parametrize("cells, count", [("octants", 8), ("grid:2,2,3", 12)])
def test_cli_writes_the_files_with_the_known_answers(tmp_path, cells, count, capsys):
    known = triaxial_lattice(tmp_path / "snaps")
    out = tmp_path / "out"
    assert main(["pivs", str(tmp_path / "snaps"), "--cells", cells, "--out", str(out)]) == 0
    names = {"pivs.npz", "pivs.png", "global.csv"} | {f"cell_{k}.csv" for k in range(count)}
    assert {p.name for p in out.iterdir()} == names
    assert (out / "pivs.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for name in ["global.csv"] + [f"cell_{k}.csv" for k in range(count)]:
        rows = read_rows(out / name)
        assert tuple(rows[0]) == CSV_COLUMNS
        assert rows[1][0] == "0" and rows[1][CSV_COLUMNS.index("beta")] == "nan"
        data = np.array([[float(v) if v else np.nan for v in r] for r in rows[1:]])
        np.testing.assert_array_equal(data[:, 0], known[:, 0])
        np.testing.assert_allclose(data[:, 6], known[:, 1], rtol=1e-10, atol=1e-12)  # mu
        np.testing.assert_allclose(data[1:, 7], known[1:, 2], rtol=1e-10)  # beta
        np.testing.assert_allclose(data[:, 10], -1e5 - 2e4 * known[:, 0], rtol=1e-12)  # s_zz
    hs = load_histories(out / "pivs.npz")
    assert list(hs) == ["global"] + [f"cell_{k}" for k in range(count)]
    assert hs["cell_0"].meta["particles"] == 96 // count
    assert "wrote" in capsys.readouterr().out


def test_cli_options_smoothing_reference_mu_cv_and_elastic(tmp_path):
    triaxial_lattice(tmp_path / "snaps", stages=7)
    out = tmp_path / "out"
    assert main(["pivs", str(tmp_path / "snaps"), "--out", str(out), "--reference", "2",
                 "--smooth", "3", "--mu-cv", "0.5", "--elastic-below", "1e9", "--no-plot"]) == 0
    h = read_csv(out / "global.csv")
    assert h.stage.tolist() == [2, 3, 4, 5, 6]
    # Strains are measured on the configuration of stage 2 (stretched by diag(1 + e_2)).
    dz, dr = -0.002 / (1 - 0.004), 0.0015 / (1 + 0.003)
    np.testing.assert_allclose(h.mu[1:], 0.5 + (dz + 2 * dr) / (2 / 3 * (dr - dz)), rtol=1e-9)
    assert h.meta["smoothing"]["window"] == 3 and h.meta["reference_stage"] == 2
    assert (out / "elastic.json").exists() and not (out / "pivs.png").exists()


def test_cli_kinematic_data_needs_mu_cv(tmp_path, capsys):
    ref = random_packing(200, seed=2)
    snaps = [affine_snapshot(ref, np.diag([0.01, 0.01, -0.03]) * k, k) for k in range(4)]
    save_snapshots(tmp_path / "s", snaps)
    assert main(["pivs", str(tmp_path / "s"), "--out", str(tmp_path / "o")]) == 2
    assert "give --mu-cv" in capsys.readouterr().err and not (tmp_path / "o").exists()
    assert main(["pivs", str(tmp_path / "s"), "--out", str(tmp_path / "o"), "--mu-cv", "0.6",
                 "--cells", "grid:2,2,2"]) == 0
    h = read_csv(tmp_path / "o" / "cell_3.csv")
    beta = -0.01 / (2 / 3 * 0.04)
    np.testing.assert_allclose(h.beta[1:], beta, rtol=1e-10)
    np.testing.assert_allclose(h.mu[1:], beta + 0.6, rtol=1e-10)
    assert np.all(np.isnan(h.p))


@pytest.mark.parametrize("args, message", [
    (["--cells", "grid:2,2"], "cells spec 'grid:2,2'"),
    (["--reference", "9"], "reference stage 9 is not among the snapshots (stages 0, 1, 2, 3)"),
    (["--cells", "grid:1,1,6"], "cell 0 (grid 0,0,0)"),
])
def test_cli_bad_inputs_name_the_problem_and_write_nothing(tmp_path, capsys, args, message):
    triaxial_lattice(tmp_path / "snaps", stages=4)
    out = tmp_path / "out"
    assert main(["pivs", str(tmp_path / "snaps"), "--out", str(out), *args]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_cli_nan_in_a_snapshot_names_the_file(tmp_path, capsys):
    triaxial_lattice(tmp_path / "snaps", stages=3)
    bad = cubic_lattice((4, 4, 6), 1e-3, stage=3)
    bad.positions[16, 0] = np.nan
    path = save_snapshot(tmp_path / "snaps" / "snapshot_0003.npz", bad, validate=False)
    assert main(["pivs", str(tmp_path / "snaps"), "--out", str(tmp_path / "o")]) == 2
    assert f"snapshot {path}: positions contain NaN at particle id 17" in capsys.readouterr().err


def test_cli_missing_particle_at_a_later_stage(tmp_path, capsys):
    snaps = [cubic_lattice((4, 4, 4), 1e-3, stress=(-1, -1, -1), stage=k) for k in range(2)]
    keep = snaps[1].ids != 5
    s = snaps[1]
    wall_or_known = np.isin(s.contact_ids[:, 0], s.ids[keep]) & (
        s.contact_is_wall | np.isin(s.contact_ids[:, 1], s.ids[keep]))
    for name in ("ids", "positions", "radii", "displacements"):
        setattr(s, name, getattr(s, name)[keep])
    for name in ("contact_ids", "contact_is_wall", "contact_forces", "contact_points",
                 "branch_vectors"):
        setattr(s, name, getattr(s, name)[wall_or_known])
    save_snapshots(tmp_path / "s", snaps)
    assert main(["pivs", str(tmp_path / "s"), "--out", str(tmp_path / "o")]) == 2
    assert "snapshot_0001.npz: cell member id 5 is not among the particle ids" in capsys.readouterr().err


def test_cli_another_source_is_one_entry_in_sources(tmp_path, monkeypatch):
    from granular_ms.commands import pivs as command

    def add_arguments(parser):
        parser.add_argument("--stages", type=int, default=3)

    def load(args):
        return [cubic_lattice((4, 4, 4), 1e-3, stress=(-1e5, -1e5, -1.2e5 - 1e4 * k),
                              stretch=(0, 0, -1e-3 * k), stage=k) for k in range(args.stages)]

    monkeypatch.setitem(command.SOURCES, "lattice", command.Source(load, add_arguments, "test"))
    out = tmp_path / "o"
    assert main(["pivs", "--from", "lattice", "--stages", "4", "--out", str(out),
                 "--no-plot"]) == 0
    assert read_csv(out / "global.csv").stage.tolist() == [0, 1, 2, 3]
    assert main(["pivs", "x", "--from", "lattice", "--out", str(tmp_path / "p")]) == 2
