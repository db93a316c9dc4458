"""Real spam output (tests/data/spam/, made by scripts/make-spam-fixtures with spam's own
spam-reg, spam-pixelSearch and spam-ldic on a synthetic grain image pair): each file is read
with its kind's status rule, the good nodes are the ones spam itself counts, and the element
strains of Eq. 3.1 recover the imposed deformation away from the slip band and show the band
where it was imposed.

The imposed field (imposed.json) is, in spam's voxel coordinates X (Z Y X order):
u(X) = G·(X − c) + slip·clip((X − c)·n / width, −½, ½)·t, with t ⊥ n. Off the band the
displacement is affine, so every element whose nodes see no band has strain sym G exactly.
"""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from granular_ms import tensors
from granular_ms.dic.errors import DicError
from granular_ms.dic.grid import RegularGrid
from granular_ms.dic.readers import detect_format, read_field
from granular_ms.dic.readers._table import read_table
from granular_ms.dic.strain import element_strains

DATA = Path(__file__).parent / "data" / "spam"
IMPOSED = json.loads((DATA / "imposed.json").read_text())
VS = IMPOSED["voxel_size_m"]
#: fixture key in imposed.json → kind the reader must see, and spam's own count of good nodes.
FIELDS = {"pixel_search": ("spam-pixelSearch", "searched"),
          "ldic_chained": ("spam-ldic", "converged"),
          "ldic_direct": ("spam-ldic", "converged")}
LDIC = ("ldic_chained", "ldic_direct")


def _path(key):
    return DATA / IMPOSED["files"][key]["file"]


def _to_xyz(a):
    """A Z Y X tensor or vector of imposed.json in x y z order."""
    a = np.asarray(a, float)
    return a[::-1, ::-1] if a.ndim == 2 else a[::-1]


def imposed_displacement(zyx):
    """The imposed u at points ``(..., 3)`` (Z Y X voxels), voxels."""
    band = IMPOSED["band"]
    c = np.asarray(IMPOSED["centre_zyx"])
    n, t = np.asarray(band["normal_zyx"]), np.asarray(band["slip_direction_zyx"])
    d = zyx - c
    ramp = np.clip(d @ n / band["width"], -0.5, 0.5)
    grad = np.asarray(IMPOSED["displacement_gradient_zyx"])
    return d @ grad.T + band["slip"] * ramp[..., None] * t


def band_distance(zyx):
    """Signed distance of points (Z Y X voxels) from the band's mid-plane, voxels."""
    band = IMPOSED["band"]
    return (zyx - np.asarray(band["through_zyx"])) @ np.asarray(band["normal_zyx"])


def elements(field):
    """Node coordinates and displacements ``(e, 8, 3)`` (m) of the elements whose 8 nodes are
    all good, on the grid of the file."""
    grid, node = RegularGrid.from_field(field)
    pos = np.empty((grid.num_nodes, 3))
    disp = np.full((grid.num_nodes, 3), np.nan)
    good = np.zeros(grid.num_nodes, dtype=bool)
    pos[node], disp[node], good[node] = field.positions, field.displacements, field.good
    en = grid.element_nodes()
    en = en[good[en].all(axis=1)]
    return pos[en], disp[en]


def band_reach():
    """Distance from the mid-plane (voxels) within which a node's window overlaps the slab.

    A node's correlation window is the cube of half-size hws about it; its farthest point from
    the node along n is hws·(|n_z| + |n_y| + |n_x|); the slab reaches half its width.
    """
    band = IMPOSED["band"]
    return 0.5 * band["width"] + IMPOSED["half_window"] * np.abs(band["normal_zyx"]).sum()


def away_and_across(coords):
    """Masks of the elements that see no band and of those that cross its mid-plane.

    "Away from the band": every node farther than :func:`band_reach` from the mid-plane, all
    on one side, so no window of the element overlaps the slab. "Across": nodes on both sides
    of the mid-plane.
    """
    s = band_distance(coords[:, :, ::-1] / VS)
    reach = band_reach()
    one_side = (s > 0).all(axis=1) | (s < 0).all(axis=1)
    away = one_side & (np.abs(s) > reach).all(axis=1)
    across = (s > 0).any(axis=1) & (s < 0).any(axis=1)
    return away, across


@pytest.mark.parametrize("key", sorted(FIELDS))
def test_good_nodes_are_the_ones_spam_counts(key):
    kind, count = FIELDS[key]
    path = _path(key)
    assert detect_format(path) == "spam"
    field = read_field(path, voxel_size=VS)
    assert field.format == kind
    spam_count = IMPOSED["files"][key][count]
    assert 0 < spam_count < field.num_nodes
    assert int(field.good.sum()) == spam_count
    # spam's statuses, as its own reader counted them, add up to the file's nodes
    counts = IMPOSED["files"][key]["status_counts"]
    assert sum(counts.values()) == field.num_nodes
    # nodes spam did not measure (nan displacement) are never good
    unmeasured = ~np.isfinite(field.displacements).all(axis=1)
    assert unmeasured.any() and not (unmeasured & field.good).any()


def test_chained_ldic_skips_the_nodes_the_pixel_search_left_nan():
    ps = read_field(_path("pixel_search"), voxel_size=VS)
    chained = read_field(_path("ldic_chained"), voxel_size=VS)
    assert IMPOSED["files"]["ldic_chained"]["status_counts"].get("-7", 0) > 0
    nan_guess = ~np.isfinite(ps.displacements).all(axis=1)
    skipped = chained.status == -7
    assert np.array_equal(skipped, nan_guess)
    assert not chained.good[skipped].any()


def test_pixel_search_is_within_half_a_voxel_of_the_imposed_displacement():
    """An integer search about the registration's guess: off by at most half a voxel, plus
    what the window's own deformation (hws·max|∇u|) can move the correlation peak."""
    field = read_field(_path("pixel_search"), voxel_size=VS)
    zyx = field.positions[:, ::-1] / VS
    sel = field.good & (np.abs(band_distance(zyx)) > band_reach())
    assert sel.sum() > 100
    err = np.abs(field.displacements[sel][:, ::-1] / VS - imposed_displacement(zyx[sel]))
    grad = np.asarray(IMPOSED["displacement_gradient_zyx"])
    assert err.max() <= 0.5 + IMPOSED["half_window"] * np.abs(grad).max()


@pytest.mark.parametrize("key", LDIC)
def test_strain_away_from_the_band_is_the_imposed_strain(key):
    coords, disp = elements(read_field(_path(key), voxel_size=VS))
    away, _ = away_and_across(coords)
    assert away.sum() >= 30
    eps = element_strains(coords[away], disp[away])
    imposed = _to_xyz(IMPOSED["strain_zyx"])
    err = np.abs(eps - imposed).max(axis=(1, 2))
    assert err.max() <= 1e-3, f"worst element off by {err.max():.2e}"


def window_mean_displacement(zyx):
    """The imposed u averaged over each node's correlation window (the cube of half-size hws),
    voxels: what a local DIC with an affine shape function measures at the window's centre,
    the centre value of an affine fit over a symmetric window being the window's mean."""
    h = IMPOSED["half_window"]
    offsets = np.stack(np.meshgrid(*(np.arange(-h, h + 1.0),) * 3, indexing="ij"),
                       axis=-1).reshape(-1, 3)
    nodes, which = np.unique(zyx.reshape(-1, 3), axis=0, return_inverse=True)
    mean = np.stack([imposed_displacement(p + offsets).mean(axis=0) for p in nodes])
    return mean[which.ravel()].reshape(zyx.shape)


@pytest.mark.parametrize("key", LDIC)
def test_band_shows_up_where_it_was_imposed(key):
    coords, disp = elements(read_field(_path(key), voxel_size=VS))
    away, across = away_and_across(coords)
    assert across.sum() >= 20
    es = tensors.deviatoric_strain(element_strains(coords, disp))
    # every element crossing the band shears more than any element away from it
    assert es[across].min() > es[away].max()
    # elements shearing more than 3x the homogeneous part lie where windows see the slab: the
    # centre within (band reach of a node) + (half the element's extent along n) of the plane
    n_extent = np.abs(IMPOSED["band"]["normal_zyx"]).sum()
    bound = band_reach() + 0.5 * IMPOSED["node_spacing"] * n_extent
    hot = es > 3 * es[away].mean()
    zyx = coords[:, :, ::-1] / VS
    assert hot.sum() >= across.sum()
    assert np.abs(band_distance(zyx.mean(axis=1)))[hot].max() <= bound
    # its magnitude: the imposed jump as spam's windows see it (window-mean displacements)
    seen = window_mean_displacement(zyx)[:, :, ::-1] * VS
    es_seen = tensors.deviatoric_strain(element_strains(coords, seen))
    assert es[across].mean() == pytest.approx(es_seen[across].mean(), rel=0.1)


def test_registration_is_refused_as_a_stage_field():
    path = _path("reg")
    assert len(path.read_text().splitlines()) == 2  # header and one row
    with pytest.raises(DicError, match=re.escape(f"{path} line 2") + ".*registration"):
        read_field(path, voxel_size=VS)


def test_registration_sees_the_homogeneous_part_and_the_band():
    """spam-reg fits one affine Φ to the whole image, band included. The band (slip along t,
    normal n, both in the Z–X plane) leaves the Y row and column of ∇u alone: there Φ must give
    the imposed gradient to 1e-3. In the Z–X block an affine fit of a field with a slip band
    has no exact prediction to compare with; the band must show there as a shear along t⊗n of
    at least half the specimen's mean band gradient, slip/width × (the slab's volume share)."""
    reg = read_table(_path("reg"), comments=False)
    phi = np.array([[reg.column(f"F{a}{b}")[0] for b in "zyx"] for a in "zyx"]) - np.eye(3)
    grad = np.asarray(IMPOSED["displacement_gradient_zyx"])
    y = np.zeros((3, 3), dtype=bool)
    y[1, :] = y[:, 1] = True
    assert np.abs(phi - grad)[y].max() <= 1e-3
    band = IMPOSED["band"]
    c = np.asarray(IMPOSED["centre_zyx"])
    X = np.stack(np.meshgrid(*(np.arange(s, dtype=float) for s in IMPOSED["image_shape_zyx"]),
                             indexing="ij"), axis=-1).reshape(-1, 3)
    X = X[np.hypot(X[:, 1] - c[1], X[:, 2] - c[2]) < IMPOSED["specimen_radius"]]
    share = np.mean(np.abs(band_distance(X)) < 0.5 * band["width"])
    mean_band_gradient = band["slip"] / band["width"] * share
    tn = np.outer(band["slip_direction_zyx"], band["normal_zyx"])
    assert np.sum((phi - grad) * tn) >= 0.5 * mean_band_gradient


def test_min_status_lowers_the_bar_within_the_kind():
    direct = _path("ldic_direct")
    counts = IMPOSED["files"]["ldic_direct"]["status_counts"]
    taken = read_field(direct, voxel_size=VS, min_status=1)
    assert int(taken.good.sum()) == counts.get("2", 0) + counts.get("1", 0)
    assert taken.info["status_rule"] == "1 <= returnStatus <= 2"
    ps = _path("pixel_search")
    assert int(read_field(ps, voxel_size=VS, min_status=1).good.sum()) == \
        IMPOSED["files"]["pixel_search"]["searched"]
    with pytest.raises(DicError, match=re.escape(str(ps)) + ".*min_status 2.*spam-pixelSearch"):
        read_field(ps, voxel_size=VS, min_status=2)
    with pytest.raises(DicError, match=re.escape(str(direct)) + ".*min_status -7.*statuses <= 0"):
        read_field(direct, voxel_size=VS, min_status=-7)


def test_a_status_that_is_not_an_integer_code_names_the_line(tmp_path):
    lines = _path("ldic_direct").read_text().splitlines()
    names = lines[0].split("\t")
    row = lines[5].split("\t")
    row[names.index("returnStatus")] = "1.5000000"
    lines[5] = "\t".join(row)
    path = tmp_path / "odd.tsv"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DicError, match=re.escape(f"{path} line 6") + ".*'returnStatus'.*integer"):
        read_field(path, voxel_size=VS)
