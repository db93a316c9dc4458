"""The LAMMPS grain cell (granular_ms.semiconcurrent.lammps_cell) and its servo.

The servo tests are pure Python. The cell tests need Debian's python3-lammps (installed by
scripts/setup) and are skipped, saying why, only when the module cannot be imported."""

import math

import numpy as np
import pytest

from granular_ms.semiconcurrent.cell import GrainCell
from granular_ms.semiconcurrent.lammps_cell import lammps_available
from granular_ms.semiconcurrent.servo import PIServo, gain_for
from granular_ms.tensors import deviatoric_strain, from_mandel, to_mandel

AVAILABLE, WHY = lammps_available()
needs_lammps = pytest.mark.skipif(not AVAILABLE, reason=WHY)

P_TARGET = -100e3


# ---------------------------------------------------------------------- servo (pure Python)
def plant(servo, stiffness, target, y0, steps, dt, disturbance=0.0):
    """y = K x, ẋ = u + disturbance; returns the history of y."""
    y, out = y0, []
    for _ in range(steps):
        u = servo(y, target, dt)
        y += stiffness * (u + disturbance) * dt
        out.append(y)
    return np.array(out)


def test_servo_compresses_a_cell_less_compressed_than_its_target():
    s = PIServo(gain=2.0, scale=1e5)
    assert s(-50e3, -100e3, 1e-3) < 0  # p above the target: compress (ε̇_v < 0)
    assert s(-150e3, -100e3, 1e-3) > 0


def test_servo_time_constant_from_gain_for():
    k, tau, dt = 4e7, 1e-3, 1e-6
    s = PIServo(gain_for(tau, k, 1e5), scale=1e5)
    y = plant(s, k, -1e5, -0.5e5, 1000, dt)  # t = τ
    assert abs((y[-1] + 1e5) / 0.5e5 - math.exp(-1.0)) < 2e-3


def test_proportional_servo_keeps_the_steady_error_the_integral_one_removes():
    k, tau, dt, d = 4e7, 1e-3, 1e-6, 5.0  # d: a steady dilatancy rate, 1/s
    g = gain_for(tau, k, 1e5)
    p_only = plant(PIServo(g, scale=1e5), k, -1e5, -1e5, 20000, dt, disturbance=d)
    assert p_only[-1] + 1e5 == pytest.approx(1e5 * d / g, rel=1e-6)  # e_ss = d / gain
    pi = plant(PIServo(g, scale=1e5, integral_time=4 * tau), k, -1e5, -1e5, 40000, dt, disturbance=d)
    assert abs(pi[-1] + 1e5) < 1e-4 * abs(p_only[-1] + 1e5)


def test_servo_rate_limit_and_anti_windup():
    k, tau, dt = 4e7, 1e-3, 1e-6
    g = gain_for(tau, k, 1e5)
    limited = PIServo(g, scale=1e5, integral_time=tau, limit=0.1 * g)
    y = plant(limited, k, -1e5, 0.0, 30000, dt)
    assert np.all(np.abs(np.diff(y)) <= k * 0.1 * g * dt * (1 + 1e-12))  # rate capped
    assert y.min() > -1.05e5  # no wound-up overshoot after the long saturated approach
    assert abs(y[-1] + 1e5) < 1e-3 * 1e5


def test_servo_state_round_trip_and_bad_values():
    s = PIServo(1.0, scale=2.0, integral_time=0.5)
    s(1.0, 0.0, 0.1)
    saved = s.state()
    a = [s(0.3, 0.0, 0.1) for _ in range(3)]
    s.restore(saved)
    assert [s(0.3, 0.0, 0.1) for _ in range(3)] == a
    for kwargs in ({"gain": 0.0}, {"gain": 1.0, "scale": -1.0}, {"gain": 1.0, "integral_time": 0.0},
                   {"gain": 1.0, "limit": 0.0}):
        with pytest.raises(ValueError):
            PIServo(**kwargs)
    with pytest.raises(ValueError):
        s(float("nan"), 0.0, 0.1)
    with pytest.raises(ValueError):
        gain_for(0.0, 1.0, 1.0)


# ---------------------------------------------------------------------- LAMMPS cell
@pytest.fixture(scope="module")
def cell():
    from granular_ms.semiconcurrent.lammps_cell import LammpsCell, LammpsCellSettings

    c = LammpsCell(LammpsCellSettings(n_particles=120, mean_stress=P_TARGET), seed=3)
    yield c
    c.close()


@needs_lammps
def test_isotropic_compression_reaches_the_target_and_is_isotropic(cell):
    assert isinstance(cell, GrainCell)
    sig = cell.stress()
    tol = cell.settings.stress_tolerance * abs(P_TARGET)
    assert abs(np.trace(sig) / 3 - P_TARGET) <= tol
    assert np.abs(sig - P_TARGET * np.eye(3)).max() <= 1.5 * tol  # every component, shear ones at 0
    rep = cell.packing
    assert rep["mu"] < 0.05
    assert 0.55 < rep["solid_fraction"] < 0.66
    assert 4.0 < rep["coordination"] < 7.0
    assert rep["unbalanced"] <= cell.settings.unbalanced_limit


def sc_lattice(h, d, n=3):
    ijk = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3)
    return (ijk + 0.5) / n @ h.T, np.full(n**3, d)


@needs_lammps
def test_simple_cubic_lattice_stress_matches_the_contact_forces():
    """Equal spheres of diameter d on a lattice of edge vectors b_j (columns of h / n), all
    shorter than d: each grain has 6 contacts, 3 of its own, along ±b_j, with force
    k_n (d − |b_j|) (no motion, no tangential force). Per grain volume V_g = det h / n³:
    σ = −(1/V_g) Σ_j k_n (d − |b_j|) b_j ⊗ b_j / |b_j|, e.g. −k_n δ_x a_x / (a_x a_y a_z) on xx
    for a box-aligned lattice."""
    from granular_ms.semiconcurrent.lammps_cell import LammpsCell

    d, n = 1e-3, 3
    a = np.array([0.990, 0.995, 0.998]) * d
    h = np.diag(n * a)
    h[0, 1] = 0.05 * n * a[0]  # a sheared lattice: b_2 tilted, still shorter than d
    pos, diam = sc_lattice(h, d, n)
    with LammpsCell.from_arrays(pos, diam, h) as c:
        kn = c.contact.kn
        b = h / n
        expected = np.zeros((3, 3))
        for j in range(3):
            length = np.linalg.norm(b[:, j])
            assert length < d
            expected -= kn * (d - length) * np.outer(b[:, j], b[:, j]) / length
        expected /= np.linalg.det(h) / n**3
        assert np.allclose(c.stress_lammps(), expected, rtol=1e-10, atol=1e-10 * np.abs(expected).max())
        assert c.coordination_number() == 6.0
        assert c.unbalanced_force_ratio() < 1e-9


def by_tag(cell, name):
    """A per-atom array in the order of the atom IDs (LAMMPS may hold atoms in any order)."""
    n = len(cell.diameters)
    order = np.argsort(cell.lmp.numpy.extract_atom("id")[:n])
    return cell.lmp.numpy.extract_atom(name)[:n][order].copy()


@needs_lammps
def test_a_contact_through_the_periodic_boundary_is_the_same_contact():
    """The same pair, inside the box and across its tilted y boundary, with a sliding velocity:
    the same normal and tangential forces, step after step."""
    from granular_ms.semiconcurrent.lammps_cell import LammpsCell

    d = 1e-3
    h = np.array([[5e-3, 1e-3, 0.0], [0.0, 5e-3, 0.0], [0.0, 0.0, 5e-3]])
    branch = np.array([0.1e-3, 0.98e-3, 0.05e-3])
    inside = np.array([[2.5e-3, 2.0e-3, 2.5e-3]])
    across = np.array([[2.5e-3, 4.6e-3, 2.5e-3]])
    forces = []
    for first in (inside, across):
        second = first + branch
        if second[0, 1] > h[1, 1]:
            second -= h[:, 1]  # the image through the tilted y face
        with LammpsCell.from_arrays(np.vstack([first, second]), np.full(2, d), h) as c:
            f0 = by_tag(c, "f")
            c.lmp.commands_list(["velocity all set 0 0 0 units box", "set atom 2 vx 0.1",
                                 "set atom 2 vz -0.05", "run 5 post no"])
            forces.append((f0, by_tag(c, "f")))
    overlap = d - np.linalg.norm(branch)
    normal = branch / np.linalg.norm(branch)
    kn = c.contact.kn
    for f0 in (forces[0][0], forces[1][0]):
        assert np.allclose(f0[1], kn * overlap * normal, rtol=1e-9)  # pushed along the branch vector
        assert np.allclose(f0[0], -f0[1], rtol=1e-12)
    moved_inside, moved_across = forces[0][1], forces[1][1]
    tangential = moved_inside[1] - np.dot(moved_inside[1], normal) * normal
    assert np.linalg.norm(tangential) > 1e-3 * kn * overlap  # friction has built up
    assert np.allclose(moved_inside, moved_across, rtol=1e-8, atol=1e-10 * kn * overlap)


def drive(es: float) -> np.ndarray:
    """An axisymmetric compression deviator (z axial) of ε_s = es, as a Mandel vector."""
    return to_mandel(np.diag([0.5, 0.5, -1.0]) * es)


@needs_lammps
def test_a_deviatoric_drive_at_constant_mean_stress(cell):
    mu0 = cell.friction()
    es = 0.004
    ans = cell.advance(drive(es), P_TARGET)
    assert ans.converged, ans.info
    assert abs(ans.info["mean_stress"] - P_TARGET) <= cell.settings.stress_tolerance * abs(P_TARGET)
    assert ans.mu > mu0 + 0.3
    assert ans.eps_s == pytest.approx(es, rel=1e-10)
    assert ans.eps_s == pytest.approx(float(deviatoric_strain(from_mandel(drive(es)))), rel=1e-10)
    assert ans.info["unbalanced"] <= cell.settings.unbalanced_limit
    assert ans.info["inertial_number"] <= cell.settings.inertial_limit
    assert ans.info["relax_steps"] < cell.settings.max_relax_steps
    cell.revert()
    assert cell.friction() == pytest.approx(mu0, abs=1e-12)


@needs_lammps
def test_revert_then_advance_repeats_the_advance_bit_for_bit(cell):
    inc = to_mandel(np.array([[0.4, 0.3, 0.0], [0.3, -0.1, 0.2], [0.0, 0.2, -0.3]]) * 1e-3)
    first = cell.advance(inc, P_TARGET)
    cell.revert()
    second = cell.advance(inc, P_TARGET)
    assert (second.mu, second.eps_v, second.eps_s) == (first.mu, first.eps_v, first.eps_s)
    assert second.info == first.info
    # accepted, the state moves on: the next increment starts from the advanced state
    cell.accept()
    third = cell.advance(inc, P_TARGET)
    assert third.mu != first.mu
    cell.revert()
    again = cell.advance(inc, P_TARGET)
    assert (again.mu, again.eps_v, again.eps_s) == (third.mu, third.eps_v, third.eps_s)
    cell.revert()


@needs_lammps
def test_bad_drives_are_refused_before_lammps_sees_them(cell):
    with pytest.raises(ValueError, match="deviatoric"):
        cell.advance(np.array([1e-3, 0, 0, 0, 0, 0]), P_TARGET)
    with pytest.raises(ValueError, match="mean_stress"):
        cell.advance(drive(1e-3), 5e3)
    with pytest.raises(ValueError, match="Mandel"):
        cell.advance(np.zeros(4), P_TARGET)


@needs_lammps
def test_the_restart_keeps_every_tangential_spring(cell):
    """Forces recomputed from the state before the restart file is written and after it is
    read back agree to round-off (each setup wraps the positions through the box's fractional
    coordinates, which moves them by ~1e-18 m), tangential ones included: without the contact
    history they would vanish, and the grains' resultant forces would jump to a sizeable
    fraction of a contact force."""
    from lammps import LMP_STYLE_LOCAL, LMP_TYPE_ARRAY

    cell.advance(drive(1e-3), P_TARGET)
    cell.lmp.command("run 0 post no")
    before = by_tag(cell, "f")
    tangential = cell.lmp.numpy.extract_compute("pairs", LMP_STYLE_LOCAL, LMP_TYPE_ARRAY)[:, 1].copy()
    sig = cell.stress_lammps()
    cell.accept()
    after = by_tag(cell, "f")
    contact = np.abs(tangential).max()
    assert contact > 0.01 * abs(P_TARGET) * cell.settings.d50**2  # springs are loaded
    assert np.abs(after - before).max() < 1e-9 * contact
    assert np.allclose(cell.stress_lammps(), sig, rtol=0, atol=1e-9 * abs(P_TARGET))


@needs_lammps
@pytest.mark.mpi
def test_a_farm_of_lammps_cells_answers_as_the_cells_alone_on_any_rank_count():
    """Two LAMMPS cells in the farm, one per rank on 2 ranks: every rank gets the (μ, β) the
    same cells give when built and driven alone on this rank, bit for bit."""
    from mpi4py import MPI

    from granular_ms.semiconcurrent.farm import Farm
    from granular_ms.semiconcurrent.lammps_cell import LammpsCell, LammpsCellSettings

    settings = LammpsCellSettings(n_particles=60, mean_stress=P_TARGET)
    comm = MPI.COMM_WORLD
    farm = Farm(lambda i, p: LammpsCell(settings, seed=10 + i), comm)
    ids = [0, 1]
    increment = drive(1e-3)
    got = farm.drive({i: (increment, P_TARGET) for i in ids[comm.rank::comm.size]})
    got = {k: v for d in comm.allgather(got) for k, v in d.items()}
    for i in ids:
        with LammpsCell(settings, seed=10 + i) as alone:
            a = alone.advance(increment, P_TARGET)
        assert a.converged
        assert got[i] == (a.mu, a.eps_v / a.eps_s)
    for cell in farm.cells.values():
        cell.close()


@needs_lammps
def test_a_tilt_beyond_half_the_box_is_folded_into_the_same_lattice():
    """Simple shear pushes xy past lx/2; accept folds it back (LAMMPS would not read the
    restart otherwise) into a basis of the same lattice, the grains where they were."""
    from granular_ms.semiconcurrent.lammps_cell import LammpsCell, LammpsCellSettings

    h = np.array([[4e-3, 1.8e-3, 0.0], [0.0, 4e-3, 0.0], [0.0, 0.0, 4e-3]])
    pos = np.array([[1e-3, 1e-3, 1e-3], [2.5e-3, 3e-3, 2e-3], [3.2e-3, 1.5e-3, 3e-3]])
    settings = LammpsCellSettings(max_relax_steps=25)
    with LammpsCell.from_arrays(pos, np.full(3, 1e-3), h, settings) as c:
        shear = to_mandel(np.array([[0, 0.05, 0], [0.05, 0, 0], [0, 0, 0]]))
        ans = c.advance(shear, P_TARGET)  # three grains in a gas: no equilibrium, and none asked
        assert not ans.converged and ans.eps_s == pytest.approx(float(deviatoric_strain(from_mandel(shear))), rel=1e-10)
        before_box, before = c.box(), by_tag(c, "x")
        assert before_box[0, 1] > 0.5 * before_box[0, 0]
        c.accept()
        after_box, after = c.box(), by_tag(c, "x")
        assert abs(after_box[0, 1]) <= 0.5 * after_box[0, 0]
        m = np.linalg.solve(before_box, after_box)  # the new basis in the old one: integers, det 1
        assert np.allclose(m, np.round(m), atol=1e-9) and round(np.linalg.det(m)) == 1
        frac = np.linalg.solve(before_box, (after - before).T)  # each grain moved by a lattice vector
        assert np.allclose(frac, np.round(frac), atol=1e-9)


@pytest.mark.parametrize("d1, d2", [(1e-3, 1e-3), (0.7e-3, 1.2e-3)])
@needs_lammps
def test_head_on_impact_restitution_follows_the_damping_mapping(d1, d2):
    """Two spheres meet head-on: a linear spring and dashpot give the restitution
    e = exp(−π ζ / sqrt(1 − ζ²)). The damping fraction is the contact law's ζ_n for two
    spheres of d50 and ζ_n sqrt(m* / m*_ref) for other masses (γ_n per unit effective mass)."""
    from granular_ms.semiconcurrent.lammps_cell import LammpsCell, LammpsCellSettings

    settings = LammpsCellSettings(dt_factor=0.01)
    h = np.diag([6e-3] * 3)
    pos = np.array([[2e-3, 3e-3, 3e-3], [2e-3 + 0.5 * (d1 + d2), 3e-3, 3e-3]])
    with LammpsCell.from_arrays(pos, np.array([d1, d2]), h, settings) as c:
        m = c.settings.density * np.pi / 6 * np.array([d1, d2]) ** 3
        m_eff, m_ref = m[0] * m[1] / m.sum(), 0.5 * c.settings.density * np.pi / 6 * c.settings.d50**3
        zeta = c.contact.zeta_n * math.sqrt(m_eff / m_ref)
        duration = math.pi / math.sqrt(c.contact.kn / m_eff * (1 - zeta**2))
        c.lmp.commands_list(["set atom 1 vx 0.01", "set atom 2 vx -0.01",
                             f"run {math.ceil(1.5 * duration / c.dt)} post no"])
        v = by_tag(c, "v")[:, 0]
        e = (v[1] - v[0]) / 0.02
    assert e == pytest.approx(math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), rel=2e-3)
    if d1 == d2 == settings.d50:
        assert zeta == settings.contact_law().zeta_n
