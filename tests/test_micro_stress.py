"""Average stress (Eq. 2.12): analytic lattice, wall forces, partition sums, periodic images."""

import numpy as np
import pytest

from granular_ms.micro.cells import grid_cells, label_cells, octants
from granular_ms.micro.snapshot import Snapshot
from granular_ms.micro.stress import (
    average_stress,
    cell_stresses,
    contact_arms,
    particle_moments,
    wall_normal_stress,
)

from synthetic_snapshots import cubic_lattice, random_packing


def uniaxial_columns(n=4, r=0.5e-3, force=2.0):
    """n×n×n touching spheres; every vertical column carries a compressive force ``force`` N.

    Built by hand (not with the synthetic module): particle-particle contacts along z only,
    first body below, plus the bottom and top wall contacts.
    """
    g = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3)
    x = (g + 0.5) * 2 * r
    ids = np.arange(g.shape[0]) + 100
    idx = {tuple(v): i for i, v in enumerate(g)}
    pairs, f, pts, br, wall = [], [], [], [], []
    for i, v in enumerate(g):
        if v[2] < n - 1:
            j = idx[(v[0], v[1], v[2] + 1)]
            pairs.append((ids[i], ids[j]))
            f.append((0, 0, -force))  # the upper sphere pushes the lower one down
            pts.append(x[i] + (0, 0, r))
            br.append((0, 0, 2 * r))
            wall.append(False)
        if v[2] in (0, n - 1):
            top = v[2] == n - 1
            pairs.append((ids[i], 5 if top else 4))
            f.append((0, 0, -force if top else force))
            pts.append(x[i] + (0, 0, r if top else -r))
            br.append((0, 0, r if top else -r))
            wall.append(True)
    side = 2 * r * n
    wall_forces = np.zeros((6, 3))
    wall_forces[4, 2], wall_forces[5, 2] = -force * n * n, force * n * n
    return Snapshot(stage=0, ids=ids, positions=x, radii=np.full(len(ids), r),
                    displacements=np.zeros_like(x), box=[0, side] * 3, contact_ids=pairs,
                    contact_is_wall=wall, contact_forces=f, contact_points=pts,
                    branch_vectors=br, wall_forces=wall_forces).validate()


def test_uniaxial_regular_packing_gives_the_analytic_stress():
    r, force = 0.5e-3, 2.0
    snap = uniaxial_columns(4, r, force)
    expected = np.zeros((3, 3))
    expected[2, 2] = -force / (2 * r) ** 2  # one column per (2r)^2 of cross-section
    np.testing.assert_allclose(average_stress(snap), expected, rtol=1e-13, atol=1e-9)
    np.testing.assert_allclose(wall_normal_stress(snap), [0, 0, expected[2, 2]], rtol=1e-13)
    cells = octants(snap)
    np.testing.assert_allclose(cell_stresses(snap, cells), np.broadcast_to(expected, (8, 3, 3)),
                               rtol=1e-13, atol=1e-9)


def test_synthetic_lattice_matches_hand_built_columns():
    r, force = 0.5e-3, 2.0
    lattice = cubic_lattice((4, 4, 4), r, stress=(0, 0, -force / (2 * r) ** 2))
    np.testing.assert_allclose(average_stress(lattice), average_stress(uniaxial_columns(4, r, force)),
                               rtol=1e-13, atol=1e-9)


def random_network(seed=0, count=150):
    """A random packing with a random contact network and arbitrary (unbalanced) forces."""
    rng = np.random.default_rng(seed)
    snap = random_packing(count, seed=seed, radius=(0.04, 0.06))
    x, r = snap.positions, snap.radii
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    i, j = np.nonzero(np.triu(d < (r[:, None] + r[None]) * 1.3, 1))
    branch = x[j] - x[i]
    points = x[i] + branch * (r[i] / (r[i] + r[j]))[:, None]
    return Snapshot(stage=0, ids=snap.ids, positions=x, radii=r, displacements=snap.displacements,
                    box=snap.box, contact_ids=np.stack([snap.ids[i], snap.ids[j]], 1),
                    contact_forces=rng.normal(size=(i.size, 3)), contact_points=points,
                    branch_vectors=branch).validate()


@pytest.mark.parametrize("make_cells", [
    octants,
    lambda s: grid_cells(s, 3, 2, 4),
    lambda s: label_cells(s, {int(i): int(i) % 3 for i in s.ids}),
])
def test_volume_weighted_cell_stresses_add_up_to_the_global_stress(make_cells):
    snap = random_network()
    cells = make_cells(snap)
    volumes = cells.fractions * snap.volume
    total = np.einsum("k,kij->ij", volumes, cell_stresses(snap, cells)) / volumes.sum()
    glob = average_stress(snap)
    assert np.abs(glob).max() > 0
    np.testing.assert_allclose(total, glob, rtol=0, atol=1e-13 * np.abs(glob).max())
    np.testing.assert_allclose(volumes.sum(), snap.volume, rtol=1e-14)


def test_particle_moments_add_up_to_the_contact_sum():
    snap = random_network(seed=2)
    m = particle_moments(snap).sum(axis=0)
    np.testing.assert_allclose(m, np.einsum("ci,cj->ij", snap.contact_forces, snap.branch_vectors),
                               atol=1e-15)


def spring_network(seed=1, shape=(5, 5, 6), strain=-1e-3):
    """Linear central springs between near neighbours and to the walls, in exact equilibrium.

    A jittered simple cubic arrangement (spacing s) with random radii; springs join pairs closer
    than 1.45 s (nearest and most face-diagonal neighbours: a rigid network) and the first layer
    to each wall. The top wall moves by ``strain × height``; the other walls are fixed. The
    small-strain stiffness system is solved in the reference geometry, so every particle is in
    force balance to solver precision. Returns the snapshot (reference geometry, spring forces,
    wall forces).
    """
    rng = np.random.default_rng(seed)
    s = 1e-3
    g = np.stack(np.meshgrid(*(np.arange(k) for k in shape), indexing="ij"), -1).reshape(-1, 3)
    x = (g + 0.5 + rng.uniform(-0.1, 0.1, size=g.shape)) * s
    r = rng.uniform(0.5, 0.6, size=len(g)) * s
    box = np.ravel(np.column_stack([np.zeros(3), np.array(shape) * s]))
    ids = np.arange(len(g)) * 3 + 7
    snap = Snapshot(stage=0, ids=ids, positions=x, radii=r, displacements=np.zeros_like(x),
                    box=box)
    n = x.shape[0]
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    i, j = np.nonzero(np.triu(d < 1.45 * s, 1))
    nij = (x[j] - x[i]) / d[i, j][:, None]
    walls = []  # (particle row, wall index, unit vector centre -> wall, distance)
    for w in range(6):
        axis, side = divmod(w, 2)
        dist = (box[w] - x[:, axis]) * (1 if side else -1)
        for p in np.flatnonzero(dist < 0.8 * s):
            walls.append((p, w, np.eye(3)[axis] * (1 if side else -1), dist[p]))
    k_spring = 1e6
    kmat = np.zeros((3 * n, 3 * n))
    rhs = np.zeros(3 * n)
    for a, b, e in zip(i, j, nij):
        block = k_spring * np.outer(e, e)
        for p, q, sgn in ((a, a, 1), (b, b, 1), (a, b, -1), (b, a, -1)):
            kmat[3 * p:3 * p + 3, 3 * q:3 * q + 3] += sgn * block
    wall_u = np.zeros((6, 3))
    wall_u[5, 2] = strain * (box[5] - box[4])
    for p, w, e, _ in walls:
        block = k_spring * np.outer(e, e)
        kmat[3 * p:3 * p + 3, 3 * p:3 * p + 3] += block
        rhs[3 * p:3 * p + 3] += block @ wall_u[w]
    u = np.linalg.lstsq(kmat, rhs, rcond=1e-12)[0].reshape(n, 3)
    ext = np.einsum("ci,ci->c", u[j] - u[i], nij)
    f_pp = k_spring * ext[:, None] * nij  # force on the first body i
    pairs = [np.stack([snap.ids[i], snap.ids[j]], 1)]
    forces, points, branches, is_wall = [f_pp], [x[i] + nij * r[i][:, None]], [x[j] - x[i]], \
        [np.zeros(i.size, bool)]
    wall_forces = np.zeros((6, 3))
    for p, w, e, dist in walls:
        f = k_spring * np.dot(wall_u[w] - u[p], e) * e
        pairs.append(np.array([[snap.ids[p], w]]))
        forces.append(f[None])
        points.append((x[p] + dist * e)[None])
        branches.append((dist * e)[None])
        is_wall.append(np.array([True]))
        wall_forces[w] -= f
    out = Snapshot(stage=0, ids=snap.ids, positions=x, radii=r, displacements=u, box=box,
                   contact_ids=np.concatenate(pairs), contact_is_wall=np.concatenate(is_wall),
                   contact_forces=np.concatenate(forces), contact_points=np.concatenate(points),
                   branch_vectors=np.concatenate(branches), wall_forces=wall_forces)
    return out.validate()


def test_contact_stress_matches_wall_force_over_area_in_equilibrium():
    snap = spring_network()
    # Equilibrium of every particle (the premise of the identity).
    net = np.zeros((snap.num_particles, 3))
    first = snap.rows_of(snap.contact_ids[:, 0])
    np.add.at(net, first, snap.contact_forces)
    inner = ~snap.contact_is_wall
    np.add.at(net, snap.rows_of(snap.contact_ids[inner, 1]), -snap.contact_forces[inner])
    scale = np.abs(snap.contact_forces).max()
    assert np.abs(net).max() < 1e-9 * scale
    sigma = average_stress(snap)
    walls = wall_normal_stress(snap)
    assert sigma[2, 2] < 0 and walls[2] < 0  # compressed along z: negative
    np.testing.assert_allclose(np.diag(sigma), walls, rtol=0, atol=1e-8 * abs(walls[2]))
    cells = octants(snap)
    per_cell = cell_stresses(snap, cells)
    np.testing.assert_allclose(np.einsum("k,kij->ij", cells.fractions, per_cell), sigma,
                               atol=1e-12 * abs(walls[2]))


def test_periodic_contact_across_the_boundary():
    # Two spheres pressed together across x = 0 of a periodic cell; cells split at x = 0.5.
    r, gap_force = 0.06, 3.0
    x = np.array([[0.05, 0.5, 0.5], [0.95, 0.5, 0.5]])
    snap = Snapshot(stage=0, ids=[1, 2], positions=x, radii=[r, r],
                    displacements=np.zeros((2, 3)), box=[0, 1, 0, 1, 0, 1],
                    periodic=[True, True, True], contact_ids=[[1, 2]],
                    contact_forces=[[gap_force, 0, 0]],  # on 1, away from 2 (which sits at -0.05)
                    contact_points=[[1.0, 0.5, 0.5]],  # recorded at the other image on purpose
                    branch_vectors=[[-0.1, 0, 0]]).validate()
    arm1, arm2 = contact_arms(snap)
    np.testing.assert_allclose(arm1, [[-0.05, 0, 0]], atol=1e-15)
    np.testing.assert_allclose(arm2, [[0.05, 0, 0]], atol=1e-15)
    sigma = average_stress(snap)
    assert sigma[0, 0] == pytest.approx(-0.3)  # f·d / V = 3 × (-0.1) / 1
    cells = label_cells(snap, {1: "left", 2: "right"})
    per_cell = cell_stresses(snap, cells)
    np.testing.assert_allclose(per_cell[:, 0, 0], [-0.3, -0.3])  # each half the moment, half V
    assert np.isnan(wall_normal_stress(Snapshot(
        stage=0, ids=[1], positions=[[0.5] * 3], radii=[0.1], displacements=np.zeros((1, 3)),
        box=[0, 1] * 3, periodic=[True, False, False], wall_forces=np.zeros((6, 3))))[0])


def test_wall_stress_needs_wall_forces():
    snap = cubic_lattice((2, 2, 2), 1e-3)
    snap.wall_forces = None
    with pytest.raises(ValueError, match="no wall_forces recorded"):
        wall_normal_stress(snap)


def test_a_cell_member_missing_at_a_later_stage_is_named():
    ref = cubic_lattice((3, 3, 3), 1e-3, stress=(-1, -1, -1))
    cells = octants(ref)
    later = cubic_lattice((3, 3, 3), 1e-3, stress=(-1, -1, -1), first_id=2, stage=4)
    with pytest.raises(ValueError, match="snapshot of stage 4: cell member id 1 is not among"):
        cell_stresses(later, cells)
