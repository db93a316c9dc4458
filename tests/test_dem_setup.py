"""Parameter sets, radius distributions and the initial cloud of the built-in DEM."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granular_ms.dem import (
    TABLE1,
    ContactParameters,
    RadiusDistribution,
    andrade2011,
    loose_packing,
    parameter_set,
    stable_time_step,
)
from granular_ms.dem.triaxial import TriaxialConfig


def test_table1_with_stated_stiffness_scaling():
    c = andrade2011(170e3, 1e-3)
    assert c.kn == pytest.approx(TABLE1["k_n"] * 1000 * 170e3 * 1e-3)
    assert c.kt == pytest.approx(TABLE1["k_t"] * 1000 * 170e3 * 1e-3)
    assert (c.mu, c.zeta_n, c.zeta_t) == (0.5, 0.05, 0.05)
    assert c.kn_wall == c.kn and c.zeta_wall == c.zeta_n
    assert parameter_set("andrade2011", 100e3, 2e-3, kappa=500).kn == pytest.approx(1e5)


def test_unknown_parameter_set_lists_known_ones():
    with pytest.raises(ValueError, match="andrade2011"):
        parameter_set("hertz", 1e5, 1e-3)


@pytest.mark.parametrize("bad", [dict(kn=0, kt=1, mu=0.5), dict(kn=1, kt=1, mu=-1),
                                 dict(kn=1, kt=1, mu=0.5, zeta_n=1.0)])
def test_contact_parameters_are_checked(bad):
    with pytest.raises(ValueError, match="ContactParameters"):
        ContactParameters(**bad)


def test_contact_parameters_round_trip():
    c = andrade2011(170e3, 1e-3, local_damping=0.2)
    assert ContactParameters.from_dict(c.to_dict()) == c
    with pytest.raises(ValueError, match="unknown contact parameter"):
        ContactParameters.from_dict({**c.to_dict(), "colour": 1})


@pytest.mark.parametrize("kind", ["uniform", "lognormal", "mono"])
def test_radius_distributions(kind):
    dist = RadiusDistribution(kind, 1e-3, 0.3 if kind != "mono" else 0.0)
    d = dist.sample_diameters(20000, np.random.default_rng(0))
    assert np.median(d) == pytest.approx(1e-3, rel=0.02)
    assert d.max() <= dist.d_max * (1 + 1e-12)
    if kind == "uniform":
        assert d.min() >= 0.7e-3 and d.max() <= 1.3e-3
    with pytest.raises(ValueError, match="radius distribution"):
        RadiusDistribution("weibull")


@pytest.mark.parametrize("n, aspect", [(1800, 1.0), (333, 2.0), (7, 1.0)])
def test_loose_packing_has_no_overlaps_and_fits_the_box(n, aspect):
    pk = loose_packing(n, seed=4, aspect=aspect)
    assert pk.n == n
    d = np.linalg.norm(pk.positions[:, None] - pk.positions[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    assert np.all(d >= pk.radii[:, None] + pk.radii[None])
    lo, hi = pk.box[0::2], pk.box[1::2]
    assert np.all(pk.positions - pk.radii[:, None] >= lo)
    assert np.all(pk.positions + pk.radii[:, None] <= hi)
    lengths = hi - lo
    assert lengths[2] / lengths[0] == pytest.approx(aspect, rel=0.5)
    assert 0.1 < pk.solid_fraction() < 0.3


def test_packing_is_deterministic_for_a_seed():
    a, b, c = loose_packing(200, seed=1), loose_packing(200, seed=1), loose_packing(200, seed=2)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.radii, b.radii)
    assert not np.array_equal(a.radii, c.radii)


def test_time_step_and_strain_rate():
    c = andrade2011(170e3, 1e-3)
    r = np.array([0.4e-3, 0.5e-3])
    m = 2650 * 4 / 3 * math.pi * 0.4e-3 ** 3
    assert stable_time_step(r, 2650, c, 0.1) == pytest.approx(0.1 * math.sqrt(m / c.kn))
    cfg = TriaxialConfig(inertial_number=1e-3)
    # I = rate d50 sqrt(rho / sigma_c)
    assert cfg.strain_rate() * cfg.d50 * math.sqrt(cfg.density / cfg.confining) == pytest.approx(1e-3)
    with pytest.raises(ValueError, match="confining"):
        TriaxialConfig(confining=-1.0)
