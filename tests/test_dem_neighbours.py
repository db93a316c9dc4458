"""Cell-list neighbour pairs and the carrying of tangential springs across rebuilds."""

from __future__ import annotations

import numpy as np
import pytest

from granular_ms.dem.engine import Engine
from granular_ms.dem.neighbours import brute_force_pairs, build_pairs
from granular_ms.dem.packing import RadiusDistribution, loose_packing
from granular_ms.dem.params import ContactParameters


def _cloud(n, seed, spread=0.4):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, 1e-2, (n, 3))
    pos[:, 2] *= 0.3  # flat box: cells of different counts per axis
    radius = 5e-4 * rng.uniform(1 - spread, 1 + spread, n)
    return pos, radius


@pytest.mark.parametrize("n, seed", [(2, 0), (50, 1), (400, 2), (1500, 3)])
def test_pairs_match_brute_force(n, seed):
    pos, radius = _cloud(n, seed)
    skin = 1e-4
    empty_i = np.zeros(0, np.int64)
    pi, pj, spring, pf = build_pairs(pos, radius, skin, empty_i, empty_i, np.zeros((0, 3)))
    got = np.stack([pi, pj], axis=1)
    np.testing.assert_array_equal(got, brute_force_pairs(pos, radius, skin))
    assert spring.shape == (len(pi), 3) and not spring.any()
    assert pf.shape == (len(pi), 3)


def test_pairs_sorted_by_key():
    pos, radius = _cloud(800, 7)
    e = np.zeros(0, np.int64)
    pi, pj, _, _ = build_pairs(pos, radius, 2e-4, e, e, np.zeros((0, 3)))
    key = pi * len(radius) + pj
    assert np.all(np.diff(key) > 0)
    assert np.all(pi < pj)


def test_springs_carried_by_pair_key():
    pos, radius = _cloud(600, 4)
    skin = 2e-4
    e = np.zeros(0, np.int64)
    pi, pj, spring, _ = build_pairs(pos, radius, skin, e, e, np.zeros((0, 3)))
    rng = np.random.default_rng(0)
    spring[:] = rng.normal(size=spring.shape)
    old = {(a, b): s for a, b, s in zip(pi, pj, spring)}
    moved = pos + rng.normal(scale=2e-4, size=pos.shape)  # some pairs appear, some vanish
    qi, qj, carried, _ = build_pairs(moved, radius, skin, pi, pj, spring)
    kept = 0
    for a, b, s in zip(qi, qj, carried):
        if (a, b) in old:
            np.testing.assert_array_equal(s, old[(a, b)])
            kept += 1
        else:
            assert not s.any()
    assert 0 < kept < len(qi)


def test_engine_rebuilds_keep_contacts_and_springs():
    """A sheared packing rebuilds its list many times; the contact set always equals brute force."""
    pk = loose_packing(300, RadiusDistribution("uniform", 1e-3, 0.3), seed=2, gap=0.02)
    c = ContactParameters(kn=1e5, kt=1e5, mu=0.5)
    eng = Engine(pk.positions, pk.radii, c, 2650.0, 2e-7, box=pk.box, skin=5e-5)
    rng = np.random.default_rng(3)
    eng.vel[:] = rng.normal(scale=0.5, size=eng.vel.shape)
    for _ in range(20):
        eng.run(100)
        d = np.linalg.norm(eng.pos[:, None] - eng.pos[None], axis=-1)
        touching = np.triu(d < eng.radius[:, None] + eng.radius[None], k=1)
        listed = {(a, b) for a, b in zip(eng.pair_i, eng.pair_j)}
        assert {(a, b) for a, b in zip(*np.nonzero(touching))} <= listed
    assert eng.counters[0] > 5
    act = eng.active_pairs()
    assert np.any(eng.spring[act] != 0)
