"""The friction of a band that forms before the peak (granular_ms.dic.band_hardening) and the slip
band law that takes it: checked against the slip plane's closed form, the triaxial stress's
traction, and the plane's own return map."""

import numpy as np
import pytest

from granular_ms import tensors
from granular_ms.continuum.plane_slip import BandSlip, dilation_ratio, return_map, slip_friction
from granular_ms.dic.band_hardening import HardeningBand, flow_friction

MU_CV = 1.45
NORMALS = [np.array([0.765, 0.441, 0.469]), np.array([np.sin(0.9), 0.0, np.cos(0.9)]),
           np.array([-0.3, 0.8, 0.52])]


def _unit(v):
    return np.asarray(v, float) / np.linalg.norm(v)


@pytest.mark.parametrize("normal", NORMALS)
@pytest.mark.parametrize("beta", [-0.2, 0.0, 0.05, 0.3])
def test_a_slip_increment_gives_the_slip_planes_friction(normal, beta):
    """The Drucker–Prager stress flowing as sym(s ⊗ n) + δ(β) n ⊗ n carries the plane's μ_p(μ, β)."""
    n = _unit(normal)
    s = _unit(np.cross(n, [0.2, 0.3, 1.0]))
    increment = 0.01 * (0.5 * (np.outer(s, n) + np.outer(n, s)) + dilation_ratio(beta) * np.outer(n, n))
    assert tensors.volumetric_strain(increment) / tensors.deviatoric_strain(increment) == pytest.approx(beta)
    mu = MU_CV + beta
    assert flow_friction(mu, increment, n) == pytest.approx(float(slip_friction(mu, beta)), rel=1e-12)


@pytest.mark.parametrize("theta", [0.6, 62 * np.pi / 180, 1.2])
@pytest.mark.parametrize("beta", [-0.03, 0.17])
def test_a_homogeneous_increment_gives_the_triaxial_stress_traction(theta, beta):
    """Triaxial compression flowing at β lies on the cone, q = 3μσ_c/(3 − μ): on a plane whose
    normal makes θ with the axis, |τ|/(−σ_n) = q sinθ cosθ / (σ_c + q cos²θ)."""
    mu, confining = MU_CV + beta, 2e5
    increment = 0.002 * (np.diag([0.5, 0.5, -1.0]) + beta * np.eye(3) / 3.0)
    q = 3.0 * mu * confining / (3.0 - mu)
    expected = q * np.sin(theta) * np.cos(theta) / (confining + q * np.cos(theta) ** 2)
    for azimuth in (0.0, 1.1):
        n = np.array([np.sin(theta) * np.cos(azimuth), np.sin(theta) * np.sin(azimuth), np.cos(theta)])
        assert flow_friction(mu, increment, n) == pytest.approx(expected, rel=1e-12)
        # the sense of the normal and the increment's size do not matter
        assert flow_friction(mu, 7.0 * increment, -n) == pytest.approx(expected, rel=1e-12)


def test_flow_friction_refuses_what_has_no_answer():
    with pytest.raises(ValueError, match="shear"):
        flow_friction(1.5, 1e-3 * np.eye(3), NORMALS[0])
    with pytest.raises(ValueError, match="mu > 0"):
        flow_friction(0.0, np.diag([0.5, 0.5, -1.0]), NORMALS[0])
    # triaxial extension at a high μ: the plane across the axis is in tension
    with pytest.raises(ValueError, match="compressive"):
        flow_friction(2.9, np.diag([-0.5, -0.5, 1.0]), np.array([0.0, 0.0, 1.0]))


def test_the_friction_is_linear_in_gamma_between_the_knots_and_held_beyond():
    h = HardeningBand(np.array([4, 5, 6]), np.array([0.05, 0.07, 0.09]), np.array([0.75, 0.83, 0.88]))
    assert (h.first_stage, h.last_stage) == (5, 6)
    got = h.friction_at(np.array([0.0, 0.05, 0.06, 0.08, 0.2]))
    assert got == pytest.approx([0.75, 0.75, 0.79, 0.855, 0.88], rel=1e-12)
    assert h.to_dict() == {"stages": [4, 5, 6], "gamma": [0.05, 0.07, 0.09], "friction": [0.75, 0.83, 0.88]}


def _slipping_state(n_points):
    """Points at q = 450 kPa under 200 kPa and a step of axial shortening that takes the
    traction ratio on the 62° plane from 0.62 to about 0.9 if elastic."""
    sigma = np.tile(tensors.to_mandel(np.diag([-2e5, -2e5, -6.5e5])), (n_points, 1))
    deps = np.tile(tensors.to_mandel(np.diag([1e-2, 1e-2, -4e-2])), (n_points, 1))
    return {"stress": sigma, "plastic_strain": np.zeros((n_points, 6))}, deps


def test_the_band_law_slips_at_the_friction_it_is_given():
    """With ``friction`` set, the band points return on the plane of that friction (the plane's
    own return map, to round-off); unset, on μ_p(μ, β); a friction of the wrong size is refused."""
    K, G = 6.667e6, 4e6
    normal = _unit(NORMALS[0])
    points = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    law = BandSlip(K, G, lambda x: x[:, 0] > 0.5, normal)
    law.bind(points)
    state, deps = _slipping_state(3)
    mu, beta = np.full(3, 1.47), np.full(3, 0.02)
    params = {"mu": mu, "beta": beta}

    free, _, _ = law.update(state, deps, params)
    own = return_map(state["stress"][1:], deps[1:], normal, slip_friction(mu[1:], beta[1:]),
                     dilation_ratio(beta[1:]), K, G)[0]
    assert np.allclose(free[1:], own, rtol=0, atol=1e-9)

    law.friction = np.array([0.70, 0.78])
    given, _, new_state = law.update(state, deps, params)
    ref = return_map(state["stress"][1:], deps[1:], normal, law.friction, dilation_ratio(beta[1:]), K, G)
    assert np.allclose(given[1:], ref[0], rtol=0, atol=1e-9)
    assert np.allclose(given[0], free[0], rtol=0, atol=0)  # the ordinary point is untouched
    # the returned stress sits on the plane of each given friction
    sig = tensors.from_mandel(given[1:])
    t = sig @ normal
    s_n = t @ normal
    tau = np.linalg.norm(t - s_n[:, None] * normal, axis=1)
    assert tau / -s_n == pytest.approx(law.friction, rel=1e-9)
    assert np.any(new_state["plastic_strain"][1:] != 0.0)

    law.friction = np.array([0.7])
    with pytest.raises(ValueError, match="friction for 1 band points, found 2"):
        law.update(state, deps, params)


def test_the_band_laws_passes_move_the_friction_to_its_end_of_step_value():
    """After a converged step (here one update), each of the fixed number of passes moves
    ``friction`` halfway to the hardening's value at the step's increment; without
    ``hardening`` there is no pass, and a rank without band points passes as often."""
    from granular_ms.continuum import plane_slip

    K, G = 6.667e6, 4e6
    normal = _unit(NORMALS[0])
    points = np.array([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    law = BandSlip(K, G, lambda x: x[:, 0] > 0.5, normal)
    law.bind(points)
    state, deps = _slipping_state(2)
    params = {"mu": np.full(2, 1.47), "beta": np.full(2, 0.02)}
    law.friction = np.array([0.70, 0.72])
    law.update(state, deps, params)
    assert list(law.relaxations()) == []  # no hardening: no pass

    def hardening(d):
        return 0.75 + 0.5 * tensors.deviatoric_strain(d)

    target = hardening(deps)
    law.hardening = hardening
    law.update(state, deps, params)  # the step solved with the hardening set, as the workflow does
    gaps = [np.abs(target - law.friction).max()]
    for label in law.relaxations():
        assert label == "band friction moved halfway to its end-of-step value"
        law.update(state, deps, params)  # the step solved again
        gaps.append(np.abs(target - law.friction).max())
    assert len(gaps) == plane_slip.HARDENING_PASSES + 1
    assert gaps[1:] == pytest.approx([g / 2 for g in gaps[:-1]], rel=1e-12)

    empty = BandSlip(K, G, lambda x: x[:, 0] > 5.0, normal)  # this rank holds no band point
    empty.bind(points)
    empty.friction, empty.hardening = np.zeros(0), hardening
    empty.update(state, deps, params)
    assert len(list(empty.relaxations())) == plane_slip.HARDENING_PASSES
