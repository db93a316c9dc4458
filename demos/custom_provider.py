"""Writing a PIV provider in a page: softening friction and vanishing dilatancy.

A provider is a factory that takes the ``[provider]`` table of a run configuration and returns
a PIV field: an object with ``drive`` ("local" or "global") that maps a
:class:`~granular_ms.providers.PointQuery` (quadrature points, their γ, the global γ) to two
arrays μ, β. Here μ decays from a peak to the critical-state value and β from β0 to 0 as γ
grows (tension positive: β > 0 dilates)::

    μ(γ) = μ_cv + (μ_peak − μ_cv) exp(−γ/γ0),   β(γ) = β0 exp(−γ/γ0)

Registered under the name ``softening``, it is then used like a built-in provider. A package
would instead declare the factory under the entry-point group ``granular_ms.providers``.

    python demos/custom_provider.py      # prints the final q and μ (pinned by a test)
"""

from dataclasses import dataclass

import numpy as np

from granular_ms import providers
from granular_ms.providers import PointQuery, driving_gamma


@dataclass(frozen=True)
class SofteningField:
    mu_peak: float
    mu_cv: float
    beta0: float
    gamma0: float
    drive: str = "global"

    def __call__(self, query: PointQuery):
        decay = np.exp(-driving_gamma(self, query) / self.gamma0)
        return self.mu_cv + (self.mu_peak - self.mu_cv) * decay, self.beta0 * decay


def softening(mu_peak=1.2, mu_cv=0.9, beta0=0.3, gamma0=0.02, drive="global"):
    return SofteningField(float(mu_peak), float(mu_cv), float(beta0), float(gamma0), drive)


providers.register("softening", softening)

CONFIG = {
    "mesh": {"kind": "box", "lengths": [0.01, 0.01, 0.02], "cells": [2, 2, 2]},
    "material": {"shear_modulus": 2.6e6, "poisson": 0.3},
    "loading": {"confining": 100e3, "axial_strain": 0.1, "steps": 20},
    "provider": {"name": "softening", "mu_peak": 1.2, "mu_cv": 0.9, "beta0": 0.3, "gamma0": 0.02},
    "output": {"dir": "results/custom_provider", "xdmf": False},
}


def main(out_dir=None) -> dict:
    from granular_ms import config
    from granular_ms.multiscale import run_continuum_triaxial

    summary = run_continuum_triaxial(config.from_dict(CONFIG), out_dir=out_dir)
    print(f"peak q = {summary['peak_q']:.6g} Pa, final q = {summary['final_q']:.6g} Pa")
    return summary


if __name__ == "__main__":
    main()
