"""The slip-plane law (granular_ms.continuum.plane_slip) against analytic single-point results,
its tangent against finite differences, and a homogeneous triaxial of a specimen that is all
band: it must slip at the slab limit of docs/dic-calibration.md §7 (granular_ms.dic.slab)."""

import numpy as np
import pytest

from granular_ms.continuum import plane_slip as ps
from granular_ms.dic.slab import slab_q
from granular_ms.tensors import deviatoric_strain, from_mandel, to_mandel, volumetric_strain

G, NU = 2.6e6, 0.3
K = 2.0 * G * (1 + NU) / (3 * (1 - 2 * NU))
SIGMA_C = 100e3
DIP = np.radians(65.0)
N = np.array([np.sin(DIP), 0.0, np.cos(DIP)])  # band normal
M = np.array([np.cos(DIP), 0.0, -np.sin(DIP)])  # down the dip


def traction(sigma, n=N):
    t = from_mandel(sigma) @ n
    sn = t @ n
    return sn, t - sn * n


def shear(gamma):
    """Simple shear on the plane: ε = γ sym(m ⊗ n)."""
    return to_mandel(gamma * 0.5 * (np.outer(M, N) + np.outer(N, M)))


@pytest.mark.parametrize("beta", [0.0, 0.1, 0.33, -0.05])
def test_dilation_ratio_gives_beta_and_the_flow_has_no_in_plane_part(beta):
    delta = ps.dilation_ratio(beta)
    flow = ps.sym_dyad(M[None], N[None]) + delta * ps.sym_dyad(N[None], N[None])
    assert volumetric_strain(flow)[0] / deviatoric_strain(flow)[0] == pytest.approx(beta, abs=1e-14)
    t = from_mandel(flow)[0]
    y = np.cross(N, M)
    for a, b in ((M, M), (y, y), (M, y)):
        assert a @ t @ b == pytest.approx(0.0, abs=1e-15)
    assert ps.dilation_ratio(0.0) == 0.0


@pytest.mark.parametrize("mu, beta", [(1.5, 0.0), (1.53, 0.03), (1.82, 0.32), (1.4, -0.05)])
def test_slip_friction_is_the_slab_limit(mu, beta):
    assert ps.slip_friction(mu, 0.0) == pytest.approx(mu / np.sqrt(3.0), rel=1e-15)
    mu_p = ps.slip_friction(mu, beta)
    # a plane of dip α under the homogeneous outer state slips at the slab limit q_slab
    for dip in (55.0, 60.0, 65.0, 70.0):
        a = np.radians(dip)
        q = SIGMA_C / (np.sin(a) * np.cos(a) / mu_p - np.cos(a) ** 2)
        assert q == pytest.approx(slab_q(mu, beta, dip, SIGMA_C), rel=1e-12)


@pytest.mark.parametrize("beta", [0.0, 0.1, -0.05])
def test_simple_shear_reaches_the_plane_friction_and_flows_at_beta(beta):
    mu = 1.5 + beta
    mu_p, delta = ps.slip_friction(mu, beta), ps.dilation_ratio(beta)
    sigma = np.tile(-SIGMA_C * np.array([1.0, 1.0, 1.0, 0, 0, 0]), (1, 1))
    total_p = np.zeros((1, 6))
    branches = []
    for _ in range(40):
        sigma, dlam, branch, dp, _ = ps.return_map(sigma, shear(0.004)[None], N, mu_p, delta, K, G)
        total_p += dp
        branches.append(int(branch[0]))
    assert branches[0] == ps.ELASTIC and branches[-1] == ps.SLIP
    sn, tau = traction(sigma[0])
    assert np.linalg.norm(tau) == pytest.approx(-mu_p * sn, rel=1e-12)
    assert tau @ M > 0 and np.linalg.norm(tau - (tau @ M) * M) < 1e-9 * SIGMA_C  # down the dip
    # the last increment: the flow direction and its dilatancy
    expected = ps.sym_dyad(M[None], N[None]) + delta * ps.sym_dyad(N[None], N[None])
    assert dp[0] == pytest.approx(dlam[0] * expected[0], abs=1e-15)
    assert volumetric_strain(dp)[0] / deviatoric_strain(dp)[0] == pytest.approx(beta, abs=1e-12)
    # σ_n moves by −δ M Δλ per increment (dilation against the elastic surroundings)
    assert volumetric_strain(total_p)[0] == pytest.approx(beta * deviatoric_strain(total_p)[0], abs=1e-12)


def test_simple_shear_with_zero_dilation_holds_the_normal_stress():
    mu_p = ps.slip_friction(1.5, 0.0)
    sigma = np.tile(-SIGMA_C * np.array([1.0, 1.0, 1.0, 0, 0, 0]), (1, 1))
    sigma, _, branch, _, _ = ps.return_map(sigma, shear(0.2)[None], N, mu_p, 0.0, K, G)
    sn, tau = traction(sigma[0])
    assert branch[0] == ps.SLIP
    assert sn == pytest.approx(-SIGMA_C, rel=1e-12)
    assert np.linalg.norm(tau) == pytest.approx(mu_p * SIGMA_C, rel=1e-12)


def _fd_tangent(sigma, deps, mu_p, delta, h=1e-8, viscosity=0.0):
    out = np.zeros((6, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = h
        plus = ps.return_map(sigma, deps + e, N, mu_p, delta, K, G, tangent=False, viscosity=viscosity)[0]
        minus = ps.return_map(sigma, deps - e, N, mu_p, delta, K, G, tangent=False, viscosity=viscosity)[0]
        out[:, j] = (plus - minus)[0] / (2 * h)
    return out


@pytest.mark.parametrize("viscosity", [0.0, 0.1 * G])
@pytest.mark.parametrize("beta", [0.0, 0.1, -0.05, 0.3])
def test_consistent_tangent_matches_finite_differences(beta, viscosity):
    rng = np.random.default_rng(7)
    mu = 1.5 + beta
    mu_p, delta = ps.slip_friction(mu, beta), ps.dilation_ratio(beta)
    sigma = to_mandel(np.diag([-SIGMA_C, -SIGMA_C, -3 * SIGMA_C]))[None]
    for _ in range(3):
        deps = (shear(0.1) + to_mandel(rng.normal(size=(3, 3)) * 2e-3))[None]
        _, _, branch, _, D = ps.return_map(sigma, deps, N, mu_p, delta, K, G, viscosity=viscosity)
        assert branch[0] == ps.SLIP
        fd = _fd_tangent(sigma, deps, mu_p, delta, viscosity=viscosity)
        assert np.abs(fd - D[0]).max() < 1e-6 * np.abs(D[0]).max()


@pytest.mark.parametrize("beta", [0.0, 0.1])
def test_viscosity_leaves_an_overstress_of_eta_dlambda(beta):
    """With η the step ends at f = η Δλ; the slip is the rate-independent one times H / (H + η)."""
    mu_p, delta = ps.slip_friction(1.5 + beta, beta), ps.dilation_ratio(beta)
    sigma = np.tile(-SIGMA_C * np.array([1.0, 1.0, 1.0, 0, 0, 0]), (1, 1))
    eta = 0.1 * G
    free = ps.return_map(sigma, shear(0.2)[None], N, mu_p, delta, K, G)
    s, dlam, branch, _, _ = ps.return_map(sigma, shear(0.2)[None], N, mu_p, delta, K, G, viscosity=eta)
    assert branch[0] == ps.SLIP
    sn, tau = traction(s[0])
    assert np.linalg.norm(tau) + mu_p * sn == pytest.approx(eta * dlam[0], rel=1e-10)
    H = G + mu_p * delta * (K + 4 * G / 3)
    assert dlam[0] == pytest.approx(free[1][0] * H / (H + eta), rel=1e-12)
    with pytest.raises(ValueError, match="viscosity"):
        ps.return_map(sigma, shear(0.2)[None], N, mu_p, delta, K, G, viscosity=-1.0)


def test_apex_makes_the_plane_traction_free_with_its_exact_tangent():
    sigma = to_mandel(np.diag([-SIGMA_C, -SIGMA_C, -3 * SIGMA_C]))[None]
    mu_p, delta = ps.slip_friction(1.6, 0.1), ps.dilation_ratio(0.1)
    deps = (to_mandel(0.1 * np.outer(N, N)) + shear(0.01))[None]  # the plane opens
    s, _, branch, dp, D = ps.return_map(sigma, deps, N, mu_p, delta, K, G, apex_regularisation=0.0)
    assert branch[0] == ps.APEX
    sn, tau = traction(s[0])
    assert abs(sn) < 1e-9 * SIGMA_C and np.linalg.norm(tau) < 1e-9 * SIGMA_C
    # the plastic strain is a jump sym(j ⊗ n): nothing in the plane
    y = np.cross(N, M)
    t = from_mandel(dp)[0]
    for a, b in ((M, M), (y, y), (M, y)):
        assert a @ t @ b == pytest.approx(0.0, abs=1e-15)
    assert np.abs(_fd_tangent(sigma, deps, mu_p, delta, h=1e-7) - D[0]).max() < 1e-6 * np.abs(D[0]).max()
    assert np.abs(D[0] @ to_mandel(np.outer(N, M) + np.outer(M, N))).max() < 1e-6 * G  # slip is free


def test_viscous_apex_keeps_the_share_of_its_trial_traction_with_its_exact_tangent():
    sigma = to_mandel(np.diag([-SIGMA_C, -SIGMA_C, -3 * SIGMA_C]))[None]
    mu_p, delta = ps.slip_friction(1.6, 0.1), ps.dilation_ratio(0.1)
    deps = (to_mandel(0.1 * np.outer(N, N)) + shear(0.01))[None]  # the plane opens
    eta = 0.1 * G
    trial = _elastic_trial(sigma, deps)
    s, _, branch, _, D = ps.return_map(sigma, deps, N, mu_p, delta, K, G, apex_regularisation=0.0, viscosity=eta)
    assert branch[0] == ps.APEX
    H = G + mu_p * delta * (K + 4 * G / 3)
    keep = eta / (H + eta)
    sn, tau = traction(s[0])
    sn_tr, tau_tr = traction(trial[0])
    assert sn == pytest.approx(keep * sn_tr, rel=1e-10)
    assert np.allclose(tau, keep * tau_tr, rtol=1e-10, atol=1e-9 * SIGMA_C)
    fd = _fd_tangent(sigma, deps, mu_p, delta, h=1e-7, viscosity=eta)
    assert np.abs(fd - D[0]).max() < 1e-6 * np.abs(D[0]).max()


def _elastic_trial(sigma, deps):
    from granular_ms.continuum.drucker_prager import elastic_stiffness

    return sigma + np.einsum("ij,kj->ki", elastic_stiffness(K, G), deps)


def test_elastic_step_gives_the_elastic_stiffness():
    from granular_ms.continuum.drucker_prager import elastic_stiffness

    sigma = to_mandel(np.diag([-SIGMA_C] * 3))[None]
    s, dlam, branch, dp, D = ps.return_map(sigma, shear(1e-4)[None], N, 0.9, 0.0, K, G)
    assert branch[0] == ps.ELASTIC and dlam[0] == 0.0 and not dp.any()
    assert D[0] == pytest.approx(elastic_stiffness(K, G), rel=1e-15)


def test_band_law_is_drucker_prager_away_from_the_band_and_before_it_forms():
    from granular_ms.continuum.drucker_prager import DruckerPrager

    rng = np.random.default_rng(3)
    n = 12
    points = rng.uniform(-1, 1, size=(n, 3))
    law = ps.BandSlip(K, G, lambda x: x[:, 0] > 0, N, active=False)
    law.bind(points)
    dp = DruckerPrager(K, G)
    state = {"stress": np.tile(to_mandel(np.diag([-SIGMA_C] * 3)), (n, 1)), "strain": np.zeros((n, 6)),
             "plastic_strain": np.zeros((n, 6))}
    deps = np.tile(to_mandel(np.diag([0.01, 0.01, -0.05])) + shear(0.05), (n, 1))
    params = {"mu": np.full(n, 1.5), "beta": np.full(n, 0.05)}
    s_dp, t_dp, v_dp = dp.update(state, deps, params)
    s_off, t_off, v_off = law.update(state, deps, params)
    assert s_off == pytest.approx(s_dp, rel=1e-14)
    law.active = True
    s_on, t_on, v_on = law.update(state, deps, params)
    band = points[:, 0] > 0
    assert s_on[~band] == pytest.approx(s_dp[~band], rel=1e-14)
    s_ps, *_ = ps.return_map(state["stress"][band], deps[band], N, ps.slip_friction(1.5, 0.05),
                             ps.dilation_ratio(0.05), K, G)
    assert s_on[band] == pytest.approx(s_ps, rel=1e-14)
    assert law.problem(params, "test", 1) is None
    assert "slip plane" in law.problem({"mu": np.full(n, 2.5), "beta": np.full(n, 1.0)}, "test", 1)


@pytest.mark.mpi
def test_homogeneous_band_specimen_slips_at_the_slab_limit():
    """A cylinder whose every point is band, on the plane of dip 65°: homogeneous triaxial
    compression under smooth platens reaches q_slab = σ_c / (sin α cos α / μ_p − cos²α)."""
    from mpi4py import MPI

    from granular_ms.continuum import meshes
    from granular_ms.continuum.triaxial import TriaxialSolver
    from granular_ms.providers.constant import ConstantField
    from granular_ms.settings import Loading, Material

    comm = MPI.COMM_WORLD
    mu, beta = 1.5, 0.02
    tagged = meshes.cylinder(comm, 0.011, 0.022, size=0.006, cell="hexahedron")
    law = ps.BandSlip(K, G, lambda x: np.ones(len(x), bool), N)
    solver = TriaxialSolver(tagged, Material(G, NU), Loading(SIGMA_C, 0.08, 8), ConstantField(mu, beta), law=law)
    try:
        records = solver.run()
    finally:
        solver.close()
    expected = slab_q(mu, beta, 65.0, SIGMA_C)
    assert records[-1].q == pytest.approx(expected, rel=1e-6)
    assert records[-2].q == pytest.approx(expected, rel=1e-6)
    assert max(r.newton_iterations for r in records[1:]) <= 4


@pytest.mark.mpi
def test_relaxed_steps_drop_the_overstress_and_keep_the_slab_limit():
    """The same specimen with an overstress modulus η: solved as it is, it carries more than
    the slab limit (the overstress η Δλ of every step); each converged step solved again
    rate-independent (``relax=(0,)``) carries the slab limit again, and the law keeps its η."""
    from mpi4py import MPI

    from granular_ms.continuum import meshes
    from granular_ms.continuum.triaxial import TriaxialSolver
    from granular_ms.providers.constant import ConstantField
    from granular_ms.settings import Loading, Material

    comm = MPI.COMM_WORLD
    mu, beta = 1.5, 0.02
    tagged = meshes.cylinder(comm, 0.011, 0.022, size=0.006, cell="hexahedron")
    expected = slab_q(mu, beta, 65.0, SIGMA_C)
    final = {}
    for relax in ((), (0.0,)):
        law = ps.BandSlip(K, G, lambda x: np.ones(len(x), bool), N, viscosity=0.1 * G, relax=relax)
        solver = TriaxialSolver(tagged, Material(G, NU), Loading(SIGMA_C, 0.08, 8), ConstantField(mu, beta),
                                law=law)
        try:
            final[relax] = solver.run()[-1].q
        finally:
            solver.close()
        assert law.viscosity == 0.1 * G
    assert final[()] > 1.01 * expected
    assert final[(0.0,)] == pytest.approx(expected, rel=1e-6)


def test_relaxations_step_the_viscosity_down_and_restore_it():
    law = ps.BandSlip(K, G, lambda x: np.ones(len(x), bool), N, viscosity=1e5, relax=(0.5, 0.0))
    settings = law.relaxations()
    assert next(settings) == "viscosity 5e+04 Pa" and law.viscosity == 5e4
    assert next(settings) and law.viscosity == 0.0
    settings.close()
    assert law.viscosity == 1e5
    law.active = False  # before the band forms there is nothing to relax
    assert list(law.relaxations()) == []
    for bad in ((0.1, 0.3), (1.0,), (-0.1,)):
        with pytest.raises(ValueError, match="relax"):
            ps.BandSlip(K, G, lambda x: x, N, viscosity=1e5, relax=bad)
