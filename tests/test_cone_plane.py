"""The cone and the slip plane at one point (granular_ms.continuum.cone_plane): each alone is
its single-surface return exactly; both at once end on both surfaces with a plastic strain of
the two flow rules and the tangent of finite differences; a specimen that is all band, with
both mechanisms of the same μ, β, flows at the homogeneous Drucker–Prager limit, below the
plane's slab limit."""

import numpy as np
import pytest

from granular_ms.continuum import cone_plane as cp
from granular_ms.continuum import plane_slip as ps
from granular_ms.continuum.drucker_prager import return_map as dp_return_map
from granular_ms.continuum.drucker_prager import yield_function
from granular_ms.dic.slab import slab_q
from granular_ms.tensors import IDENTITY_MANDEL, from_mandel, to_mandel

G, NU = 2.6e6, 0.3
K = 2.0 * G * (1 + NU) / (3 * (1 - 2 * NU))
SIGMA_C = 100e3
DIP = np.radians(65.0)
N = np.array([np.sin(DIP), 0.0, np.cos(DIP)])


def _states(n, seed):
    """Triaxial states near yield and strain increments of random direction, mostly axial."""
    rng = np.random.default_rng(seed)
    sigma = np.tile(-SIGMA_C * IDENTITY_MANDEL, (n, 1))
    sigma[:, 2] -= rng.uniform(1e5, 3.5e5, n)
    deps = rng.normal(0.0, 1e-3, (n, 6))
    deps[:, 2] -= rng.uniform(0.0, 1e-2, n)
    return rng, sigma, deps


def _yields(stress, mu_c, mu_p):
    f_c = yield_function(stress, mu_c)
    t = np.einsum("kij,j->ki", from_mandel(stress), N)
    sn = t @ N
    f_p = np.linalg.norm(t - sn[:, None] * N, axis=1) + mu_p * sn
    return f_c, f_p


def test_cone_alone_is_drucker_prager_and_plane_alone_is_the_plane_law():
    rng, sigma, deps = _states(400, 1)
    mu, beta = rng.uniform(1.2, 1.6, 400), rng.uniform(-0.05, 0.3, 400)
    # a plane that never slips: the cone's return
    s, dp, branch, D = cp.return_map(sigma, deps, N, mu, beta, 50.0, 0.0, K, G)
    ref = dp_return_map(sigma, deps, mu, beta, K, G)
    assert set(np.unique(branch)) == {cp.ELASTIC, cp.CONE}
    assert s == pytest.approx(ref.stress, rel=1e-14, abs=1e-9)
    assert dp == pytest.approx(ref.plastic_strain_increment, rel=1e-14, abs=1e-20)
    assert D == pytest.approx(ref.tangent.matrix(), rel=1e-14, abs=1e-6)
    # a cone that never yields: the plane's return
    mu_p, delta = rng.uniform(0.3, 0.8, 400), ps.dilation_ratio(beta)
    s, dp, branch, D = cp.return_map(sigma, deps, N, 2.9, 0.0, mu_p, delta, K, G)
    s_p, _, b_p, dp_p, D_p = ps.return_map(sigma, deps, N, mu_p, delta, K, G)
    assert (branch == cp.PLANE).sum() == (b_p != ps.ELASTIC).sum() > 100
    assert s == pytest.approx(s_p, rel=1e-14, abs=1e-9)
    assert dp == pytest.approx(dp_p, rel=1e-14, abs=1e-20)
    assert D == pytest.approx(D_p, rel=1e-14, abs=1e-6)


@pytest.mark.parametrize("viscosity", [0.0, 0.1 * G])
def test_both_end_on_both_surfaces_with_both_flow_rules_and_the_consistent_tangent(viscosity):
    n = 2000
    rng, sigma, deps = _states(n, 2)
    mu_c, beta_c = rng.uniform(1.3, 1.7, n), rng.uniform(-0.1, 0.3, n)
    mu_p, delta = rng.uniform(0.4, 0.9, n), ps.dilation_ratio(rng.uniform(-0.05, 0.1, n))
    s, dp, branch, D = cp.return_map(sigma, deps, N, mu_c, beta_c, mu_p, delta, K, G, viscosity=viscosity)
    both = branch == cp.BOTH
    assert both.sum() > 20 and (branch == cp.CONE).any() and (branch == cp.PLANE).any()
    f_c, f_p = _yields(s, mu_c, mu_p)
    scale = np.linalg.norm(s, axis=1)
    assert np.abs(f_c[both]).max() <= 1e-9 * scale[both].max()
    # the plastic strain is λ_c r_c + λ_p r_p at the final stress, both multipliers ≥ 0
    tr = s[:, :3].sum(axis=1)
    dev = s - (tr / 3.0)[:, None] * IDENTITY_MANDEL
    r_c = np.sqrt(1.5) * dev / np.linalg.norm(dev, axis=1)[:, None] + (beta_c / 3.0)[:, None] * IDENTITY_MANDEL
    t = np.einsum("kij,j->ki", from_mandel(s), N)
    tau = t - (t @ N)[:, None] * N
    slip = tau / np.linalg.norm(tau, axis=1)[:, None]
    r_p = ps.sym_dyad(slip, np.tile(N, (n, 1))) + delta[:, None] * ps.sym_dyad(np.tile(N, (n, 1)), np.tile(N, (n, 1)))
    for k in np.flatnonzero(both):
        lam, res, *_ = np.linalg.lstsq(np.column_stack([r_c[k], r_p[k]]), dp[k], rcond=None)
        assert np.linalg.norm(np.column_stack([r_c[k], r_p[k]]) @ lam - dp[k]) <= 1e-9 * np.linalg.norm(dp[k])
        assert lam.min() >= 0.0
        # the plane carries its overstress η Δλ_p
        assert f_p[k] == pytest.approx(viscosity * lam[1], abs=1e-9 * scale[k])
    h = 1e-8
    for j in range(6):
        plus, minus = deps.copy(), deps.copy()
        plus[:, j] += h
        minus[:, j] -= h
        fd = (cp.return_map(sigma, plus, N, mu_c, beta_c, mu_p, delta, K, G, viscosity=viscosity)[0]
              - cp.return_map(sigma, minus, N, mu_c, beta_c, mu_p, delta, K, G, viscosity=viscosity)[0]) / (2 * h)
        assert np.abs(fd[both] - D[both][:, :, j]).max() <= 1e-6 * G


def test_band_law_with_the_cone_gives_its_band_points_both_mechanisms_of_their_pivs():
    n = 8
    points = np.random.default_rng(4).uniform(-1, 1, size=(n, 3))
    law = ps.BandSlip(K, G, lambda x: x[:, 0] > 0, N, cone=True)
    law.bind(points)
    assert law.describe()["cone"] is True
    state = {"stress": np.tile(to_mandel(np.diag([-SIGMA_C] * 3)), (n, 1)), "strain": np.zeros((n, 6)),
             "plastic_strain": np.zeros((n, 6))}
    deps = np.tile(to_mandel(np.diag([0.02, 0.02, -0.04])), (n, 1))
    params = {"mu": np.full(n, 1.5), "beta": np.full(n, 0.02)}
    stress, _, _ = law.update(state, deps, params)
    band = points[:, 0] > 0
    ref, _, branch, _ = cp.return_map(state["stress"][band], deps[band], N, 1.5, 0.02,
                                      ps.slip_friction(1.5, 0.02), ps.dilation_ratio(0.02), K, G)
    assert stress[band] == pytest.approx(ref, rel=1e-14)
    assert np.all(branch == cp.CONE)


@pytest.mark.mpi
def test_all_band_specimen_with_the_cone_flows_at_the_homogeneous_limit():
    """Homogeneous triaxial compression of a cylinder that is all band, cone and plane of
    μ = 1.5, β = 0.02: the plane alone slips at the slab limit (388 kPa at a dip of 65°), the
    cone yields first, at 3μσ_c/(3 − μ) = 300 kPa, and the specimen carries that."""
    from mpi4py import MPI

    from granular_ms.continuum import meshes
    from granular_ms.continuum.triaxial import TriaxialSolver
    from granular_ms.providers.constant import ConstantField
    from granular_ms.settings import Loading, Material

    mu, beta = 1.5, 0.02
    tagged = meshes.cylinder(MPI.COMM_WORLD, 0.011, 0.022, size=0.006, cell="hexahedron")
    law = ps.BandSlip(K, G, lambda x: np.ones(len(x), bool), N, cone=True)
    solver = TriaxialSolver(tagged, Material(G, NU), Loading(SIGMA_C, 0.08, 8), ConstantField(mu, beta), law=law)
    try:
        records = solver.run()
    finally:
        solver.close()
    expected = 3.0 * mu * SIGMA_C / (3.0 - mu)
    assert expected < 0.8 * slab_q(mu, beta, 65.0, SIGMA_C)
    assert records[-1].q == pytest.approx(expected, rel=1e-6)
    assert records[-2].q == pytest.approx(expected, rel=1e-6)
    # the stress no longer changes: the last step's flow is the cone's, Δε_v / Δε_s = β
    last, before = records[-1], records[-2]
    assert (last.eps_v - before.eps_v) / (last.eps_s - before.eps_s) == pytest.approx(beta, rel=1e-5)
    assert max(r.newton_iterations for r in records[1:]) <= 6
