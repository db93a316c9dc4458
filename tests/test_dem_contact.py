"""Contact law of the built-in DEM against closed-form answers.

- Two-sphere normal impact: restitution e = exp(-πζ/sqrt(1-ζ²)) and duration
  π / (ω0 sqrt(1-ζ²)) of the linear spring-dashpot.
- Tangential loading: elastic sticking below μ_p F_n, sliding at μ_p F_n, elastic unloading.
- A loaded contact moved rigidly (tilt, twist, both) keeps the magnitude of its tangential force
  and the force turns with the contact.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from granular_ms.dem.engine import Engine
from granular_ms.dem.params import ContactParameters, andrade2011

RHO = 2650.0


def _impact(r1, r2, zeta, v0=0.05, steps_per_contact=2000):
    c = ContactParameters(kn=2.0e5, kt=2.0e5, mu=0.5, zeta_n=zeta, zeta_t=zeta)
    m1, m2 = (RHO * 4 / 3 * math.pi * r ** 3 for r in (r1, r2))
    meff = m1 * m2 / (m1 + m2)
    w0 = math.sqrt(c.kn / meff)
    tc = math.pi / (w0 * math.sqrt(1 - zeta ** 2))
    dt = tc / steps_per_contact
    gap0 = 0.5 * v0 * dt * 10  # touch after ~10 steps
    e = Engine([[0.0, 0.0, 0.0], [r1 + r2 + gap0, 0.0, 0.0]], [r1, r2], c, RHO, dt, skin=0.2 * r1)
    e.vel[0, 0] = v0 * m2 / (m1 + m2)  # centre of mass at rest
    e.vel[1, 0] = -v0 * m1 / (m1 + m2)
    rs = r1 + r2
    prev_gap = gap0
    t_in = t_out = None
    for _ in range(3 * steps_per_contact):
        e.run(1)
        gap = e.pos[1, 0] - e.pos[0, 0] - rs
        t = e.time
        if t_in is None and gap < 0:  # linear interpolation of the crossing time
            t_in = t - dt * gap / (gap - prev_gap)
        elif t_in is not None and gap >= 0:
            t_out = t - dt * gap / (gap - prev_gap)
            break
        prev_gap = gap
    assert t_out is not None, "spheres did not separate"
    e.run(5)  # clear of each other: velocities no longer change
    v_after = e.vel[1, 0] - e.vel[0, 0]
    return v_after / v0, t_out - t_in, tc


@pytest.mark.parametrize("zeta", [0.05, 0.3, 0.6])
@pytest.mark.parametrize("radii", [(1e-3, 1e-3), (1e-3, 0.6e-3)])
def test_normal_impact_restitution_and_duration(zeta, radii):
    e_num, t_num, tc = _impact(*radii, zeta)
    e_exact = math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2))
    assert e_num == pytest.approx(e_exact, rel=0.01)
    assert t_num == pytest.approx(tc, rel=0.01)


def test_table1_damping_gives_its_restitution():
    """ζ = 0.05 of Table 1: e ≈ 0.854."""
    c = andrade2011(170e3, 1e-3)
    e_num, _, _ = _impact(0.5e-3, 0.5e-3, c.zeta_n)
    assert e_num == pytest.approx(math.exp(-math.pi * 0.05 / math.sqrt(1 - 0.05 ** 2)), rel=0.01)
    assert 0.85 < e_num < 0.86


def _pressed_pair(mu=0.5, zeta_t=0.0, overlap=2e-6, r=1e-3, dt=1e-7):
    """Two fixed spheres along x with a given overlap; both with prescribed (constant) velocities."""
    c = ContactParameters(kn=1.0e5, kt=0.8e5, mu=mu, zeta_n=0.0, zeta_t=zeta_t)
    e = Engine([[0.0, 0.0, 0.0], [2 * r - overlap, 0.0, 0.0]], [r, r], c, RHO, dt, skin=0.2 * r)
    e.fix_particles(np.ones(2, bool))
    return e, c


def _split(e):
    """Normal force magnitude (repulsive > 0) and tangential force on sphere 0, current frame."""
    n = (e.pos[1] - e.pos[0]) / np.linalg.norm(e.pos[1] - e.pos[0])
    f = e.pair_force[0]
    return -(f @ n), f - (f @ n) * n


def test_tangential_sticking_then_sliding_then_unloading():
    overlap = 2e-6
    e, c = _pressed_pair(overlap=overlap)
    fn = c.kn * overlap
    v = 1e-3  # sphere 1 slides along +y
    e.vel[1, 1] = v
    e.refresh_forces()
    n_stick = int(0.5 * c.mu * fn / (c.kt * v * e.dt))  # half way to the limit
    e.run(n_stick)
    fn_now, ft = _split(e)
    # elastic: k_t × tangential displacement, on sphere 0 along +y (dragged by sphere 1)
    assert ft[1] == pytest.approx(c.kt * v * e.time, rel=1e-6)
    assert abs(ft[2]) < 1e-9 * ft[1] and abs(ft[0]) < 1e-3 * ft[1]  # n tilted by y / 2r
    assert ft[1] < c.mu * fn_now
    e.run(3 * n_stick)  # well past the limit
    fn_now, ft = _split(e)
    assert fn_now == pytest.approx(fn, rel=2e-3)  # overlap practically unchanged
    assert np.linalg.norm(ft) == pytest.approx(c.mu * fn_now, rel=1e-9)  # sliding at μ F_n
    assert ft[1] > 0
    # reverse: elastic unloading by k_t × displacement back
    ft_slide = ft[1]
    e.vel[1, 1] = -v
    e.run(n_stick)
    fn_now, ft = _split(e)
    assert ft[1] == pytest.approx(ft_slide - c.kt * v * n_stick * e.dt, rel=1e-4)
    # torque on each sphere = lever × tangential force (lever r - δ/2 along ±x)
    lever = 1e-3 - 0.5 * overlap
    t_expected = lever * np.cross([1.0, 0, 0], ft)
    np.testing.assert_allclose(e.torque[0], t_expected, rtol=1e-4, atol=1e-12)
    np.testing.assert_allclose(e.torque[1], t_expected, rtol=1e-4, atol=1e-12)


def test_tangential_damping_only_while_sticking():
    overlap = 2e-6
    e, c = _pressed_pair(zeta_t=0.2, overlap=overlap)
    fn = c.kn * overlap
    v = 1e-3
    e.vel[1, 1] = v
    e.refresh_forces()
    m = e.mass[0]
    ct = 2 * 0.2 * math.sqrt(c.kt * m / 2)
    e.run(10)
    assert _split(e)[1][1] == pytest.approx(c.kt * v * e.time + ct * v, rel=1e-6)
    e.run(int(2 * c.mu * fn / (c.kt * v * e.dt)))
    fn_now, ft = _split(e)
    assert np.linalg.norm(ft) == pytest.approx(c.mu * fn_now, rel=1e-9)


def test_spin_produces_slip_of_the_contact_point():
    """Sphere 0 spinning about z drags the contact point along +y at ω (r - δ/2)."""
    overlap = 2e-6
    e, c = _pressed_pair(mu=10.0, overlap=overlap)
    w = 2.0
    e.omega[0, 2] = w
    e.refresh_forces()
    e.run(100)
    lever = 1e-3 - 0.5 * overlap
    # j sees i's surface moving +y: relative velocity of j w.r.t. i is -ω l in y; force on i is -y
    assert _split(e)[1][1] == pytest.approx(-c.kt * w * lever * e.time, rel=1e-6)


def _rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


@pytest.mark.parametrize("axis", [(0, 0, 1), (1, 0, 0), (1, 1, 1)], ids=["tilt", "twist", "both"])
def test_rigid_rotation_keeps_tangential_force(axis):
    """Turn a tangentially loaded contact rigidly by 90° about the contact point.

    The pair moves on the exact circle (chord velocities, spins = the rotation rate); the
    tangential force must keep its magnitude and turn with the pair. The remaining error is that
    of integrating the slip over finite steps, O(Δθ) of the branch length over a full turn, so
    the step rotation Δθ is kept small.
    """
    overlap = 5e-5
    e, c = _pressed_pair(mu=0.5, overlap=overlap)
    fn = c.kn * overlap
    v = 1e-2  # load the contact tangentially along y to 60 % of the limit
    e.vel[1, 1] = v
    e.refresh_forces()
    e.run(int(0.6 * c.mu * fn / (c.kt * v * e.dt)))
    e.vel[:] = 0.0
    e.refresh_forces()
    fn0, ft0 = _split(e)
    assert np.linalg.norm(ft0) == pytest.approx(0.6 * c.mu * fn, rel=0.01)
    centre = 0.5 * (e.pos[0] + e.pos[1])
    x0 = e.pos - centre
    omega = np.asarray(axis, float) / np.linalg.norm(axis)
    nsteps = 40000
    dtheta = 0.5 * math.pi / nsteps
    rate = dtheta / e.dt
    step = _rotation(omega, dtheta)
    x = x0.copy()
    e.omega[:] = rate * omega
    for _ in range(nsteps):
        x_next = x @ step.T
        e.vel[:] = (x_next - x) / e.dt
        e.run(1)
        x = x_next
    np.testing.assert_allclose(e.pos, centre + x0 @ _rotation(omega, 0.5 * math.pi).T, atol=1e-12)
    fn1, ft = _split(e)
    assert fn1 == pytest.approx(fn0, rel=1e-6)
    assert np.linalg.norm(ft) == pytest.approx(np.linalg.norm(ft0), rel=2e-3)
    np.testing.assert_allclose(ft, _rotation(omega, 0.5 * math.pi) @ ft0,
                               atol=2e-3 * np.linalg.norm(ft0))


def test_frame_rotation_alone_is_exact_in_magnitude():
    """Positions turned between steps with no velocities: only the spring's frame rotation acts."""
    overlap = 2e-6
    e, c = _pressed_pair(mu=0.5, overlap=overlap)
    e.vel[1, 1] = 1e-3
    e.refresh_forces()
    e.run(300)
    e.vel[:] = 0.0
    s0 = np.linalg.norm(e.spring[0])
    centre = 0.5 * (e.pos[0] + e.pos[1])
    x0 = e.pos - centre
    rng = np.random.default_rng(0)
    for k in range(200):
        rot = _rotation(rng.normal(size=3), 0.05 * k)
        e.pos[:] = centre + x0 @ rot.T
        n = (e.pos[1] - e.pos[0]) / np.linalg.norm(e.pos[1] - e.pos[0])
        e.omega[:] = rng.normal(size=(2, 1)) * 1e3 * n  # spins about n twist the spring
        e.run(1)
        assert np.linalg.norm(e.spring[0]) == pytest.approx(s0, rel=1e-12)
        n = (e.pos[1] - e.pos[0]) / np.linalg.norm(e.pos[1] - e.pos[0])
        assert abs(e.spring[0] @ n) < 1e-12 * s0
