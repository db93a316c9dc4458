"""The material-law seam: a law written in the tests drives the unchanged triaxial solver.

The homogeneous triaxial under a confining pressure σ_c is exact on any mesh, so a linear
elastic law must give q = 3G ε_s, p + σ_c = K ε_v and ε_v = (1 − 2ν) ε_a at every step, in one
Newton iteration, however far the platen goes (no yield).
"""

import numpy as np
import pytest
from mpi4py import MPI

from elastic_law import LinearElastic
from granular_ms.continuum import meshes, output
from granular_ms.continuum.triaxial import TriaxialSolver
from granular_ms.providers.constant import ConstantField
from granular_ms.settings import Loading, Material

pytestmark = pytest.mark.mpi

SIGMA_C, G, NU = 100e3, 2.6e6, 0.3
MATERIAL = Material(G, NU)
K = MATERIAL.bulk_modulus


def test_linear_elastic_law_gives_the_analytic_triaxial(shared_tmp):
    comm = MPI.COMM_WORLD
    tagged = meshes.cylinder(comm, 0.011, 0.022, size=0.004, cell="hexahedron")
    solver = TriaxialSolver(tagged, MATERIAL, Loading(SIGMA_C, 0.1, 5), ConstantField(1.2, 0.2),
                            law=LinearElastic(K, G))
    path = shared_tmp / "fields.xdmf"
    try:
        with output.FieldWriter(path, tagged.mesh) as writer:
            records = solver.run(writer)
    finally:
        solver.close()
    assert solver.points.tangent.x.array.size >= 36 * solver.points.n  # sized from the declaration
    for r in records[1:]:
        assert r.newton_iterations == 1
        assert r.q == pytest.approx(3 * G * r.eps_s, rel=1e-8)
        assert r.p + SIGMA_C == pytest.approx(K * r.eps_v, rel=1e-8)
        assert r.eps_v / r.eps_a == pytest.approx(1 - 2 * NU, rel=1e-8)
    last = records[-1]
    assert last.q > 3 * 200e3  # far beyond the Drucker-Prager limit of mu = 1.2 (200 kPa)
    # the law's state variable, committed step by step: W = -σ_c ε_v + (K ε_v² + 3G ε_s²)/2
    work = solver.points.average(solver.state["work"])
    expected = -SIGMA_C * last.eps_v + 0.5 * (K * last.eps_v**2 + 3 * G * last.eps_s**2)
    assert float(work) == pytest.approx(expected, rel=1e-8)
    comm.Barrier()
    xdmf = path.read_text()
    for name in ("u", "stress", "eps_s", "gamma", "work"):
        assert f'<Attribute Name="{name}"' in xdmf
    assert '<Attribute Name="mu"' not in xdmf  # the law declares no parameter to write


class _SofteningElastic(LinearElastic):
    """Elastic with relaxations: a softer shear modulus that converges, then a setting whose
    stress is not finite, where Newton must fail and the solver keep the softer state."""

    def __init__(self, bulk, shear):
        super().__init__(bulk, shear)
        self.own, self.broken = self.D.copy(), False
        self.soft = LinearElastic(bulk, 0.5 * shear).D

    def update(self, state, deps, params):
        stress, tangent, new = super().update(state, deps, params)
        if self.broken:
            stress = np.full_like(stress, np.nan)
        return stress, tangent, new

    def relaxations(self):
        try:
            self.D = self.soft
            yield "half the shear modulus"
            self.broken = True
            yield "no finite stress"
        finally:
            self.D, self.broken = self.own, False


def test_a_converged_step_keeps_the_last_relaxation_that_converges():
    """Every step is solved again in the law's relaxations: the half shear modulus converges
    and is kept (q = 3 (G/2) ε_s of the step's increment on top of the committed state), the
    non-finite one fails and is dropped, and the law gets its own setting back."""
    comm = MPI.COMM_WORLD
    tagged = meshes.cylinder(comm, 0.011, 0.022, size=0.006, cell="hexahedron")
    runs, relaxing = {}, _SofteningElastic(K, G)
    for name, law in (("relaxed", relaxing), ("soft", LinearElastic(K, 0.5 * G))):
        solver = TriaxialSolver(tagged, MATERIAL, Loading(SIGMA_C, 0.01, 2), ConstantField(1.2, 0.2), law=law)
        try:
            runs[name] = solver.run()
        finally:
            solver.close()
    assert relaxing.D is relaxing.own and not relaxing.broken
    for r, soft in zip(runs["relaxed"][1:], runs["soft"][1:]):
        assert r.q == pytest.approx(3 * (0.5 * G) * r.eps_s, rel=1e-8)
        assert r.newton_iterations == 2  # the step and the softer solve; the failed one stops at once
        # the platen force is the kept state's, not the failed iterate's
        assert r.reaction == pytest.approx(soft.reaction, rel=1e-8)
