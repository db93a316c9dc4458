"""Energy balance of the built-in DEM.

Without damping and friction, the kinetic energy plus the energy of the normal and wall springs
of a bouncing packing is conserved by velocity Verlet to 1e-4 (relative) over many collisions.
With friction the total can only go down (sliding, and tangential springs released when a
contact opens, dissipate energy).
"""

from __future__ import annotations

import numpy as np
import pytest

from granular_ms.dem.engine import Engine, stable_time_step
from granular_ms.dem.packing import RadiusDistribution, loose_packing
from granular_ms.dem.params import ContactParameters


def _gas(mu, n=216, seed=5, speed=1.0, dt_factor=0.02):
    pk = loose_packing(n, RadiusDistribution("uniform", 1e-3, 0.3), seed=seed, gap=0.05)
    c = ContactParameters(kn=1e5, kt=1e5, mu=mu, zeta_n=0.0, zeta_t=0.0, zeta_wall=0.0)
    dt = stable_time_step(pk.radii, 2650.0, c, dt_factor)
    e = Engine(pk.positions, pk.radii, c, 2650.0, dt, box=pk.box)
    rng = np.random.default_rng(seed)
    e.vel[:] = rng.normal(size=(n, 3)) * speed
    e.omega[:] = rng.normal(size=(n, 3)) * speed / 1e-3
    e.refresh_forces()
    return e


def test_energy_conserved_without_damping_and_friction():
    e = _gas(mu=0.0)
    e0 = e.total_energy()
    elastic_share = []
    worst = 0.0
    for _ in range(60):
        e.run(500)
        elastic_share.append(e.elastic_energy() / e0)
        worst = max(worst, abs(e.total_energy() / e0 - 1.0))
    collisions = e.counters[0]
    assert collisions > 20  # many neighbour rebuilds: the particles really moved about
    assert max(elastic_share) > 1e-3  # energy went through the springs and came back
    assert worst < 1e-4


def test_energy_never_increases_with_friction():
    e = _gas(mu=0.5)
    last = e.total_energy()
    e0 = last
    for _ in range(30):
        e.run(500)
        now = e.total_energy()
        assert now <= last * (1 + 1e-4)
        last = now
    assert last < e0  # something was dissipated


def test_energy_is_separately_accounted():
    """Kinetic energy includes rotation: a lone spinning sphere has ½ I ω²."""
    c = ContactParameters(kn=1e5, kt=1e5, mu=0.5)
    e = Engine([[0.0, 0.0, 0.0]], [1e-3], c, 2650.0, 1e-7)
    e.omega[0] = [0.0, 0.0, 100.0]
    m = 2650.0 * 4.0 / 3.0 * np.pi * 1e-9
    assert e.kinetic_energy() == pytest.approx(0.5 * 0.4 * m * 1e-6 * 1e4)
    e.run(100)
    assert e.kinetic_energy() == pytest.approx(0.5 * 0.4 * m * 1e-6 * 1e4)
    assert e.elastic_energy() == 0.0
