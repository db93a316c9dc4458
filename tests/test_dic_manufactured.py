"""Validation on manufactured DIC data: the band found, its β curve, μ_cv, G, cropping.

The data sets come from ``granular_ms.dic.synthesize`` (spam TSV files, load curve, dic.json);
the analysis reads them like an experiment, and only the tests read ``truth.json``.
"""

import json

import numpy as np
import pytest

from granular_ms.dic.analysis import analyse_dataset
from granular_ms.dic.band import central_region
from granular_ms.dic.dataset import open_dataset
from granular_ms.dic.synthesize import Spec, band_mask, synthesize

BETA_TOL = 0.02


@pytest.fixture(scope="module")
def manufactured(tmp_path_factory):
    root = tmp_path_factory.mktemp("dic") / "data"
    truth = synthesize(root, Spec())
    return root, truth


@pytest.fixture(scope="module")
def analysed(manufactured):
    """One analysis per band option: the whole specimen (None) or its central region."""
    root, truth = manufactured
    return {central: analyse_dataset(open_dataset(root), central=central) for central in (None, 0.8)}


def _truth_beta(truth):
    return np.array([s["beta"] for s in truth["stages"]])


def _overlap(a, truth, central):
    true_band = band_mask(a.centres, truth) & central_region(a.centres, a.specimen, central)
    found = a.band_averaged
    recall = (found & true_band).sum() / true_band.sum()
    false = (found & ~true_band).sum() / found.sum()
    return recall, false, int(true_band.sum()), int(found.sum())


@pytest.mark.parametrize("central", [None, 0.8])
def test_band_found_and_its_beta_curve(manufactured, analysed, central):
    root, truth = manufactured
    a = analysed[central]
    recall, false, n_true, n_found = _overlap(a, truth, central)
    assert n_true > 100
    assert recall >= 0.90, f"{recall:.1%} of the {n_true} true band elements found"
    assert false <= 0.10, f"{false:.1%} of the {n_found} found elements are outside the band"
    err = np.abs(a.beta_band - _truth_beta(truth))
    assert err.max() <= BETA_TOL, f"band beta off by {err.max():.4f} at stage {int(err.argmax())}"
    # the rules: zero in the elastic stages and at critical state
    assert np.all(a.beta_band[: truth["last_elastic_stage"] + 1] == 0.0)
    assert a.beta_band[truth["critical_stage"]] == 0.0
    # the total increments of the elastic stages show the elastic ratio -(1-2ν)/((2/3)(1+ν));
    # their plastic part is noise only
    nu = truth["poisson"]
    assert a.beta_total["band"][1] == pytest.approx(-(1 - 2 * nu) / (2 / 3 * (1 + nu)), abs=0.05)
    # the band of the provider spans the whole specimen whatever region its beta is averaged on
    whole = band_mask(a.centres, truth)
    assert (a.in_band & whole).sum() / whole.sum() >= 0.90
    assert np.all(a.band_averaged <= a.in_band)


def test_outside_holds_its_peak_value_while_it_unloads_and_homogeneous_before(manufactured, analysed):
    root, truth = manufactured
    a = analysed[None]
    peak = truth["peak_stage"]
    beta = _truth_beta(truth)
    assert a.peak_stage == peak
    # the band forms right after the peak here; the blocks unload elastically after it
    assert a.split_stage == peak + 1
    assert not a.outside_flowing[peak + 1:].any()
    assert np.abs(a.beta_all[: peak + 1] - beta[: peak + 1]).max() <= BETA_TOL
    assert np.abs(a.beta_outside[: peak + 1] - beta[: peak + 1]).max() <= BETA_TOL
    assert a.beta_outside[peak] == pytest.approx(beta[peak], abs=BETA_TOL)
    # after the peak the blocks keep the friction they flowed at: -q/p of the peak stage
    assert np.allclose(a.beta_outside[peak + 1:], a.calibration.peak_mu - a.mu_cv)
    assert np.all(a.beta_outside[peak + 1:] + a.mu_cv > a.mu_cv)
    # μ = β + μ_cv
    table = a.band_table()
    assert np.allclose(table["mu_band"], a.beta_band + a.mu_cv)


def test_load_curve_calibration(manufactured, analysed):
    root, truth = manufactured
    a = analysed[None]
    c = a.calibration
    assert c.mu_cv_elastic_end == pytest.approx(truth["mu_cv"], rel=1e-3)
    assert c.mu_cv == pytest.approx(truth["mu_cv"], abs=0.005)  # Eq. 2.16 on noisy DIC beta
    # G, K measured on the elastic stages with the DIC (noise 0.02 voxel over 50 voxels)
    assert c.shear_modulus == pytest.approx(truth["shear_modulus"], rel=3e-3)
    assert c.poisson == pytest.approx(truth["poisson"], abs=3e-3)
    assert c.last_elastic_stage == truth["last_elastic_stage"]
    # with an assumed nu, E from the noise-free load curve is exact
    assumed = analyse_dataset(open_dataset(root), poisson=truth["poisson"]).calibration
    assert assumed.young_modulus == pytest.approx(truth["young_modulus"], rel=1e-6)
    assert assumed.shear_modulus == pytest.approx(truth["shear_modulus"], rel=1e-6)
    assert a.critical_stage == truth["critical_stage"]
    # the paper's choice: μ_cv from -q/p at the onset (p = -σ_c - q/3)
    assert c.onset_q == pytest.approx(truth["onset_q"], rel=1e-3)
    assert c.mu_cv_elastic_end == pytest.approx(-c.onset_q / c.onset_p)


def test_cropping_drops_bad_nodes_and_the_spurious_boundary(manufactured, analysed):
    root, truth = manufactured
    a = analysed[None]
    r = a.cropping.report
    assert r["dropped_nodes"] == truth["nodes"]["outside"] + truth["nodes"]["bad_inside"]
    # no kept element touches a node within half a spacing of the true boundary (spurious
    # displacements there) or a bad node
    from granular_ms.dic.grid import Specimen

    true_specimen = Specimen.from_dict(truth["specimen"])
    nodes = a.grid.nodes()[a.grid.element_nodes()[a.elements]].reshape(-1, 3)
    h = float(a.grid.spacing.max())
    assert true_specimen.distance(nodes).min() >= 0.5 * h
    assert a.specimen.radius == pytest.approx(truth["specimen"]["radius"], abs=0.5 * h)
    # the outside elements saw no strain after the peak but noise: the garbage is cropped
    b = truth["band"]
    xi = (a.centres - np.array(b["point"])) @ np.array(b["normal"])
    away = np.abs(xi) > 0.5 * b["thickness"] + h  # elements with no node in the band
    post = a.eps_s[truth["peak_stage"]:, away]
    assert np.percentile(post, 99) < 0.01


def test_total_fields_and_another_band_orientation(tmp_path):
    spec = Spec(displacements="total", band_dip=66.0, band_azimuth=140.0, seed=3)
    truth = synthesize(tmp_path / "total", spec)
    assert json.loads((tmp_path / "total" / "dic.json").read_text())["displacements"] == "total"
    a = analyse_dataset(open_dataset(tmp_path / "total"))
    recall, false, _, _ = _overlap(a, truth, None)
    assert recall >= 0.90 and false <= 0.10
    assert np.abs(a.beta_band - _truth_beta(truth)).max() <= BETA_TOL


def test_manufactured_data_are_reproducible(tmp_path):
    t1 = synthesize(tmp_path / "a", Spec(seed=5, band_stages=2))
    t2 = synthesize(tmp_path / "b", Spec(seed=5, band_stages=2))
    assert t1["stages"] == t2["stages"]
    assert (tmp_path / "a" / "stage_03.tsv").read_bytes() == (tmp_path / "b" / "stage_03.tsv").read_bytes()


def test_synthesize_refuses_a_directory_with_stage_files(tmp_path):
    from granular_ms.dic.errors import DicError

    synthesize(tmp_path / "d", Spec(band_stages=3))
    (tmp_path / "d" / "stage_99.tsv").write_text("stale")
    with pytest.raises(DicError, match="already holds stage files"):
        synthesize(tmp_path / "d", Spec(band_stages=2))
    synthesize(tmp_path / "d", Spec(band_stages=2), overwrite=True)
    assert len(list((tmp_path / "d").glob("stage_*"))) == 2 + 3 + 2


def test_the_same_data_as_plain_csv_give_the_same_analysis(manufactured, analysed, tmp_path):
    """spam voxels in Z Y X order and a CSV in metres in x y z order are the same experiment."""
    from granular_ms.dic.readers import read_field

    root, _ = manufactured
    csv_dir = tmp_path / "csv"
    csv_dir.mkdir()
    for path in sorted(root.glob("stage_*.tsv")):
        f = read_field(path, voxel_size=json.loads((root / "dic.json").read_text())["voxel_size"])
        disp = np.where(f.good[:, None], f.displacements, 0.0)
        rows = ["x,y,z,ux,uy,uz,valid"] + [
            ",".join(repr(float(v)) for v in (*p, *u)) + f",{int(g)}"
            for p, u, g in zip(f.positions, disp, f.good)]
        (csv_dir / (path.stem + ".csv")).write_text("\n".join(rows) + "\n")
    (csv_dir / "load_curve.csv").write_bytes((root / "load_curve.csv").read_bytes())
    (csv_dir / "dic.json").write_text(json.dumps({"displacements": "incremental", "confining": 100e3}))
    a = analyse_dataset(open_dataset(csv_dir))
    ref = analysed[None]
    assert a.formats == ["csv"] * ref.num_stages and ref.formats[0] == "spam-ldic"
    assert np.array_equal(a.elements, ref.elements) and np.array_equal(a.in_band, ref.in_band)
    assert np.allclose(a.eps_s, ref.eps_s, rtol=1e-9, atol=1e-15)
    assert np.allclose(a.beta_band, ref.beta_band, rtol=1e-9, atol=1e-12)
