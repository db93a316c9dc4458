"""The slab limit analysis of granular_ms.dic.slab against the conditions it rests on, and the
manufactured data sets built on it."""

import numpy as np
import pytest

from granular_ms import tensors
from granular_ms.dic import slab
from granular_ms.dic.synthesize import Spec, plan
from granular_ms.errors import InputError


@pytest.mark.parametrize("mu, beta, dip", [(1.5, 0.0, 65.0), (1.56, 0.06, 65.0), (1.6, 0.1, 60.0),
                                           (1.2, 0.0, 62.0), (1.3, -0.05, 55.0)])
def test_the_slab_stress_flows_in_simple_shear_with_the_outer_traction(mu, beta, dip):
    sc = 100e3
    q = float(slab.slab_q(mu, beta, dip, sc))
    assert np.isfinite(q) and q > 0
    band = slab.slab_stress(q, mu, beta, dip, sc)
    a = np.radians(dip)
    n = np.array([np.sin(a), 0, np.cos(a)])
    m = np.array([np.cos(a), 0, -np.sin(a)])
    y = np.array([0.0, 1.0, 0.0])
    outer = np.diag([-sc, -sc, -sc - q])
    # traction continuity across the band
    assert np.allclose(band @ n, outer @ n, rtol=0, atol=1e-6 * sc)
    # on the Drucker-Prager cone q + mu p = 0
    p, qb = tensors.mean_stress(tensors.to_mandel(band)), tensors.deviator_stress(tensors.to_mandel(band))
    assert qb + mu * p == pytest.approx(0.0, abs=1e-6 * sc)
    # the flow direction has no in-plane part (rigid blocks) and the dilatancy beta
    s = band - p * np.eye(3)
    flow = 1.5 * s / qb + beta / 3 * np.eye(3)
    for t1, t2 in ((m, m), (y, y), (m, y)):
        assert t1 @ flow @ t2 == pytest.approx(0.0, abs=1e-12)
    es = np.sqrt(2 / 3) * np.linalg.norm(flow - np.trace(flow) / 3 * np.eye(3))
    assert np.trace(flow) / es == pytest.approx(beta, abs=1e-12)


def test_a_drucker_prager_band_cannot_soften_to_the_homogeneous_q():
    # mu_cv = 1.5 at 100 kPa: the homogeneous flow stress is 300 kPa; no dip lets a band flow
    # below 379 kPa (best dip 65.5 degrees), 400 kPa at 60 degrees
    dips = np.linspace(30, 88, 5801)
    q = slab.slab_q(1.5, 0.0, dips, 100e3)
    assert q.min() == pytest.approx(379.1e3, rel=1e-3)
    assert dips[np.argmin(q)] == pytest.approx(65.45, abs=0.05)
    assert float(slab.slab_q(1.5, 0.0, 60.0, 100e3)) == pytest.approx(400e3, rel=1e-12)
    assert float(slab.homogeneous_q(1.5, 100e3)) == pytest.approx(300e3, rel=1e-12)
    # dilatancy strengthens the band
    assert np.all(np.diff(slab.slab_q(1.5 + np.linspace(0, 0.3, 7), np.linspace(0, 0.3, 7), 65.0, 1e5)) > 0)
    # a band that cannot flow at all
    assert np.isinf(slab.slab_q(1.5, 0.0, 20.0, 1e5))


def test_manufactured_load_after_the_peak_is_the_slab_limit():
    spec = Spec()
    stages, _ = plan(spec)
    for st in stages:
        if st.kind in ("band", "critical"):
            assert st.q == pytest.approx(st.q_slab, rel=1e-12)
            assert st.q_slab > st.q_homogeneous
    assert stages[-1].q == pytest.approx(float(slab.slab_q(spec.mu_cv, 0.0, spec.band_dip, spec.confining)))
    # the homogeneous load of the old data sets stays available
    old = plan(Spec(band_load="homogeneous"))[0]
    assert old[-1].q == pytest.approx(spec.q_of_mu(spec.mu_cv))


def test_a_band_too_dilative_to_flow_below_the_peak_is_refused():
    with pytest.raises(InputError, match="largest q is at stage 6.*flows only below the peak"):
        plan(Spec(band_dip=60.0, beta_gamma=(0.0, 0.03, 0.08, 0.16, 0.26),
                  beta_values=(0.0, 0.5, 0.35, 0.12, 0.0)))
