"""Family B of manufactured DIC experiments (tests/dic_family_b.py): its mechanics checked on
their own, its files read by the project's readers, and what the DIC analysis and the load-curve
calibration find on it against the known answers (docs/dic-family-b.md)."""

import json
import math
import re

import numpy as np
import pytest

import dic_family_b as fam
from granular_ms.dic.analysis import analyse_dataset, read_fields
from granular_ms.dic.dataset import open_dataset
from granular_ms.dic.errors import DicError
from granular_ms.dic.readers import read_field
from granular_ms.dic.readers.loadcurve import read as read_load_curve

BAND_STAGES = (5, 6, 7, 8)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("family_b")
    truth = fam.write_dataset(root, seed=0)
    return root, truth


@pytest.fixture(scope="module")
def history():
    return fam.build_history()


@pytest.fixture(scope="module")
def analysis(dataset):
    """The analysis with the family's ν assumed (G from the load curve up to stage 1)."""
    root, truth = dataset
    return analyse_dataset(open_dataset(root), poisson=truth["poisson"])


@pytest.fixture(scope="module")
def default_analysis(dataset):
    """The analysis with default options (only ν given); None if it refuses the data set."""
    root, truth = dataset
    try:
        return analyse_dataset(open_dataset(root), poisson=truth["poisson"])
    except DicError:
        return None


def _p(q):
    return -fam.CONFINING - q / 3.0


# --- the generator's own mechanics -------------------------------------------------------------
def test_elastic_stages_lie_on_the_line_and_inside_the_first_cone(history):
    young, _ = fam.elastic_moduli(fam.SHEAR_MODULUS, fam.POISSON)
    for k in (1, 2):
        assert history.kind[k] == "elastic"
        assert history.q[k] == pytest.approx(young * -history.axial_strain[k], rel=1e-12)
    first_mu = fam.MU_CV + history.beta_out[3]
    assert -history.q[2] / _p(history.q[2]) < first_mu        # stage 2 is inside the cone of step 3


def test_homogeneous_stress_is_on_the_cone_of_its_mu(history):
    for k, kind in enumerate(history.kind):
        if kind in ("homogeneous", "band+outside"):
            mu = fam.MU_CV + history.beta_out[k]
            assert history.mu_out[k] == pytest.approx(mu)
            assert history.q[k] + mu * _p(history.q[k]) == pytest.approx(0.0, abs=1e-6)
            assert history.q[k] == pytest.approx(3 * mu * fam.CONFINING / (3 - mu), rel=1e-12)


def test_band_stress_satisfies_yield_traction_and_jump_kinematics(history):
    """From the solved band state: q_b + μ_b p_b = 0 with μ_b = μ_cv + β_b, σ_b·n = σ·n, and its
    plastic increment equals the outside's in the band's plane (zero when the outside is elastic)."""
    n, s, t = fam.band_frame(fam.BAND_DIP, fam.BAND_AZIMUTH)
    for k in BAND_STAGES:
        b, q = history.band[k], history.q[k]
        dev = b.plastic - np.trace(b.plastic) / 3 * np.eye(3)
        sigma_b = b.p * np.eye(3) + b.q * (2 / 3) * dev / b.dlam
        sdev = sigma_b - np.trace(sigma_b) / 3 * np.eye(3)
        q_b = math.sqrt(1.5) * np.linalg.norm(sdev)
        assert q_b == pytest.approx(b.q, rel=1e-9)
        assert np.trace(sigma_b) / 3 == pytest.approx(b.p, rel=1e-9)
        assert b.mu == pytest.approx(fam.MU_CV + b.beta, abs=1e-12)
        assert q_b + b.mu * b.p == pytest.approx(0.0, abs=1e-6 * q)
        sigma_out = -fam.CONFINING * np.eye(3) - q * np.outer([0, 0, 1], [0, 0, 1])
        np.testing.assert_allclose(sigma_b @ n, sigma_out @ n, atol=1e-6 * q)
        for a, c in ((s, s), (t, t), (s, t)):
            assert a @ b.plastic @ c == pytest.approx(a @ history.outside_plastic[k] @ c, abs=1e-12)


def test_band_only_stages_follow_the_closed_form_limit_load(history):
    for k in (7, 8):
        b = history.band[k]
        assert not history.outside_plastic[k].any()
        assert fam.band_limit_q(b.mu, b.beta, fam.BAND_DIP, fam.CONFINING) == pytest.approx(
            history.q[k], rel=1e-9)
        # the jump: engineering shear √3 √(1 − 4β²/9) Δλ along the dip, opening β Δλ along n
        n, s, _ = fam.band_frame(fam.BAND_DIP, fam.BAND_AZIMUTH)
        assert b.jump @ s == pytest.approx(math.sqrt(3 * (1 - 4 * b.beta ** 2 / 9)) * b.dlam, rel=1e-9)
        assert b.jump @ n == pytest.approx(b.beta * b.dlam, rel=1e-9, abs=1e-15)


def test_band_is_the_mechanism(history):
    """The band flows at the load the outside carries while both harden (5, 6) and below the
    outside's homogeneous q after the peak (7, 8), where the outside, its μ frozen at the peak
    value, unloads elastically. A band of the same μ as the outside would be stronger."""
    mu_frozen = history.mu_out[6]
    q_hom = fam.q_homogeneous(mu_frozen, fam.CONFINING)
    for k in (5, 6):
        assert history.q[k] == pytest.approx(fam.q_homogeneous(history.mu_out[k], fam.CONFINING))
    for k in (7, 8):
        assert history.q[k] < q_hom
        assert -history.q[k] / _p(history.q[k]) < mu_frozen
        assert history.band[k].mu < mu_frozen
    # the reason the outside must be stronger: a band at μ_cv, β = 0 needs q well above q_hom(μ_cv)
    assert fam.band_limit_q(fam.MU_CV, 0.0, fam.BAND_DIP, fam.CONFINING) > 1.25 * fam.q_homogeneous(
        fam.MU_CV, fam.CONFINING)


def test_plastic_increments_follow_the_flow_rule(history):
    young, bulk = fam.elastic_moduli(fam.SHEAR_MODULUS, fam.POISSON)
    for k in range(1, len(history.q)):
        plastic = history.outside_plastic[k]
        elastic = fam.elastic_strain(history.q[k] - history.q[k - 1], fam.SHEAR_MODULUS, bulk)
        np.testing.assert_allclose(history.outside[k] - elastic, plastic, atol=1e-15)
        assert elastic[2, 2] == pytest.approx(-(history.q[k] - history.q[k - 1]) / young)
        if history.beta_out[k] is not None:
            ev, es = fam.invariants(plastic)
            assert ev == pytest.approx(history.beta_out[k] * es, abs=1e-15)
            dev = plastic - ev / 3 * np.eye(3)                 # along 3s/(2q) = diag(½, ½, −1)
            np.testing.assert_allclose(dev / es, np.diag([0.5, 0.5, -1.0]), atol=1e-12)
        else:
            assert not plastic.any()
        if history.band[k] is not None:
            b = history.band[k]
            ev, es = fam.invariants(b.plastic)
            assert es == pytest.approx(b.dlam) and ev == pytest.approx(b.beta * es, abs=1e-15)


def test_band_orientation_is_as_declared(dataset, history):
    _, truth = dataset
    n = np.array(truth["band"]["normal"])
    assert np.linalg.norm(n) == pytest.approx(1.0)
    assert math.degrees(math.acos(n[2])) == pytest.approx(62.0)                  # dip
    assert math.degrees(math.atan2(n[1], n[0])) == pytest.approx(30.0)          # azimuth
    assert np.all(np.abs(n) > 0.4)                                               # x, y and z parts
    # the displacement jumps by t·j across the slab, along the declared normal
    c = np.array(truth["stages"][7]["band_point"])
    b = history.band[7]
    no_strain = np.zeros((3, 3))                         # the band's jump alone
    u, _ = fam.displacement(np.array([c - 0.6 * fam.BAND_THICKNESS * n, c + 0.6 * fam.BAND_THICKNESS * n]),
                            no_strain, b, c, c)
    np.testing.assert_allclose(u[1] - u[0], fam.BAND_THICKNESS * b.jump, rtol=1e-12)
    u, _ = fam.displacement(np.array([c - 2 * fam.BAND_THICKNESS * fam.band_frame(62, 30)[2], c]),
                            no_strain, b, c, c)
    np.testing.assert_allclose(u[0], u[1], atol=1e-15)                           # along the strike


def test_load_curve_is_smooth_contractive_first_and_peaks_after_the_band(history, dataset):
    _, truth = dataset
    young, _ = fam.elastic_moduli(fam.SHEAR_MODULUS, fam.POISSON)
    q, ea = np.array(history.q), np.array(history.axial_strain)
    peak = truth["peak_stage"]
    assert peak == truth["band_stage"] + 1 == 6
    below = (young * -ea[1:peak + 1] - q[1:peak + 1]) / (young * -ea[1:peak + 1])
    assert np.all(np.diff(below) >= 0) and 0.03 < below.max() < 0.15
    assert np.any((below > 0.03) & (below < 0.05))                               # ~4 % before the peak
    secant = np.diff(q[:peak + 1]) / -np.diff(ea[:peak + 1])
    assert np.all(np.diff(secant) <= 1e-6 * young) and np.all(secant[1:] / secant[:-1] > 0.8)
    assert np.all(np.diff(q[peak:]) < 0)
    betas = [truth["stages"][k]["homogeneous_beta"] for k in (3, 4, 5, 6)]
    assert betas[0] < 0 and np.all(np.diff(betas) > 0)


# --- the files ------------------------------------------------------------------------------------
def test_stage_files_have_spam_ldic_layout(dataset):
    root, _ = dataset
    number = re.compile(r"^(-?\d+\.\d{7}|nan|inf)$")
    text = (root / "stage_7.tsv").read_text().splitlines()
    assert text[0].split("\t") == list(fam.LDIC_COLUMNS) and not text[0].startswith("#")
    rows = [line.split("\t") for line in text[1:]]
    assert all(len(r) == len(fam.LDIC_COLUMNS) and all(number.match(v) for v in r) for r in rows)
    table = np.array([[float(v) for v in r] for r in rows])
    np.testing.assert_array_equal(table[:, 0], np.arange(len(rows)))
    z, y, x = table[:, 1], table[:, 2], table[:, 3]
    order = np.lexsort((x, y, z))                                                 # Z slowest, X fastest
    np.testing.assert_array_equal(order, np.arange(len(rows)))
    status = table[:, 18]
    assert {2.0, 1.0, -5.0, -7.0, -1.0} <= set(status.tolist())
    missing = np.isnan(table[:, 7])
    np.testing.assert_array_equal(missing, np.isin(status, (-5.0, -7.0)))
    assert np.all(np.isinf(table[missing, 16])) and np.all(np.isinf(table[missing, 19]))
    assert np.all(np.isfinite(table[~missing, 16]))


def test_readers_see_the_good_nodes_and_the_description(dataset):
    root, truth = dataset
    ds = open_dataset(root)
    assert ds.kind == "incremental" and ds.num_stages == 8
    assert ds.voxel_size == fam.VOXEL_SIZE and ds.confining == fam.CONFINING
    for k, path in enumerate(ds.files, start=1):
        field = read_field(path, voxel_size=ds.voxel_size)
        assert field.format == "spam-ldic"
        assert int(field.good.sum()) == truth["stages"][k]["good_nodes"]
    nodes = read_fields(ds)[0].num_nodes
    assert 3000 < nodes < 6000
    curve = read_load_curve(ds.load_curve)
    np.testing.assert_array_equal(curve.stage, np.arange(9))                     # scans only
    np.testing.assert_allclose(curve.q, [s["q"] for s in truth["stages"]], rtol=1e-6)


# --- what the DIC analysis finds ------------------------------------------------------------------
@pytest.mark.parametrize("stage", [1, 4])
def test_analysis_recovers_the_homogeneous_increment(analysis, dataset, stage):
    """Node noise 0.015 voxel over a 60-voxel element gives ~2.5e-4 of strain noise per element;
    the mean over ~600 elements is good to ~1e-5, so 1e-4 is a strict tolerance."""
    _, truth = dataset
    st = truth["stages"][stage]
    assert np.mean(analysis.eps_v[stage - 1]) == pytest.approx(st["outside_eps_v"], abs=1e-4)
    assert np.mean(analysis.eps_s[stage - 1]) == pytest.approx(st["outside_eps_s"], abs=1e-4)


def test_analysis_finds_the_shear_modulus(analysis, dataset):
    _, truth = dataset
    assert analysis.calibration.shear_modulus == pytest.approx(truth["shear_modulus"], rel=0.02)


def _slab_distances(analysis, truth):
    """Signed distances ``(4, E)`` of the element centres to the band's mid-plane at each band
    stage, and the half extent of an element along the normal, m."""
    n = np.array(truth["band"]["normal"])
    reach = 0.5 * float(np.abs(n) @ analysis.grid.spacing)
    dist = np.array([(analysis.centres - truth["stages"][k]["band_point"]) @ n for k in BAND_STAGES])
    return dist, reach


def _plane_normal(points):
    centred = points - points.mean(axis=0)
    return np.linalg.eigh(centred.T @ centred)[1][:, 0]


def test_analysis_band_covers_the_slab(analysis, dataset):
    """Elements whose every Gauss point lies in the slab at all band stages are band elements,
    and band elements lie in the slab widened by the element's own extent. The plane through the
    band elements is as close to the declared one as the plane through the elements whose centres
    lie in the slab (3 mm bricks staircase a 7.5 mm slab; that alone tilts the fit by ~4.6°)."""
    _, truth = dataset
    n = np.array(truth["band"]["normal"])
    half = 0.5 * truth["band"]["thickness"]
    dist, reach = _slab_distances(analysis, truth)
    inside = np.all(np.abs(dist) < half - reach, axis=0)
    near = np.all(np.abs(dist) < half + reach, axis=0)
    band = analysis.in_band
    assert inside.sum() >= 20
    assert band[inside].mean() >= 0.95
    assert near[band].mean() >= 0.95

    def tilt(mask):
        return math.degrees(math.acos(min(1.0, abs(_plane_normal(analysis.centres[mask]) @ n))))

    assert tilt(inside) < 1.0
    assert tilt(band) < tilt(np.all(np.abs(dist) < half, axis=0)) + 2.0


def test_band_shows_one_stage_before_the_peak(analysis, dataset):
    """Inside the slab the measured increments are the imposed ones at every stage: the same as
    outside up to stage 4, 1.5 times the outside's Δε_s at stage 5 when the band forms."""
    _, truth = dataset
    dist, reach = _slab_distances(analysis, truth)
    inside = np.all(np.abs(dist) < 0.5 * truth["band"]["thickness"] - reach, axis=0)
    # element noise from a homogeneous stage; four standard errors of the median of the slab
    tol = 4 * 1.25 * np.std(analysis.eps_v[3]) / math.sqrt(inside.sum())
    ratio = []
    for k in range(1, 9):
        st = truth["stages"][k]
        imposed = np.array(st["outside_strain_increment"])
        if st["band_plastic_strain_increment"] is not None:
            imposed = imposed + np.array(st["band_plastic_strain_increment"]) - np.array(
                st["outside_plastic_strain_increment"])
        ev, es = fam.invariants(imposed)
        assert np.median(analysis.eps_s[k - 1][inside]) == pytest.approx(es, abs=tol)
        assert np.median(analysis.eps_v[k - 1][inside]) == pytest.approx(ev, abs=tol)
        ratio.append(es / st["outside_eps_s"])
    assert max(ratio[:4]) == pytest.approx(1.0) and ratio[4] > 1.4
    assert analysis.calibration.peak_stage == truth["peak_stage"] == truth["band_stage"] + 1


# --- what the load-curve calibration should find (the rules the analysis applies) ---------------
def test_default_calibration_finds_the_shear_modulus(default_analysis, dataset):
    _, truth = dataset
    assert default_analysis is not None
    assert default_analysis.calibration.shear_modulus == pytest.approx(truth["shear_modulus"], rel=0.03)


def test_calibration_finds_the_elastic_stages(default_analysis, dataset):
    _, truth = dataset
    assert default_analysis is not None
    assert default_analysis.calibration.last_elastic_stage == truth["last_elastic_stage"] == 2


def test_calibration_finds_mu_cv(default_analysis, dataset):
    _, truth = dataset
    assert default_analysis is not None
    assert default_analysis.mu_cv == pytest.approx(truth["mu_cv"], abs=0.05)


def test_beta_outside_is_plastic_not_an_elastic_artefact(analysis, dataset):
    """Stage 3 is left out: its plastic Δε_v is 1e-5, below what the noise resolves."""
    _, truth = dataset
    for k in (4, 5, 6):
        assert analysis.beta_outside[k] == pytest.approx(truth["stages"][k]["homogeneous_beta"], abs=0.05)
    for k in (7, 8):
        assert analysis.beta_outside[k] == pytest.approx(truth["stages"][6]["homogeneous_beta"], abs=0.05)
        assert analysis.beta_outside[k] + analysis.mu_cv >= truth["mu_cv"]


def test_beta_outside_is_measured_away_from_the_band_edge(analysis, dataset):
    """The outside hardens while the band forms (stages 5, 6); the elements beside the band
    straddle its edge and would pull the outside's β towards the band's (0.147 and 0.219 with
    them: granular_ms.dic.band.outside_of)."""
    _, truth = dataset
    for k in (5, 6):
        assert analysis.beta_outside[k] == pytest.approx(truth["stages"][k]["homogeneous_beta"], abs=0.01)


def test_band_beta_is_plastic(analysis, dataset):
    _, truth = dataset
    for k in (7, 8):
        assert analysis.beta_band[k] == pytest.approx(truth["stages"][k]["band_beta"], abs=0.02)
    # from the band's core: within 0.006 at stages 6 and 7, where the median over all band
    # elements reads 0.058 and 0.026 against 0.038 and 0.018
    for k in (6, 7):
        assert analysis.beta_band[k] == pytest.approx(truth["stages"][k]["band_beta"], abs=0.006)


def test_truth_file_matches_the_returned_truth(dataset):
    root, truth = dataset
    on_disk = json.loads((root / "truth.json").read_text())
    assert on_disk == json.loads(json.dumps(truth))
    assert on_disk["mu_cv"] == 1.45 and on_disk["elastic_stages"] == [1, 2]


# --- the band that forms before the peak, as the model takes it (granular_ms.dic.band_hardening) ---
def _traction_ratio(truth, k):
    """|τ|/(−σ_n) that stage k's load puts on the declared band plane (triaxial stress)."""
    n = np.array(truth["band"]["normal"])
    q, confining = truth["stages"][k]["q"], truth["confining"]
    sigma = np.diag([-confining, -confining, -confining - q])
    t = sigma @ n
    s_n = t @ n
    return np.linalg.norm(t - s_n * n) / -s_n


def test_the_band_flows_in_its_mode_at_the_loads_traction(dataset):
    """The manufactured band's stress at stages 5 and 6 is a Drucker–Prager state of the band's
    μ flowing as its plastic increment (the outside's diffuse part and the slip): the traction
    ratio of that state on the plane is the load's, exactly; at stage 4 the homogeneous flow
    on the cone gives the load's ratio too."""
    from granular_ms.dic.band_hardening import flow_friction

    _, truth = dataset
    n = np.array(truth["band"]["normal"])
    st = truth["stages"]
    assert flow_friction(st[4]["outside_mu"], np.array(st[4]["outside_plastic_strain_increment"]), n) == \
        pytest.approx(_traction_ratio(truth, 4), rel=1e-9)
    for k in (5, 6):
        got = flow_friction(st[k]["band_mu"], np.array(st[k]["band_plastic_strain_increment"]), n)
        assert got == pytest.approx(_traction_ratio(truth, k), rel=1e-9)
        # as a pure slip the band's μ, β would carry more: the plane alone does not slip there
        from granular_ms.continuum.plane_slip import slip_friction

        assert slip_friction(st[k]["band_mu"], st[k]["band_beta"]) > _traction_ratio(truth, k) + 0.002


def test_the_analysis_finds_the_hardening_bands_friction(analysis, dataset):
    """From the DIC (its band's mean increments less the load's elastic part, its band β, its
    fitted plane): knots at stages 4..6 on the band's rising γ, each friction within 0.015 of the
    load's traction ratio (the analysis's band β is 0.02 off at stages 5 and 6, docs/dic-family-b.md)."""
    from granular_ms.dic.band_hardening import hardening_band
    from granular_ms.providers.dic import DicField

    _, truth = dataset
    normal = DicField.from_analysis(analysis, extend="slab").plane[1]
    h = hardening_band(analysis, normal)
    assert h is not None and list(h.stages) == [4, 5, 6]
    assert np.all(np.diff(h.gamma) > 0) and h.gamma[0] == pytest.approx(analysis.histories["band"].gamma[4])
    for k, friction in zip(h.stages, h.friction):
        assert friction == pytest.approx(_traction_ratio(truth, k), abs=0.015), k
