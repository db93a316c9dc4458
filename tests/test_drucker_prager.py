"""Tests of the Drucker–Prager return map and its tangents (pure numpy, tension positive)."""

from __future__ import annotations

import numpy as np
import pytest

from granular_ms.continuum.drucker_prager import (
    APEX_REGULARISATION,
    Branch,
    elastic_stiffness,
    elastic_trial,
    limit_deviator_triaxial,
    return_map,
    yield_function,
    yield_gradient,
)
from granular_ms.tensors import (
    IDENTITY_MANDEL,
    deviator,
    deviator_stress,
    deviatoric_strain,
    mean_stress,
    norm,
    to_mandel,
    trace,
)

SIGMA_C = 1.0e5  # Pa, confining pressure magnitude
N = 24  # points per vectorised batch


def _materials(rng, n, c_max=0.0):
    """Random per-point μ, β, K, G (Pa), c (Pa); 3G + Kμβ stays well positive."""
    mu = rng.uniform(0.2, 1.5, n)
    beta = rng.uniform(-0.3, 0.8, n)
    K = rng.uniform(3.0e7, 1.0e8, n)
    G = rng.uniform(2.0e7, 6.0e7, n)
    c = rng.uniform(0.0, c_max, n) if c_max > 0 else np.zeros(n)
    return mu, beta, K, G, c


def _unit_deviators(rng, n):
    m = to_mandel(rng.normal(size=(n, 3, 3)))
    s = deviator(m)
    return s / norm(s)[:, None]


def _trial_states(rng, kind, mu, beta, K, G, c):
    """Trial stresses (n, 6) that fall on the wanted branch of the return map."""
    n = mu.size
    unit = _unit_deviators(rng, n)
    kappa = K * mu * beta / (3.0 * G)
    if kind == "elastic":
        p = -SIGMA_C * rng.uniform(0.5, 2.0, n)
        q = rng.uniform(0.0, 0.9, n) * (c - mu * p)
    elif kind == "cone":
        p = -SIGMA_C * rng.uniform(0.5, 2.0, n)
        q = (c - mu * p) * (1.0 + rng.uniform(0.05, 1.0, n))
    elif kind == "near_apex":
        # Cone return that ends at q = ρ q^tr with small ρ: close to, but not at, the apex.
        q = SIGMA_C * rng.uniform(0.2, 1.0, n)
        rho = rng.uniform(0.01, 0.05, n)
        p = (c + q * ((1.0 - rho) * (1.0 + kappa) - 1.0)) / mu
    elif kind == "apex":
        q = SIGMA_C * rng.uniform(0.0, 1.0, n)
        p = (c + q * (kappa + rng.uniform(0.1, 1.0, n))) / mu + rng.uniform(1.0, 10.0, n)
    else:
        raise AssertionError(kind)
    return np.sqrt(2.0 / 3.0) * q[:, None] * unit + p[:, None] * IDENTITY_MANDEL


def _problem(seed, kind, c_max=0.0):
    """(sigma_old, deps, mu, beta, K, G, c) whose trial state is on branch ``kind``."""
    rng = np.random.default_rng(seed)
    mu, beta, K, G, c = _materials(rng, N, c_max)
    sigma_tr = _trial_states(rng, kind, mu, beta, K, G, c)
    deps = 1.0e-3 * rng.normal(size=(N, 6))
    sigma_old = sigma_tr - np.einsum("kij,kj->ki", elastic_stiffness(K, G), deps)
    return sigma_old, deps, mu, beta, K, G, c


def _finite_difference_tangent(sigma_old, deps, mu, beta, K, G, c, h):
    """Central differences ``D_fd[k, i, j] = ∂σ_i/∂ε_j`` of the return map, (n, 6, 6)."""
    D = np.empty((deps.shape[0], 6, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = h
        plus = return_map(sigma_old, deps + e, mu, beta, K, G, c, tangent=None).stress
        minus = return_map(sigma_old, deps - e, mu, beta, K, G, c, tangent=None).stress
        D[:, :, j] = (plus - minus) / (2.0 * h)
    return D


def _relative(a, b):
    return np.linalg.norm(a - b, axis=(1, 2)) / np.linalg.norm(b, axis=(1, 2))


EXPECTED_BRANCH = {"elastic": Branch.ELASTIC, "cone": Branch.CONE, "near_apex": Branch.CONE}


@pytest.mark.parametrize("c_max", [0.0, 2.0e4])
@pytest.mark.parametrize("kind", ["elastic", "cone", "near_apex"])
def test_consistent_tangent_matches_finite_differences(kind, c_max):
    args = _problem(11 + len(kind), kind, c_max)
    res = return_map(*args, tangent="consistent")
    assert np.all(res.branch == EXPECTED_BRANCH[kind])
    D = res.tangent.matrix()
    D_fd = _finite_difference_tangent(*args, h=1.0e-9)
    assert np.max(_relative(D, D_fd)) <= 1.0e-6
    if kind != "elastic":  # index order: D[k, i, j] = ∂σ_i/∂ε_j, the transpose does not fit
        assert np.min(_relative(np.swapaxes(D, 1, 2), D_fd)) > 1.0e-5


def test_finite_differences_resolve_the_plastic_correction():
    # Guard against a vacuous check: on the cone the consistent tangent differs from D^e by far
    # more than the tolerance, and so does the continuum tangent from the consistent one.
    args = _problem(5, "cone")
    D = return_map(*args, tangent="consistent").tangent.matrix()
    D_cont = return_map(*args, tangent="continuum").tangent.matrix()
    De = elastic_stiffness(args[4], args[5])
    assert np.min(_relative(De, D)) > 1.0e-2
    assert np.min(_relative(D_cont, D)) > 1.0e-3


def test_apply_matches_matrix():
    rng = np.random.default_rng(3)
    for kind in ("elastic", "cone", "near_apex", "apex"):
        args = _problem(3, kind, c_max=1.0e4)
        for tangent in ("consistent", "continuum"):
            t = return_map(*args, tangent=tangent).tangent
            x = rng.normal(size=(N, 6))
            ref = np.einsum("kij,kj->ki", t.matrix(), x)
            assert np.allclose(t.apply(x), ref, rtol=1e-13, atol=1e-13 * np.abs(ref).max())


def test_elastic_points_have_elastic_tangent_and_trial_stress():
    args = _problem(7, "elastic")
    res = return_map(*args, tangent="consistent")
    sigma_old, deps, mu, beta, K, G, c = args
    assert np.array_equal(res.stress, elastic_trial(sigma_old, deps, K, G))
    assert np.all(res.dlambda == 0.0) and np.all(res.plastic_strain_increment == 0.0)
    for tangent in ("consistent", "continuum"):
        D = return_map(*args, tangent=tangent).tangent.matrix()
        assert np.allclose(D, elastic_stiffness(K, G), rtol=1e-14, atol=1e-14 * K.max())


@pytest.mark.parametrize("tangent", ["consistent", "continuum"])
def test_tangent_symmetric_exactly_when_mu_equals_beta(tangent):
    sigma_old, deps, mu, beta, K, G, c = _problem(8, "cone")
    D = return_map(sigma_old, deps, mu, mu, K, G, c, tangent=tangent).tangent.matrix()
    assert np.array_equal(D, np.swapaxes(D, 1, 2))
    res = return_map(sigma_old, deps, mu, beta, K, G, c, tangent=tangent)
    assert np.all(res.branch == Branch.CONE)
    D = res.tangent.matrix()
    skew = np.linalg.norm(D - np.swapaxes(D, 1, 2), axis=(1, 2)) / np.linalg.norm(D, axis=(1, 2))
    assert np.all(skew > 1.0e-3)


@pytest.mark.parametrize("c_max", [0.0, 2.0e4])
def test_cone_return_lies_on_cone_with_flow_ratio_beta(c_max):
    for kind in ("cone", "near_apex"):
        sigma_old, deps, mu, beta, K, G, c = _problem(21, kind, c_max)
        res = return_map(sigma_old, deps, mu, beta, K, G, c)
        assert np.all(res.branch == Branch.CONE)
        scale = np.abs(mu * mean_stress(res.stress)) + c + deviator_stress(res.stress)
        assert np.all(np.abs(yield_function(res.stress, mu, c)) <= 1e-12 * scale)
        dp = res.plastic_strain_increment
        assert np.allclose(deviatoric_strain(dp), res.dlambda, rtol=1e-12)
        assert np.allclose(trace(dp) / deviatoric_strain(dp), beta, rtol=1e-10, atol=1e-12)
        # σ = σ_old + D^e (Δε − Δε^p), and s stays parallel to s^tr (radial return).
        elastic = elastic_trial(sigma_old, deps - dp, K, G)
        assert np.allclose(res.stress, elastic, rtol=0, atol=1e-9 * SIGMA_C)
        s, s_tr = deviator(res.stress), deviator(elastic_trial(sigma_old, deps, K, G))
        cos = np.einsum("ki,ki->k", s, s_tr) / (norm(s) * norm(s_tr))
        assert np.allclose(cos, 1.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("c_max", [0.0, 2.0e4])
def test_apex_return(c_max):
    sigma_old, deps, mu, beta, K, G, c = _problem(31, "apex", c_max)
    res = return_map(sigma_old, deps, mu, beta, K, G, c)
    assert np.all(res.branch == Branch.APEX)
    assert np.allclose(res.stress, (c / mu)[:, None] * IDENTITY_MANDEL, rtol=1e-14, atol=1e-9)
    assert np.allclose(yield_function(res.stress, mu, c), 0.0, atol=1e-9)
    dp = res.plastic_strain_increment
    assert np.allclose(elastic_trial(sigma_old, deps - dp, K, G), res.stress, atol=1e-9 * SIGMA_C)
    assert np.allclose(res.dlambda, deviatoric_strain(dp), rtol=1e-12)
    D = res.tangent.matrix()
    assert np.allclose(D, APEX_REGULARISATION * elastic_stiffness(K, G), rtol=1e-14)


def test_apex_decision_matches_sign_of_cone_deviator():
    # Just inside / just outside the a priori apex test: the cone return gives q ≥ 0 exactly when
    # the apex is not chosen.
    rng = np.random.default_rng(41)
    mu, beta, K, G, c = _materials(rng, N, 1.0e4)
    kappa = K * mu * beta / (3.0 * G)
    q = SIGMA_C * rng.uniform(0.2, 1.0, N)
    unit = _unit_deviators(rng, N)
    for sign, expected in ((-1.0, Branch.CONE), (1.0, Branch.APEX)):
        p = (c + q * (kappa + sign * 1e-6)) / mu
        sigma = np.sqrt(2.0 / 3.0) * q[:, None] * unit + p[:, None] * IDENTITY_MANDEL
        res = return_map(sigma, np.zeros((N, 6)), mu, beta, K, G, c)
        assert np.all(res.branch == expected)
        if expected == Branch.CONE:
            assert np.all(deviator_stress(res.stress) >= 0.0)
            assert np.all(deviator_stress(res.stress) < 1e-3 * q)


def test_zero_trial_deviator_gives_no_nan():
    n = 4
    K, G = 8.0e7, 4.0e7
    mu = np.array([0.9, 0.9, 0.0, 0.9])
    beta = np.array([0.3, 0.3, 0.2, -0.2])
    c = np.array([0.0, 1.0e4, 0.0, 0.0])
    p = np.array([-SIGMA_C, 2.0e4, -SIGMA_C, 10.0])  # compression, tension beyond c/μ, μ = 0, tension
    sigma = p[:, None] * IDENTITY_MANDEL
    with np.errstate(all="raise"):
        for tangent in ("consistent", "continuum", None):
            res = return_map(sigma, np.zeros((n, 6)), mu, beta, K, G, c, tangent=tangent)
            assert list(res.branch) == [Branch.ELASTIC, Branch.APEX, Branch.ELASTIC, Branch.APEX]
            assert np.all(np.isfinite(res.stress)) and np.all(np.isfinite(res.dlambda))
            assert np.all(np.isfinite(res.plastic_strain_increment))
            if tangent is not None:
                assert np.all(np.isfinite(res.tangent.matrix()))
    assert np.allclose(res.stress[1], (1.0e4 / 0.9) * IDENTITY_MANDEL)
    assert np.allclose(res.stress[3], 0.0)


def test_zero_friction_returns_to_zero_deviator():
    # μ = 0 (isotropic start of the PIV history), c = 0: any deviator yields and goes back to q = 0.
    rng = np.random.default_rng(2)
    sigma = -SIGMA_C * IDENTITY_MANDEL + 1e4 * _unit_deviators(rng, N)
    with np.errstate(all="raise"):
        res = return_map(sigma, np.zeros((N, 6)), 0.0, 0.2, 8e7, 4e7)
    assert np.all(res.branch == Branch.CONE)
    assert np.allclose(deviator_stress(res.stress), 0.0, atol=1e-9)
    assert np.all(np.isfinite(res.tangent.matrix()))


def test_committed_stress_outside_cone_after_friction_drop():
    rng = np.random.default_rng(51)
    K, G = rng.uniform(3e7, 1e8, N), rng.uniform(2e7, 6e7, N)
    beta = rng.uniform(0.0, 0.5, N)
    old_mu = np.full(N, 1.2)
    sigma_tr = _trial_states(rng, "cone", old_mu, beta, K, G, np.zeros(N))
    committed = return_map(sigma_tr, np.zeros((N, 6)), old_mu, beta, K, G).stress
    assert np.allclose(yield_function(committed, old_mu), 0.0, atol=1e-9 * SIGMA_C)
    new_mu = np.full(N, 0.9)
    assert np.all(yield_function(committed, new_mu) > 0.0)  # outside the new cone
    res = return_map(committed, np.zeros((N, 6)), new_mu, beta, K, G)
    assert np.all(res.branch == Branch.CONE)
    assert np.allclose(yield_function(res.stress, new_mu), 0.0, atol=1e-9 * SIGMA_C)
    # With zero total strain increment, the stress change is purely plastic relaxation.
    dp = res.plastic_strain_increment
    assert np.allclose(res.stress, elastic_trial(committed, -dp, K, G), atol=1e-9 * SIGMA_C)
    assert np.allclose(trace(dp), beta * res.dlambda, rtol=1e-12, atol=1e-18)


def _triaxial(mu, beta, K, G, axial_strain, steps):
    """Homogeneous triaxial compression: ε_zz prescribed, σ_xx = σ_yy = −σ_c by Newton on ε_r."""
    sigma = -SIGMA_C * IDENTITY_MANDEL[None, :]
    eps = np.zeros((1, 6))
    history = []
    d_axial = -axial_strain / steps  # compression: negative axial strain increments
    dr = 0.0
    for _ in range(steps):
        for it in range(20):
            deps = np.array([[dr, dr, d_axial, 0.0, 0.0, 0.0]])
            res = return_map(sigma, deps, mu, beta, K, G)
            residual = res.stress[0, 0] + SIGMA_C
            if abs(residual) <= 1e-10 * SIGMA_C:
                break
            D = res.tangent.matrix()[0]
            dr -= residual / (D[0, 0] + D[0, 1])
        else:
            raise AssertionError("Newton on the lateral strain did not converge")
        assert it <= 6  # consistent tangent: quadratic convergence
        sigma, eps = res.stress, eps + deps
        history.append((eps.copy(), sigma.copy(), deps.copy(), int(res.branch[0])))
    return history


def test_triaxial_compression_reaches_limit_deviator():
    mu, beta, K, G = 0.9, 0.3, 8.0e7, 4.0e7
    history = _triaxial(mu, beta, K, G, axial_strain=0.02, steps=40)
    q_f = limit_deviator_triaxial(mu, SIGMA_C)
    assert q_f == pytest.approx(3 * 0.9 * SIGMA_C / 2.1)
    branches = [h[3] for h in history]
    assert branches[0] == Branch.ELASTIC and branches[-1] == Branch.CONE
    for eps, sigma, _, branch in history:
        assert sigma[0, 0] == pytest.approx(-SIGMA_C, rel=1e-9)
        assert sigma[0, 1] == pytest.approx(-SIGMA_C, rel=1e-9)
        if branch == Branch.ELASTIC:  # q = 3G ε_s and p − p0 = K ε_v before yield
            assert deviator_stress(sigma)[0] == pytest.approx(3 * G * deviatoric_strain(eps)[0])
            assert mean_stress(sigma)[0] + SIGMA_C == pytest.approx(K * trace(eps)[0])
        else:
            assert deviator_stress(sigma)[0] == pytest.approx(q_f, rel=1e-10)
    # At the limit the stress is stationary, so the total increment is plastic: Δε_v/Δε_s = β.
    deps = history[-1][2]
    assert trace(deps)[0] / deviatoric_strain(deps)[0] == pytest.approx(beta, rel=1e-8)
    assert trace(deps)[0] > 0.0  # dilation


def test_limit_deviator_triaxial():
    mu = np.array([0.3, 0.9, 1.5])
    q = limit_deviator_triaxial(mu, SIGMA_C)
    radial, axial = -SIGMA_C, -SIGMA_C - q
    sigma = np.zeros((3, 6))
    sigma[:, :2], sigma[:, 2] = radial, axial
    assert np.allclose(deviator_stress(sigma), q)
    assert np.allclose(yield_function(sigma, mu), 0.0, atol=1e-9)
    c = 5.0e3
    assert np.allclose(yield_function(
        sigma + np.outer((limit_deviator_triaxial(mu, SIGMA_C, c) - q), [0, 0, -1, 0, 0, 0]), mu, c
    ), 0.0, atol=1e-9)
    with pytest.raises(ValueError, match="mu >= 3"):
        limit_deviator_triaxial(3.0, SIGMA_C)


def test_continuum_tangent_tends_to_consistent_as_dlambda_vanishes():
    rng = np.random.default_rng(61)
    mu, beta, K, G, c = _materials(rng, N, 1.0e4)
    unit = _unit_deviators(rng, N)
    p = -SIGMA_C * rng.uniform(0.5, 2.0, N)
    errors = []
    for overshoot in (1e-3, 1e-6):
        q = (c - mu * p) * (1.0 + overshoot)
        sigma = np.sqrt(2.0 / 3.0) * q[:, None] * unit + p[:, None] * IDENTITY_MANDEL
        zero = np.zeros((N, 6))
        cons = return_map(sigma, zero, mu, beta, K, G, c, tangent="consistent")
        cont = return_map(sigma, zero, mu, beta, K, G, c, tangent="continuum")
        assert np.all(cons.branch == Branch.CONE)
        assert np.array_equal(cons.stress, cont.stress)
        errors.append(np.max(_relative(cont.tangent.matrix(), cons.tangent.matrix())))
    assert errors[1] < 1e-5
    assert errors[0] / errors[1] == pytest.approx(1e3, rel=1e-2)  # O(Δλ)


@pytest.mark.parametrize("tangent", ["consistent", "continuum"])
def test_tangents_satisfy_consistency(tangent):
    # ∂F/∂σ : D = 0 on the cone: a strain increment never moves the stress off the yield surface
    # to first order. For the continuum tangent this is Eq. 2.9's defining property.
    for kind in ("cone", "near_apex"):
        sigma_old, deps, mu, beta, K, G, c = _problem(71, kind, c_max=1.0e4)
        res = return_map(sigma_old, deps, mu, beta, K, G, c, tangent=tangent)
        D = res.tangent.matrix()
        g = yield_gradient(res.stress, mu)
        gD = np.einsum("ki,kij->kj", g, D)
        assert np.all(np.linalg.norm(gD, axis=1) <= 1e-12 * np.linalg.norm(D, axis=(1, 2)))


def test_continuum_tangent_is_eq_2_9():
    # D^ep = D^e − (D^e:∂Q/∂σ ⊗ ∂F/∂σ:D^e) / (∂F/∂σ : D^e : ∂Q/∂σ), built directly.
    sigma_old, deps, mu, beta, K, G, c = _problem(81, "cone", c_max=1.0e4)
    res = return_map(sigma_old, deps, mu, beta, K, G, c, tangent="continuum")
    De = elastic_stiffness(K, G)
    dF = yield_gradient(res.stress, mu)
    dQ = yield_gradient(res.stress, beta)  # Q = q + β p has the same form as F with μ → β
    DedQ = np.einsum("kij,kj->ki", De, dQ)
    dFDe = np.einsum("ki,kij->kj", dF, De)
    Dep = De - np.einsum("ki,kj->kij", DedQ, dFDe) / np.einsum("ki,ki->k", dF, DedQ)[:, None, None]
    assert np.max(_relative(res.tangent.matrix(), Dep)) < 1e-13


def test_bad_input_is_reported():
    sigma = -SIGMA_C * np.tile(IDENTITY_MANDEL, (3, 1))
    zero = np.zeros((3, 6))
    with pytest.raises(ValueError, match=r"deps of shape \(3, 6\)"):
        return_map(sigma, np.zeros((2, 6)), 0.5, 0.1, 8e7, 4e7)
    with pytest.raises(ValueError, match="sigma_old"):
        return_map(sigma[:, :3], zero, 0.5, 0.1, 8e7, 4e7)
    with pytest.raises(ValueError, match="unknown tangent"):
        return_map(sigma, zero, 0.5, 0.1, 8e7, 4e7, tangent="secant")
    with pytest.raises(ValueError, match=r"mu.*index 1"):
        return_map(sigma, zero, np.array([0.5, -0.1, 0.5]), 0.1, 8e7, 4e7)
    with pytest.raises(ValueError, match="3G"):
        return_map(sigma, zero, 1.0, -10.0, 8e7, 4e7)
    with pytest.raises(ValueError, match=r"beta as a scalar or of shape \(3,\)"):
        return_map(sigma, zero, 0.5, np.zeros(2), 8e7, 4e7)


# ---------------------------------------------------------------------------- as a material law


def test_the_law_is_the_return_map_with_its_declared_storage():
    from granular_ms.continuum.drucker_prager import DruckerPrager
    from granular_ms.continuum.law import check_update

    rng = np.random.default_rng(7)
    n, K, G = 40, 5e7, 3e7
    mu, beta = rng.uniform(0.5, 1.2, n), rng.uniform(0.0, 0.4, n)
    sigma = np.tile(-SIGMA_C * IDENTITY_MANDEL, (n, 1))
    deps = rng.normal(scale=2e-3, size=(n, 6))
    law = DruckerPrager(K, G, "consistent")
    state = {"stress": sigma, "strain": np.zeros((n, 6)), **law.initial_state(n)}
    assert set(state) == {"stress", "strain", "plastic_strain"} and state["plastic_strain"].shape == (n, 6)
    before = {k: v.copy() for k, v in state.items()}
    stress, tangent, new = law.update(state, deps, {"mu": mu, "beta": beta})
    check_update(law, n, stress, tangent, new)
    ref = return_map(sigma, deps, mu, beta, K, G)
    assert np.array_equal(stress, ref.stress)
    assert np.array_equal(new["plastic_strain"], ref.plastic_strain_increment)
    assert tangent.shape == (n, law.tangent_size) == (n, 11)
    t = ref.tangent
    assert np.array_equal(tangent[:, :5], np.column_stack([t.a, t.b, t.c_nd, t.c_dn, t.d]))
    assert np.array_equal(tangent[:, 5:], t.n)
    assert all(np.array_equal(state[k], before[k]) for k in state)  # arguments unchanged
    assert "3G + K mu beta > 0" in law.problem({"mu": mu, "beta": np.full(n, -10.0)}, "provider 'x'", 3)
    assert "NaN mu" in law.problem({"mu": np.full(n, np.nan), "beta": beta}, "provider 'x'", 3)
    assert law.problem({"mu": mu, "beta": beta}, "provider 'x'", 3) is None
    with pytest.raises(ValueError, match="state variable 'plastic_strain' of shape"):
        check_update(law, n, stress, tangent, {})
    with pytest.raises(ValueError, match="tangent of shape"):
        check_update(law, n, stress, tangent[:, :6], new)
