"""The material-law seam: a law written in the tests drives the unchanged triaxial solver.

The homogeneous triaxial under a confining pressure σ_c is exact on any mesh, so a linear
elastic law must give q = 3G ε_s, p + σ_c = K ε_v and ε_v = (1 − 2ν) ε_a at every step, in one
Newton iteration, however far the platen goes (no yield).
"""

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
