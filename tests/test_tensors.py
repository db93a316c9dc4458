"""Invariants, Mandel packing and the tension-positive convention."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from granular_ms import tensors as T


def random_sym(rng, n):
    a = rng.normal(size=(n, 3, 3))
    return 0.5 * (a + np.swapaxes(a, 1, 2))


def test_mandel_roundtrip_and_norms():
    rng = np.random.default_rng(1)
    a, b = random_sym(rng, 50), random_sym(rng, 50)
    ma, mb = T.to_mandel(a), T.to_mandel(b)
    assert np.allclose(T.from_mandel(ma), a, atol=1e-15)
    # contraction a:b is the dot product of Mandel vectors
    assert np.allclose(np.einsum("nij,nij->n", a, b), np.einsum("ni,ni->n", ma, mb), rtol=1e-13)
    assert np.allclose(T.norm(a), np.linalg.norm(a, axis=(1, 2)), rtol=1e-13)


def test_invariants_are_rotation_invariant():
    rng = np.random.default_rng(2)
    sig = random_sym(rng, 20)
    R = Rotation.random(20, random_state=3).as_matrix()
    rot = np.einsum("nij,njk,nlk->nil", R, sig, R)
    for f in (T.mean_stress, T.deviator_stress, T.volumetric_strain, T.deviatoric_strain):
        assert np.allclose(f(rot), f(sig), rtol=1e-12, atol=1e-14)
        assert np.allclose(f(T.to_mandel(rot)), f(sig), rtol=1e-12, atol=1e-14)


def test_triaxial_compression_state():
    # σ_r = -100 kPa confining, σ_a = -300 kPa axial (compression, tension positive)
    sig = T.triaxial(-300e3, -100e3)
    assert T.mean_stress(sig) == pytest.approx(-500e3 / 3)
    assert T.deviator_stress(sig) == pytest.approx(200e3)  # q = |σ_a - σ_r|
    assert T.friction(sig) == pytest.approx(200e3 / (500e3 / 3))
    # isochoric axial shortening: ε = diag(e/2, e/2, -e) gives ε_v = 0, ε_s = e
    e = 0.01
    eps = T.triaxial(-e, e / 2)
    assert T.volumetric_strain(eps) == pytest.approx(0.0, abs=1e-18)
    assert T.deviatoric_strain(eps) == pytest.approx(e)
    # dilation is positive ε_v
    assert T.volumetric_strain(T.triaxial(0.0, 0.001)) > 0


def test_deviator_keeps_form_and_is_traceless():
    rng = np.random.default_rng(4)
    a = random_sym(rng, 5)
    assert T.deviator(a).shape == (5, 3, 3)
    assert T.deviator(T.to_mandel(a)).shape == (5, 6)
    assert np.allclose(T.trace(T.deviator(a)), 0.0, atol=1e-14)
    assert np.allclose(T.to_mandel(T.deviator(a)), T.deviator(T.to_mandel(a)), atol=1e-15)


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="shape"):
        T.mean_stress(np.zeros((4, 5)))
    with pytest.raises(ValueError, match=r"\(\.\.\., 3, 3\)"):
        T.to_mandel(np.zeros(6))
