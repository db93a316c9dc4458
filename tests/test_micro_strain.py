"""Convex-hull average strain (Eq. 2.13): affine fields, hull geometry, increments."""

import numpy as np
import pytest
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from granular_ms.micro.averaging import Averager
from granular_ms.micro.cells import grid_cells, octants
from granular_ms.micro.snapshot import Snapshot
from granular_ms.micro.strain import convex_hull

from synthetic_snapshots import affine_snapshot, random_packing


def sym(h):
    return 0.5 * (h + h.T)


def rotated(snap, rot):
    """``snap`` rotated rigidly about the box centre (box: the new bounding box)."""
    centre = 0.5 * (snap.box[0::2] + snap.box[1::2])
    x = (snap.positions - centre) @ rot.T + centre
    r = snap.radii.max()
    box = np.ravel(np.column_stack([x.min(axis=0) - r, x.max(axis=0) + r]))
    return Snapshot(stage=snap.stage, ids=snap.ids, positions=x, radii=snap.radii,
                    displacements=np.zeros_like(x), box=box)


@pytest.mark.parametrize("seed", range(5))
def test_affine_field_gives_sym_h_in_every_cell_for_any_rotation(seed):
    rng = np.random.default_rng(seed)
    packing = random_packing(250, box=(-0.3, 0.7, 1.0, 2.0, 0.0, 1.5), seed=seed)
    rot = Rotation.random(random_state=seed).as_matrix() if seed else np.eye(3)
    ref = rotated(packing, rot)
    h = rng.normal(scale=0.05, size=(3, 3))
    later = affine_snapshot(ref, h, stage=1)
    for cells in (octants(ref), grid_cells(ref, 3, 2, 2)):
        eps = Averager(ref, cells).strain(later)
        assert np.max(np.abs(eps.cells - sym(h))) < 1e-12
        assert np.max(np.abs(eps.whole - sym(h))) < 1e-12
    # The same rotated gradient on the unrotated sample: the answer rotates with it.
    eps0 = Averager(packing, octants(packing)).strain(affine_snapshot(packing, rot.T @ h @ rot, 1))
    np.testing.assert_allclose(rot @ eps0.whole @ rot.T, sym(h), atol=1e-12)


def test_hull_geometry_outward_normals_areas_volume():
    pts = random_packing(120, seed=4).positions
    hull = convex_hull(pts, "test")
    qh = ConvexHull(pts)
    np.testing.assert_allclose(hull.volume, qh.volume, rtol=1e-12)
    np.testing.assert_allclose(hull.areas.sum(), qh.area, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(hull.normals, axis=1), 1.0, rtol=1e-12)
    centroid = pts.mean(axis=0)
    tri_centres = pts[hull.simplices].mean(axis=1)
    assert np.all(np.einsum("ti,ti->t", tri_centres - centroid, hull.normals) > 0)
    np.testing.assert_allclose((hull.normals * hull.areas[:, None]).sum(axis=0), 0.0, atol=1e-14)
    np.testing.assert_array_equal(hull.vertices, np.sort(qh.vertices))


def test_cube_corners_and_face_points():
    # A lattice cube: only the 8 corners are hull vertices, the face points are coplanar.
    g = np.stack(np.meshgrid(*[np.arange(3.0)] * 3, indexing="ij"), -1).reshape(-1, 3)
    hull = convex_hull(g, "cube")
    assert hull.volume == pytest.approx(8.0, rel=1e-14)
    assert hull.areas.sum() == pytest.approx(24.0, rel=1e-14)
    h = np.array([[0.01, 0.002, 0], [0, -0.02, 0.003], [0.001, 0, 0.005]])
    np.testing.assert_allclose(hull.strain(g @ h.T), sym(h), atol=1e-16)


def test_rigid_translation_and_infinitesimal_rotation_give_no_strain():
    pts = random_packing(80, seed=5).positions
    hull = convex_hull(pts)
    np.testing.assert_allclose(hull.strain(np.tile([1e-3, -2e-3, 5e-4], (80, 1))), 0, atol=1e-16)
    w = np.array([[0, -1, 2], [1, 0, -3], [-2, 3, 0]]) * 1e-4
    np.testing.assert_allclose(hull.strain(pts @ w.T), 0, atol=1e-16)


def test_increments_reference_and_updated():
    ref = random_packing(200, seed=6)
    cells = octants(ref)
    avg = Averager(ref, cells)
    ha = np.diag([0.02, 0.01, -0.05]) + 0.01
    hb = ha + np.array([[0.0, 0.01, 0], [0.0, 0.0, 0.0], [0.02, 0, -0.03]])
    a, b = affine_snapshot(ref, ha, 1), affine_snapshot(ref, hb, 2)
    d = avg.increment(a, b)
    np.testing.assert_allclose(d.cells, avg.strain(b).cells - avg.strain(a).cells, atol=1e-15)
    np.testing.assert_allclose(d.whole, sym(hb - ha), atol=1e-14)
    # Updated: the increment on the configuration of stage a, Δu = (Hb - Ha)(I + Ha)^-1 x_a.
    du = avg.increment(a, b, updated=True)
    expected = sym((hb - ha) @ np.linalg.inv(np.eye(3) + ha))
    np.testing.assert_allclose(du.cells, np.broadcast_to(expected, du.cells.shape), atol=1e-13)
    np.testing.assert_allclose(du.whole, expected, atol=1e-13)


def test_hull_shape_errors():
    with pytest.raises(ValueError, match=r"expected points of shape \(n, 3\)"):
        convex_hull(np.zeros((5, 2)))
    hull = convex_hull(random_packing(20, seed=1).positions, "cell 9 (z)")
    with pytest.raises(ValueError, match=r"cell 9 \(z\): displacements must have shape"):
        hull.strain(np.zeros((3, 3)))
