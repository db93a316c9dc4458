"""The ``dic`` provider: continuous β(γ) through the stage values, homogeneous before the
localisation stage, band/outside by location from it on, μ = β + μ_cv; from files or in
memory; and driving a continuum triaxial run."""

import json

import numpy as np
import pytest

from granular_ms import providers
from granular_ms.providers.base import PIVField, PointQuery
from granular_ms.providers.dic import DicField

# two DIC elements on the axis: the upper one in the band
CENTRES = np.array([[0.0, 0.0, 0.005], [0.0, 0.0, 0.015]])
GAMMA = np.array([0.0, 0.01, 0.02, 0.04, 0.08])
BETA_ALL = np.array([0.0, 0.0, 0.3, 0.2, 0.1])
BETA_BAND = np.array([0.0, 0.0, 0.3, 0.25, 0.0])
BETA_OUT = np.array([0.0, 0.0, 0.3, 0.3, 0.3])


def _field(**kw):
    args = dict(centres=CENTRES, in_band=np.array([False, True]), gamma=GAMMA, beta_all=BETA_ALL,
                beta_band=BETA_BAND, beta_outside=BETA_OUT, mu_cv=1.2, peak_stage=2)
    args.update(kw)
    return DicField(**args)


def _query(points, global_gamma, gamma=None, stage=1):
    points = np.asarray(points, float)
    g = np.zeros(len(points)) if gamma is None else np.asarray(gamma, float)
    return PointQuery(points, points, g, global_gamma, stage, np.array([[-1, -1, 0], [1, 1, 0.02]]))


def test_stage_lookup_by_increment():
    f = _field()
    assert isinstance(f, PIVField) and f.drive == "global"
    assert f.stage_of([0.0, 0.005, 0.01, 0.0100001, 0.03, 0.08, 1.0]).tolist() == [1, 1, 1, 2, 3, 4, 4]


def test_homogeneous_before_the_peak_split_after():
    f = _field()
    pts = [[0.0, 0.0, 0.004], [0.001, 0.0, 0.014], [0.0, 0.0, 0.0]]
    mu, beta = f(_query(pts, 0.015))  # within stage 2, before the split: everybody the same
    assert beta == pytest.approx([0.15, 0.15, 0.15])
    mu, beta = f(_query(pts, 0.02))  # the end of stage 2, the peak stage
    assert beta == pytest.approx([0.3, 0.3, 0.3])
    assert np.allclose(mu, beta + 1.2)
    mu, beta = f(_query(pts, 0.03))  # within stage 3: the nearest element decides the curve,
    assert beta == pytest.approx([0.3, 0.25, 0.3])  # the band at its localisation increment's β
    assert np.allclose(mu, beta + 1.2)
    mu, beta = f(_query(pts, 0.06))  # within stage 4: linear between the band's stage values
    assert beta == pytest.approx([0.3, 0.125, 0.3])
    _, beta = f(_query(pts, 0.5))  # beyond the last stage: held (critical state in the band)
    assert beta == pytest.approx([0.3, 0.0, 0.3])


def test_local_drive_uses_each_points_gamma():
    f = _field(drive="local")
    _, beta = f(_query([[0, 0, 0.015], [0, 0, 0.015]], 0.0, gamma=[0.02, 0.06]))
    assert beta == pytest.approx([0.3, 0.125])


def test_undefined_values_hold_the_previous_stage(caplog):
    f = _field(beta_band=np.array([0.0, 0.0, 0.3, np.nan, 0.0]))
    assert f.beta_band.tolist() == [0.0, 0.0, 0.3, 0.3, 0.0]
    assert "undefined at stage 3" in caplog.text


@pytest.mark.parametrize("kw, fragment", [
    ({"centres": np.zeros((2, 2))}, r"shape \(E, 3\)"),
    ({"in_band": np.array([True])}, "in_band"),
    ({"gamma": np.array([0.0, 0.02, 0.01, 0.04, 0.08])}, "non-decreasing"),
    ({"beta_band": np.zeros(3)}, "beta_band"),
    ({"peak_stage": 7}, "peak_stage"),
    ({"drive": "both"}, "drive"),
])
def test_bad_fields(kw, fragment):
    with pytest.raises(ValueError, match=fragment):
        _field(**kw)


# ----------------------------------------------------------------- from an analysis on disk


@pytest.fixture(scope="module")
def analysis_dir(tmp_path_factory):
    from granular_ms.dic import output
    from granular_ms.dic.analysis import analyse_dataset
    from granular_ms.dic.dataset import open_dataset
    from granular_ms.dic.synthesize import Spec, synthesize

    root = tmp_path_factory.mktemp("dicprov")
    truth = synthesize(root / "data", Spec(seed=4))
    a = analyse_dataset(open_dataset(root / "data"))
    output.write_all(root / "out", a)
    return root / "out", a, truth


def test_from_directory_equals_from_analysis(analysis_dir):
    out, a, truth = analysis_dir
    f_disk = providers.create("dic", analysis=str(out))
    f_mem = DicField.from_analysis(a)
    assert "dic" in providers.available()
    for name in ("centres", "gamma", "beta_all", "beta_band", "beta_outside"):
        assert np.allclose(getattr(f_disk, name), getattr(f_mem, name), rtol=1e-12, atol=0)
    assert np.array_equal(f_disk.in_band, f_mem.in_band)
    assert f_disk.peak_stage == truth["peak_stage"] and f_disk.mu_cv == pytest.approx(truth["mu_cv"], rel=1e-3)
    # the specimen frame: axis at x = y = 0, bottom platen at z = 0
    c = f_disk.centres
    assert np.hypot(c[:, 0], c[:, 1]).max() < 0.0055 and 0 < c[:, 2].min() and c[:, 2].max() < 0.022
    f_dic = providers.from_config({"name": "dic", "analysis": str(out), "frame": "dic"})
    assert np.allclose(f_dic.centres, a.centres)


def test_a_cylinder_point_cloud_splits_along_the_manufactured_band(analysis_dir):
    out, a, truth = analysis_dir
    f = providers.create("dic", analysis=str(out))
    rng = np.random.default_rng(0)
    r, t, z = 0.004 * np.sqrt(rng.uniform(size=4000)), rng.uniform(0, 2 * np.pi, 4000), rng.uniform(0.003, 0.019, 4000)
    pts = np.column_stack([r * np.cos(t), r * np.sin(t), z])
    g_post = a.eps_s_global[a.peak_stage + 1]
    _, beta = f(_query(pts, g_post))
    band_value, outside_value = f.curve("beta_band", g_post), f.curve("beta_outside", g_post)
    assert abs(band_value - outside_value) > 0.05
    in_band = np.isclose(beta, band_value)
    assert np.all(in_band | np.isclose(beta, outside_value))
    # the points given the band value lie in the manufactured band (mapped into the local
    # frame), within the reach of the nearest-centre rule: band elements straddle the band edge
    # by up to half a spacing, a point lies up to half an element diagonal from its nearest
    # centre, and the estimated specimen frame is off by a fraction of a spacing
    b = truth["band"]
    s = truth["specimen"]
    point = np.array(b["point"]) - np.array([s["centre_x"], s["centre_y"], s["z_bottom"]])
    xi = (pts - point) @ np.array(b["normal"])
    h = float(a.grid.spacing.max())
    assert np.all(np.abs(xi[in_band]) <= 0.5 * b["thickness"] + 1.5 * h)
    deep = np.abs(xi) <= 0.5 * b["thickness"] - 0.5 * h
    assert in_band[deep].mean() > 0.9


def test_missing_analysis_files(tmp_path):
    with pytest.raises(ValueError, match="calibration.json not found"):
        providers.create("dic", analysis=str(tmp_path))
    (tmp_path / "calibration.json").write_text(json.dumps({"mu_cv": 1.2}))
    with pytest.raises(ValueError, match="lacks 'peak_stage'"):
        providers.create("dic", analysis=str(tmp_path))
    with pytest.raises(ValueError, match="frame"):
        DicField.from_analysis(None, frame="image")


def test_beta_is_continuous_in_gamma_and_passes_through_the_stage_values(analysis_dir):
    out, a, truth = analysis_dir
    f = DicField.from_analysis(a)
    g = a.eps_s_global
    last_el = a.calibration.last_elastic_stage
    # zero through the elastic stages, each plastic stage's value at the stage's gamma
    assert np.all(f.curve("beta_all", np.linspace(0, g[last_el], 7)) == 0.0)
    for k in range(last_el + 1, a.num_stages + 1):
        for name in ("beta_all", "beta_band", "beta_outside"):
            assert f.curve(name, g[k]) == pytest.approx(getattr(f, name)[k], abs=1e-12)
    # no plateaus: within a plastic stage beta takes as many values as it is sampled at, but
    # for the band at its localisation stage, which it carried at one beta throughout
    split = a.split_stage
    for k in range(last_el + 2, a.num_stages + 1):
        inside = np.linspace(g[k - 1], g[k], 9)[1:-1]
        for name in ("beta_all", "beta_band"):
            n_values = np.unique(f.curve(name, inside)).size
            if name == "beta_band" and k == split:
                assert n_values == 1 and f.curve(name, inside[0]) == pytest.approx(f.beta_band[split])
            elif abs(getattr(f, name)[k] - getattr(f, name)[k - 1]) > 1e-9:
                assert n_values == inside.size
    # no jump but the band's at the start of the localisation increment: the largest change
    # between neighbouring samples shrinks with the step
    fine = np.linspace(0, g[-1], 20001)
    for name in ("beta_all", "beta_outside"):
        assert np.abs(np.diff(f.curve(name, fine))).max() < 1e-3
    jump = np.abs(np.diff(f.curve("beta_band", fine)))
    assert np.sort(jump)[-2] < 1e-3
    assert jump.max() == pytest.approx(abs(f.beta_band[split] - f.curve("beta_all", g[split - 1])), abs=1e-3)
    # up to the localisation stage the band follows the homogeneous curve
    pre = np.linspace(0, g[split - 1], 50)
    assert np.allclose(f.curve("beta_band", pre), f.curve("beta_all", pre))
    assert np.allclose(f.curve("beta_outside", pre), f.curve("beta_all", pre))
    linear = DicField.from_analysis(a)
    object.__setattr__(linear, "onset", "linear")
    assert np.abs(np.diff(linear.curve("beta_band", fine))).max() < 1e-3


def test_predicted_end_of_step_lookup(analysis_dir):
    out, a, truth = analysis_dir
    f = DicField.from_analysis(a, predict=True)
    pts = np.zeros((3, 3))
    g = a.eps_s_global
    g1, g2 = g[3], g[3] + 0.004
    f(_query(pts, g1, stage=5))
    mu, beta = f(_query(pts, g2, stage=6))
    assert beta == pytest.approx(f.curve("beta_all", g2 + 0.004) * np.ones(3))
    with pytest.raises(ValueError, match="global"):
        DicField.from_analysis(a, drive="local", predict=True)


def _dipping_band_elements(dip=62.0, azimuth=30.0, thickness=0.003, h=0.001, radius=0.004, height=0.016):
    """Element centres of a grid (spacing h) in a cylinder and the mask of a planar band."""
    a, phi = np.radians(dip), np.radians(azimuth)
    normal = np.array([np.sin(a) * np.cos(phi), np.sin(a) * np.sin(phi), np.cos(a)])
    x = np.arange(-radius, radius + 1e-12, h)
    z = np.arange(0.5 * h, height, h)
    c = np.array(np.meshgrid(x, x, z, indexing="ij")).reshape(3, -1).T
    c = c[np.hypot(c[:, 0], c[:, 1]) <= radius]
    point = np.array([0.0, 0.0, 0.5 * height])
    return c, np.abs((c - point) @ normal) <= 0.5 * thickness, point, normal


def test_band_plane_fit_recovers_a_dipping_band():
    from granular_ms.dic.band import fit_plane

    c, band, point, normal = _dipping_band_elements()
    p, n, half = fit_plane(c, band, 0.001)
    assert np.degrees(np.arccos(abs(n @ normal))) < 1.0
    assert abs((p - point) @ normal) < 1e-4
    # a 3 mm band: its elements reach half an element beyond its centres
    assert 0.0014 <= half <= 0.0016
    assert fit_plane(c, np.zeros(len(c), bool), 0.001) is None
    assert fit_plane(c, np.ones(len(c), bool), 0.001) is None


def test_the_band_goes_on_along_its_plane_beyond_the_measured_region():
    c, band, point, normal = _dipping_band_elements()
    beta_band = np.array([0.0, 0.0, 0.3, 0.05, 0.0])
    f = _field(centres=c, in_band=band, beta_band=beta_band)
    nearest = _field(centres=c, in_band=band, beta_band=beta_band, extend="nearest")
    # points at r = 5.5 mm, beyond the elements (r <= 4 mm): in the band's plane or not
    rng = np.random.default_rng(1)
    t, z = rng.uniform(0, 2 * np.pi, 2000), rng.uniform(0.001, 0.015, 2000)
    far = np.column_stack([0.0055 * np.cos(t), 0.0055 * np.sin(t), z])
    xi = (far - point) @ normal
    assert np.array_equal(f.band_of(far)[np.abs(xi) < 0.0012], np.ones(int((np.abs(xi) < 0.0012).sum()), bool))
    assert not f.band_of(far)[np.abs(xi) > 0.0025].any()
    # the nearest element would bend the band: points in the plane taken as outside
    assert not nearest.band_of(far)[np.abs(xi) < 0.0012].all()
    # within the measured region both rules are the nearest element's
    inside = c + 0.0003
    assert np.array_equal(f.band_of(inside), nearest.band_of(inside))
    with pytest.raises(ValueError, match="extend"):
        _field(extend="sideways")


def test_the_slab_extension_is_the_fitted_slab_inside_the_measured_region_too():
    c, band, point, normal = _dipping_band_elements()
    slab = _field(centres=c, in_band=band, extend="slab")
    p, n, half = slab.plane
    rng = np.random.default_rng(3)
    x = np.column_stack([rng.uniform(-0.004, 0.004, (3000, 2)), rng.uniform(0.0, 0.016, 3000)])
    assert np.array_equal(slab.band_of(x), np.abs((x - p) @ n) <= half)
    # the element centres of the band lie in the slab, the others (but for its staircase) not
    assert slab.band_of(c)[band].all()
    assert slab.band_of(c)[~band].mean() < 0.1


def test_the_band_law_takes_the_band_points_and_plane_and_switches_on_with_the_band():
    from granular_ms.settings import Material, SolverOptions
    from granular_ms.workflows.experiment_multiscale import SlipOnceFormed, band_slip_law

    c, band, point, normal = _dipping_band_elements()
    f = _field(centres=c, in_band=band)  # split at stage 3: the band forms past γ = 0.02
    law = band_slip_law(f, Material(2.6e6, 0.3), SolverOptions())
    assert abs(law.normal @ normal) == pytest.approx(1.0, abs=1e-3)
    law.bind(c)
    assert np.array_equal(law.mask, band)
    switch = SlipOnceFormed(f, f, law)
    assert switch.drive == f.drive
    assert not law.active
    switch(_query(c, 0.015))
    assert not law.active and not f.formed
    mu, beta = switch(_query(c, 0.03))
    assert law.active and f.formed
    assert np.array_equal((mu, beta), f(_query(c, 0.03)))
    with pytest.raises(ValueError, match="plane"):
        band_slip_law(_field(), Material(2.6e6, 0.3), SolverOptions())
