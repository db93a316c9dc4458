"""demos/custom_provider.py: a user-written provider, registered by name, drives a continuum run."""

from __future__ import annotations

import pytest

import dolfinx  # noqa: F401 - a missing dolfinx fails the module here
from demo_scripts import load_demo


def test_custom_provider_demo(tmp_path):
    demo = load_demo("custom_provider.py")
    from granular_ms import providers

    assert "softening" in providers.available()
    summary = demo.main(tmp_path)
    assert summary["steps"] == 20
    # pinned figure of the demo
    assert summary["final_q"] == pytest.approx(129148, rel=1e-3)
    # softening: the final q is the limit deviator q_f = 3 μ σ_c / (3 − μ) of a μ between μ_cv
    # and μ_peak, and lies below the peak
    sc = demo.CONFIG["loading"]["confining"]
    mu = 3 * summary["final_q"] / (3 * sc + summary["final_q"])
    assert demo.CONFIG["provider"]["mu_cv"] < mu < demo.CONFIG["provider"]["mu_peak"]
    assert summary["final_q"] < summary["peak_q"]
