"""A third-party PIV provider: μ and β constant in horizontal layers of the FE box.

Registered under the entry-point group ``granular_ms.providers`` as ``layered``::

    [provider]
    name = "layered"
    mu = [1.2, 0.8]     # bottom layer first
    beta = [0.3, 0.1]
"""

import numpy as np


class LayeredField:
    drive = "global"

    def __init__(self, mu, beta):
        self.mu = np.asarray(mu, dtype=float)
        self.beta = np.asarray(beta, dtype=float)
        if self.mu.shape != self.beta.shape or self.mu.ndim != 1 or not len(self.mu):
            raise ValueError("layered: mu and beta must be lists of the same length")

    def __call__(self, query):
        lo, hi = query.bounds[0, 2], query.bounds[1, 2]
        z = (query.cell_centres[:, 2] - lo) / (hi - lo)
        layer = np.clip((z * len(self.mu)).astype(int), 0, len(self.mu) - 1)
        return self.mu[layer], self.beta[layer]


def layered(mu, beta):
    """Factory: the ``[provider]`` table's keys are its arguments."""
    return LayeredField(mu, beta)
