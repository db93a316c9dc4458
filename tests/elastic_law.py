"""A test-only material law: isotropic linear elasticity, through the law seam alone.

It keeps one state variable, the stress work per unit volume W = ∫ σ : dε (trapezoidal in each
increment, which is exact for a linear law), stores the full Mandel tangent (the seam's default
layout) and reads no parameter from the provider.
"""

import numpy as np

from granular_ms.continuum.law import MaterialLaw
from granular_ms.tensors import IDENTITY_MANDEL


class LinearElastic(MaterialLaw):
    name = "linear-elastic"
    state_variables = {"work": ()}
    tangent_shape = (6, 6)
    params = ()
    output_fields = ("work",)

    def __init__(self, bulk: float, shear: float):
        dev = np.eye(6) - np.outer(IDENTITY_MANDEL, IDENTITY_MANDEL) / 3.0
        self.D = 2.0 * shear * dev + bulk * np.outer(IDENTITY_MANDEL, IDENTITY_MANDEL)

    def update(self, state, deps, params):
        stress = state["stress"] + deps @ self.D.T
        work = state["work"] + 0.5 * np.einsum("ki,ki->k", state["stress"] + stress, deps)
        tangent = np.broadcast_to(self.D.reshape(36), (len(deps), 36))
        return stress, tangent, {"work": work}
