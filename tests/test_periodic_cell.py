"""The triply periodic grain cell (granular_ms.dem.periodic): affine motion, the image
convention, the Love–Weber stress of a lattice, isotropic compression and the deviatoric
increment at servo-held mean stress, checkpoints and rollback.

Each check is against an independent answer: the exact solution ``x(t) = exp(L t) x(0)`` of
the affine field, the same pair inside the cell, the contact forces of a simple cubic lattice
summed by hand, and the target stress of the servo. Tension positive, SI units.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from granular_ms import tensors
from granular_ms.dem.checkpoint import CheckpointError
from granular_ms.dem.params import andrade2011
from granular_ms.dem.periodic import CellTooThinError, PeriodicCell, load_cell
from granular_ms.dem.periodic_loading import (CellSettings, compress_isotropically,
                                              deviatoric_increment, random_cell)

P = -100e3  # target mean stress (Pa)
D50 = 1e-3
CONTACT = andrade2011(-P, D50)
RHO = 2650.0
N = 300
#: triaxial compression (z axial) of deviatoric strain 1e-3: ε_s = √(2/3) |Δe| = 1e-3
STEP = np.diag([0.5, 0.5, -1.0]) * 1e-3


def _dt(r):
    return 0.1 * np.sqrt(RHO * 4 / 3 * np.pi * r**3 / CONTACT.kn)


# ---------------------------------------------------------------------------- kinematics
def test_without_contacts_particles_follow_the_affine_field_exactly():
    rng = np.random.default_rng(4)
    h0 = np.array([[10e-3, 1.5e-3, 0.0], [0.0, 11e-3, -1e-3], [0.5e-3, 0.0, 12e-3]])
    x0 = rng.uniform(0, 1, (50, 3)) @ h0.T
    cell = PeriodicCell(h0, x0, np.full(50, 0.05e-3), CONTACT, RHO, 1e-6)
    # shear, stretch and spin, not symmetric, not traceless
    L = np.array([[0.4, 0.3, 0.0], [-0.1, -0.2, 0.2], [0.1, 0.0, 0.1]])
    cell.set_velocity_gradient(L)
    cell.run(20_000)
    t = cell.time
    assert len(cell.contacts()) == 0
    h_exact = scipy.linalg.expm(L * t) @ h0  # ḣ = L h
    assert np.abs(cell.h - h_exact).max() < 1e-11 * np.abs(h0).max()
    assert np.isclose(cell.volume, np.linalg.det(h0) * np.exp(np.trace(L) * t), rtol=1e-12)
    # x = h h0⁻¹ x0, up to a whole cell vector (positions are wrapped into the cell)
    expect = x0 @ (cell.h @ np.linalg.inv(h0)).T
    shift = np.linalg.solve(cell.h, (cell.positions - expect).T).T
    assert np.abs(shift - np.round(shift)).max() < 1e-13
    assert np.all(cell.vel == 0.0)  # no fluctuation
    # total velocity is the affine L x
    assert np.allclose(cell.velocities(), cell.positions @ L.T, rtol=0, atol=1e-15)


def _pair(h, xa, xb, r, v=None):
    cell = PeriodicCell(h, np.array([xa, xb]), np.array([r, r]), CONTACT, RHO, _dt(r))
    if v is not None:
        cell.vel[:] = v
        cell.omega[:] = [[0.0, 0.0, 300.0], [50.0, 0.0, 0.0]]
    return cell


@pytest.mark.parametrize("sheared", [False, True])
def test_an_overlap_across_the_boundary_acts_as_the_same_overlap_inside(sheared):
    r = 0.5e-3
    h = np.diag([5e-3, 6e-3, 7e-3])
    if sheared:
        h[0, 1] = 1.5e-3
        h[2, 0] = -1e-3
    delta = 2e-6
    n = np.array([1.0, 0.4, -0.3])
    n /= np.linalg.norm(n)
    d = (2 * r - delta) * n
    corner = h @ np.array([0.99, 0.98, 0.01])  # near a corner: the image is through 3 faces
    middle = h @ np.array([0.5, 0.5, 0.5])
    v = np.array([[0.01, -0.02, 0.005], [-0.01, 0.0, 0.02]])
    across = _pair(h, corner, corner + d, r, v)
    inside = _pair(h, middle, middle + d, r, v)
    assert len(across.contacts()) == 1 and len(inside.contacts()) == 1
    assert np.allclose(across.pair_branch[across.contacts()], d, rtol=0, atol=1e-15)
    # the static normal force -k_n δ n on the first particle (no velocities yet at refresh)
    static = _pair(h, corner, corner + d, r)
    assert np.allclose(static.pair_force[0], -CONTACT.kn * delta * n, rtol=1e-9, atol=0)
    across.run(50)
    inside.run(50)
    scale = np.abs(inside.pair_force).max()
    assert scale > 0
    assert np.abs(across.pair_force - inside.pair_force).max() < 1e-10 * scale
    assert np.abs(across.spring - inside.spring).max() <= 1e-10 * np.abs(inside.spring).max()
    assert np.abs(across.vel - inside.vel).max() < 1e-12


def test_a_cell_narrower_than_twice_the_cutoff_is_refused():
    r = 0.5e-3
    with pytest.raises(CellTooThinError, match="nearest image"):
        PeriodicCell(np.diag([1.9e-3, 5e-3, 5e-3]), [[1e-3, 1e-3, 1e-3]], [r], CONTACT, RHO, 1e-7)


def test_stress_of_a_compressed_simple_cubic_lattice_is_the_contact_force_stress():
    """Simple cubic lattice, spacing a < 2r: each sphere has 6 contacts of force k_n (2r − a),
    3 per sphere counted once, so σ = −k_n (2r − a) / a² δ (tension positive)."""
    r, m = 0.5e-3, 4
    a0 = 2 * r * 1.0001
    idx = np.stack(np.meshgrid(*[np.arange(m)] * 3, indexing="ij"), -1).reshape(-1, 3)
    cell = PeriodicCell(np.eye(3) * m * a0, (idx + 0.5) * a0, np.full(len(idx), r),
                        CONTACT, RHO, _dt(r))
    assert len(cell.contacts()) == 0
    rate = 50.0  # 1/s, a homogeneous compression L = -rate/3 δ
    cell.set_velocity_gradient(-rate / 3 * np.eye(3))
    cell.run(3000)
    cell.set_velocity_gradient(np.zeros((3, 3)))
    cell.refresh_forces()  # static forces (no dashpot) at the compressed state
    a = cell.h[0, 0] / m
    assert np.isclose(a, a0 * np.exp(-rate / 3 * cell.time), rtol=1e-12)
    assert 2 * r - a > 1e-7  # compressed
    assert len(cell.contacts()) == 3 * len(idx)
    expect = -CONTACT.kn * (2 * r - a) / a**2 * np.eye(3)
    assert np.abs(cell.stress() - expect).max() < 1e-9 * abs(expect[0, 0])
    assert np.abs(np.linalg.norm(cell.force, axis=1)).max() < 1e-9 * CONTACT.kn * (2 * r - a)
    # the kinetic part adds -(1/V) Σ m v⊗v
    cell.vel[:, 0] = 0.01
    kin = -np.sum(cell.mass) * 0.01**2 / cell.volume
    assert np.isclose(cell.stress(kinetic=True)[0, 0] - cell.stress()[0, 0], kin, rtol=1e-12)


# ---------------------------------------------------------------------------- loadings
@pytest.fixture(scope="module")
def dense():
    """300 spheres compressed frictionless to 100 kPa (then friction on): a dense packing."""
    cell = random_cell(N, CONTACT, seed=1)
    record = compress_isotropically(cell, P, CellSettings(compaction_friction=0.0))
    return cell, record


@pytest.fixture(scope="module")
def loose():
    """The same spheres compressed with the particle friction μ_p = 0.5: a loose packing."""
    cell = random_cell(N, CONTACT, seed=1)
    record = compress_isotropically(cell, P, CellSettings(compaction_friction=CONTACT.mu))
    return cell, record


def test_isotropic_compression_reaches_the_target_with_an_isotropic_stress(dense, loose):
    for cell, rec in (dense, loose):
        sig = cell.stress()
        assert abs(tensors.mean_stress(sig) / P - 1) < 0.01
        assert tensors.deviator_stress(sig) / -P < 0.02  # isotropic, shear stresses included
        assert np.abs(sig / P - np.eye(3)).max() <= 0.01
        assert rec["unbalanced"] <= 0.01
    # frictionless compaction: near random close packing and isostatic (6 contacts per sphere,
    # a few rattlers counted with none); with friction: looser, fewer contacts
    assert 0.62 < dense[1]["solid_fraction"] < 0.66
    assert 5.4 < dense[1]["coordination"] < 6.3
    assert loose[1]["solid_fraction"] < dense[1]["solid_fraction"] - 0.03
    assert loose[1]["coordination"] < dense[1]["coordination"] - 1.0


def _increments(cell, k):
    return [deviatoric_increment(cell, STEP, P) for _ in range(k)]


def test_a_dense_cell_sheared_at_constant_p_mobilises_friction_and_dilates(dense):
    cell = dense[0].copy()
    out = _increments(cell, 6)
    for r in out:
        assert abs(r["p"] / P - 1) <= 0.01  # at the end of the increment
        lo, hi = r["p_range"]
        assert abs(lo / P - 1) < 0.02 and abs(hi / P - 1) < 0.02  # all along the drive
        assert r["inertial_number"] < 2e-3 and r["unbalanced"] <= 0.01
        assert np.isclose(r["d_eps_s"], 1e-3, rtol=1e-12)
        assert np.isclose(r["d_eps_v"], np.trace(r["d_eps"]), rtol=1e-12)
        # the cell's strain is the logarithmic one of its own deformation gradient
        assert np.abs(r["hencky"] - r["d_eps"]).max() < 1e-6 * 1e-3
    mu = [r["mu"] for r in out]
    beta = [r["beta"] for r in out]
    assert mu[-1] > mu[0] + 0.1 and mu[2] > mu[0]  # friction rises with strain
    # dense (frictionless compaction): dilative once the first 0.1 % is past
    assert all(b > 0 for b in beta[1:]) and np.mean(beta) > 0.1


def test_a_loose_cell_sheared_at_constant_p_contracts(loose):
    cell = loose[0].copy()
    out = _increments(cell, 3)
    assert all(r["beta"] < 0 for r in out)
    assert all(abs(r["p"] / P - 1) <= 0.01 for r in out)


def test_checkpoint_restart_and_rollback_continue_bit_for_bit(dense, tmp_path):
    cell = dense[0].copy()
    _increments(cell, 1)
    cell.save(tmp_path / "cell.npz", {"step": 1})
    cell.commit()
    first = _increments(cell, 2)
    state = cell.state_dict()

    restarted, info = load_cell(tmp_path / "cell.npz")
    assert info == {"step": 1}
    again = _increments(restarted, 2)
    cell.rollback()
    rolled = _increments(cell, 2)
    for other, end in ((again, restarted.state_dict()), (rolled, cell.state_dict())):
        assert [r["mu"] for r in other] == [r["mu"] for r in first]
        assert [r["beta"] for r in other] == [r["beta"] for r in first]
        for name in ("h", "s", "vel", "omega", "spring", "pair_i"):
            assert np.array_equal(end[name], state[name]), name
        assert end["scalars"]["step_count"] == state["scalars"]["step_count"]


def test_a_damaged_cell_checkpoint_is_refused_naming_the_field(dense, tmp_path):
    cell = dense[0].copy()
    path = tmp_path / "cell.npz"
    cell.save(path)
    data = dict(np.load(path))
    data["cell/s"] = data["cell/s"][:-1]
    np.savez(tmp_path / "bad.npz", **data)
    with pytest.raises(CheckpointError, match="cell/s"):
        load_cell(tmp_path / "bad.npz")
    data = dict(np.load(path))
    data["cell/vel"][0, 0] = np.nan
    np.savez(tmp_path / "nan.npz", **data)
    with pytest.raises(CheckpointError, match="cell/vel"):
        load_cell(tmp_path / "nan.npz")


def test_bad_increments_are_refused(dense):
    cell = dense[0]
    with pytest.raises(ValueError, match="traceless"):
        deviatoric_increment(cell, np.diag([1e-3, 0, 0]), P)
    with pytest.raises(ValueError, match="symmetric"):
        deviatoric_increment(cell, np.array([[0, 1e-3, 0], [0, 0, 0], [0, 0, 0]]), P)
    with pytest.raises(ValueError, match="compression"):
        deviatoric_increment(cell, STEP, 1e3)
