"""Element strains of the DIC bricks (Eq. 3.1): exact for affine fields, Gauss mean = centre."""

import numpy as np
import pytest

from granular_ms import tensors
from granular_ms.dic import strain
from granular_ms.dic.grid import RegularGrid

RNG = np.random.default_rng(7)
BRICK = np.array([(x, y, z) for z in (0.0, 1.5e-3) for y in (0.0, 0.8e-3) for x in (0.0, 1.2e-3)])


def _affine(points, h, c):
    return points @ h.T + c


@pytest.mark.parametrize("shape", ["brick", "parallelepiped", "distorted"])
def test_affine_field_gives_sym_h_exactly(shape):
    x = BRICK.copy()
    if shape == "parallelepiped":
        x = x @ np.array([[1.0, 0.2, 0.1], [0.0, 1.0, 0.3], [0.0, 0.0, 1.0]]).T
    elif shape == "distorted":
        x = x + RNG.uniform(-1e-4, 1e-4, size=x.shape)
    h = RNG.normal(scale=1e-2, size=(3, 3))
    u = _affine(x, h, RNG.normal(scale=1e-4, size=3))  # plus a rigid translation
    eps = strain.element_strains(x[None], u[None])[0]
    assert np.allclose(eps, 0.5 * (h + h.T), rtol=0, atol=1e-14)
    gp, _ = strain.point_strains(x[None], u[None])
    assert np.allclose(gp[0], 0.5 * (h + h.T), rtol=0, atol=1e-14)  # every Gauss point


@pytest.mark.parametrize("shear", [0.0, 0.25])
def test_gauss_mean_equals_centre_strain_on_undistorted_bricks(shear):
    """Any nodal displacements (a trilinear, non-affine field): the mean of the 8 Gauss-point
    strains is the strain at the centre, on a brick and on a parallelepiped."""
    x = BRICK @ np.array([[1.0, shear, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]).T
    u = RNG.normal(scale=1e-5, size=(5, 8, 3))
    xs = np.repeat(x[None], 5, axis=0)
    gp, det = strain.point_strains(xs, u)
    assert np.allclose(det, det[:, :1])
    mean = gp.mean(axis=1)
    assert np.allclose(mean, strain.centre_strains(xs, u), rtol=0, atol=1e-16)
    assert np.allclose(strain.element_strains(xs, u), mean, rtol=0, atol=1e-16)
    assert not np.allclose(gp[:, 0], gp[:, 7])  # the field is not affine: the points differ


def test_b_matrix_product_is_the_strain():
    x = BRICK + RNG.uniform(-5e-5, 5e-5, size=BRICK.shape)
    u = RNG.normal(scale=1e-5, size=(8, 3))
    b = strain.b_matrices(x[None])[0]  # (8 points, 6, 24)
    gp, _ = strain.point_strains(x[None], u[None])
    assert b.shape == (8, 6, 24)
    assert np.allclose(tensors.from_mandel(b @ u.reshape(24)), gp[0], rtol=0, atol=1e-17)
    # rigid-body translations and infinitesimal rotations are in the kernel of B
    w = np.array([[0.0, -1.0, 0.5], [1.0, 0.0, -0.2], [-0.5, 0.2, 0.0]]) * 1e-3
    rigid = (x @ w.T + np.array([1.0, 2.0, 3.0]) * 1e-4).reshape(24)
    assert np.allclose(b @ rigid, 0.0, atol=1e-14)


def test_shape_functions_partition_unity_and_interpolate_nodes():
    n = strain.shape_functions(strain.NODES_REF)
    assert np.allclose(n, np.eye(8))
    xi = RNG.uniform(-1, 1, size=(10, 3))
    assert np.allclose(strain.shape_functions(xi).sum(axis=1), 1.0)
    assert np.allclose(strain.shape_derivatives(xi).sum(axis=1), 0.0)


def test_grid_elements_follow_the_tensor_product_order():
    g = RegularGrid(np.array([0.0, 1.0, 3.0]), np.array([0.0, 2.0]), np.array([0.0, 1.0, 2.5]))
    conn = g.element_nodes()
    nodes = g.nodes()
    assert conn.shape == (4, 8)
    assert np.allclose(nodes[conn].mean(axis=1), g.element_centres())
    # element 1 is brick (i, j, k) = (1, 0, 0), between x = 1 and 3
    assert np.allclose(nodes[conn[1]][:, 0], [1, 3, 1, 3, 1, 3, 1, 3])
    h = RNG.normal(scale=1e-2, size=(3, 3))
    eps = strain.element_strains(nodes[conn], (nodes @ h.T)[conn])
    assert np.allclose(eps, 0.5 * (h + h.T), atol=1e-15)
    assert np.allclose(g.element_volumes(), [2.0, 4.0, 3.0, 6.0])


def test_increment_invariants_and_beta():
    # isochoric simple shear plus a known dilation: Δε_v = 0.01, Δε_s from the definition
    d = np.array([[0.0, 0.02, 0.0], [0.02, 0.0, 0.0], [0.0, 0.0, 0.01]])
    ev, es, beta = strain.increment_invariants(d[None])
    assert ev[0] == pytest.approx(0.01)
    assert es[0] == pytest.approx(tensors.deviatoric_strain(d))
    assert beta[0] == pytest.approx(0.01 / es[0])
    _, _, b0 = strain.increment_invariants(np.eye(3)[None] * 1e-3)  # pure dilation: no shear
    assert np.isnan(b0[0])


def test_collapsed_element_is_refused():
    x = BRICK[[1, 0, 2, 3, 4, 5, 6, 7]]  # nodes out of order: an inverted element
    from granular_ms.dic.errors import DicError

    with pytest.raises(DicError, match="Jacobian"):
        strain.element_strains(x[None], np.zeros((1, 8, 3)))
