"""Continuum triaxial with constant PIVs: analytic checks of the real dolfinx solve.

A homogeneous triaxial test is represented exactly by any mesh, so the checks are tight:
Hooke's law before yield, the limit deviator q_f = 3μσ_c/(3 − μ), the dilatancy ratio β after
yield, quadratic Newton convergence, and agreement between 1 and 2 ranks.
"""

import csv
import json

import pytest
from mpi4py import MPI

import dolfinx

from granular_ms import config
from granular_ms.continuum import meshes
from granular_ms.continuum.drucker_prager import limit_deviator_triaxial
from granular_ms.continuum.triaxial import ConvergenceError, TriaxialSolver
from granular_ms.multiscale import run_continuum_triaxial
from granular_ms.providers.constant import ConstantField
from granular_ms.providers.table import TableField
from granular_ms.settings import Loading, Material, SolverOptions

pytestmark = pytest.mark.mpi

D, H, SIGMA_C, G, NU, MU, BETA = 0.011, 0.022, 100e3, 2.6e6, 0.3, 1.2, 0.2
MATERIAL = Material(G, NU)
LOADING = Loading(SIGMA_C, 0.05, 10)  # yield near ε_a ≈ 0.03, so steps 1–5 are elastic


def cylinder(cell, comm=MPI.COMM_WORLD):
    return meshes.cylinder(comm, D, H, size=0.004 if cell == "hexahedron" else 0.005, cell=cell)


def solve(tagged, field=ConstantField(MU, BETA), loading=LOADING, options=SolverOptions()):
    s = TriaxialSolver(tagged, MATERIAL, loading, field, options)
    try:
        return s, s.run()
    finally:
        s.close()


@pytest.fixture(scope="module", params=["hexahedron", "tetrahedron"])
def homogeneous(request):
    return request.param, solve(cylinder(request.param))


def test_elastic_part_is_hooke(homogeneous):
    _, (solver, recs) = homogeneous
    K = MATERIAL.bulk_modulus
    for r in recs[1:5]:
        assert r.q == pytest.approx(3 * G * r.eps_s, rel=1e-8)
        assert r.p + SIGMA_C == pytest.approx(K * r.eps_v, rel=1e-8)
        assert r.eps_v / r.eps_a == pytest.approx(1 - 2 * NU, rel=1e-8)  # uniaxial stress increment
        assert r.newton_iterations == 1


def test_limit_deviator_and_dilatancy(homogeneous):
    _, (solver, recs) = homogeneous
    q_f = limit_deviator_triaxial(MU, SIGMA_C)
    assert q_f == pytest.approx(200e3)
    assert recs[-1].q == pytest.approx(q_f, rel=5e-3)
    assert max(r.q for r in recs) <= q_f * (1 + 1e-9)
    for a, b in zip(recs[-3:-1], recs[-2:]):
        ratio = (b.eps_v - a.eps_v) / (b.eps_s - a.eps_s)
        assert ratio == pytest.approx(BETA, rel=1e-2)
    assert recs[-1].eps_v > recs[-3].eps_v  # dilating


def test_reaction_is_platen_stress_times_area(homogeneous):
    _, (solver, recs) = homogeneous
    import ufl

    from granular_ms.continuum import compat

    one = dolfinx.fem.Constant(solver.mesh, 1.0)
    ds = ufl.Measure("ds", domain=solver.mesh, subdomain_data=solver.facet_tags)
    area = solver.comm.allreduce(dolfinx.fem.assemble_scalar(compat.form(one * ds(meshes.TOP))), op=MPI.SUM)
    for r in (recs[0], recs[3], recs[-1]):
        sigma_zz = r.p - 2.0 / 3.0 * r.q  # axial stress of a triaxial compression state
        assert r.reaction == pytest.approx(sigma_zz * area, rel=1e-8)


def test_newton_converges_quadratically(homogeneous):
    _, (solver, recs) = homogeneous
    plastic = recs[-1]
    assert 2 <= plastic.newton_iterations <= 5
    res = plastic.residuals[0]
    assert res[-1] < 1e-9
    # quadratic: each residual is bounded by a constant times the square of the previous one
    tail = [r for r in res[1:] if r > 1e-14]
    for r0, r1 in zip(tail, tail[1:]):
        assert r1 <= 10.0 * r0**2, res
    assert max(r.newton_iterations for r in recs) <= 5


def test_lowered_friction_projects_stress_onto_new_cone():
    """μ drops from 1.2 to 0.9 once γ exceeds 0.03: the next step returns to the new cone."""
    field = TableField([0.0, 0.03, 0.0301], [1.2, 1.2, 0.9], [0.2, 0.2, 0.0], drive="global")
    solver, recs = solve(cylinder("hexahedron"), field, Loading(SIGMA_C, 0.06, 12))
    assert max(r.q for r in recs) == pytest.approx(limit_deviator_triaxial(1.2, SIGMA_C), rel=1e-6)
    assert recs[-1].q == pytest.approx(limit_deviator_triaxial(0.9, SIGMA_C), rel=5e-3)
    assert recs[-1].eps_v == pytest.approx(recs[-2].eps_v, rel=1e-6)  # β = 0: no more dilation


def test_ranks_agree_with_serial():
    """Curves on all ranks of COMM_WORLD equal a serial (COMM_SELF) solve to 1e-8 relative."""
    loading = Loading(SIGMA_C, 0.04, 6)
    _, par = solve(cylinder("hexahedron", MPI.COMM_WORLD), loading=loading)
    _, ser = solve(cylinder("hexahedron", MPI.COMM_SELF), loading=loading)
    for a, b in zip(par, ser):
        for name in ("eps_a", "eps_v", "eps_s", "p", "q", "reaction"):
            x, y = getattr(a, name), getattr(b, name)
            # stresses against the confining pressure: q at the isotropic start is the round-off
            # of the averaged stress (3e-11 Pa on one rank, 0 on two)
            scale = SIGMA_C if name in ("p", "q") else 1.0
            assert x == pytest.approx(y, rel=1e-8, abs=1e-12 * max(scale, abs(y))), name


def test_gamg_and_continuum_tangent_reach_the_same_limit():
    loading = Loading(SIGMA_C, 0.04, 6)
    _, ref = solve(cylinder("hexahedron"), loading=loading)
    _, gamg = solve(cylinder("hexahedron"), loading=loading, options=SolverOptions(linear="gamg"))
    _, cont = solve(cylinder("hexahedron"), loading=loading, options=SolverOptions(tangent="continuum"))
    for a, b, c in zip(ref, gamg, cont):
        assert b.q == pytest.approx(a.q, rel=1e-6)
        assert c.q == pytest.approx(a.q, rel=1e-6)
    assert sum(r.newton_iterations for r in cont) >= sum(r.newton_iterations for r in ref)


def test_step_cutting_gives_up_with_a_clear_error():
    with pytest.raises(ConvergenceError, match=r"step \d+: Newton did not converge .* after 2 cuts"):
        solve(cylinder("hexahedron"), loading=Loading(SIGMA_C, 0.05, 5),
              options=SolverOptions(max_iterations=1, max_cuts=2))


def test_config_run_writes_curves_summary_and_fields(shared_tmp):
    cfg = config.from_dict({
        "mesh": {"kind": "cylinder", "diameter": D, "height": H, "cell": "hexahedron", "size": 0.004},
        "material": {"shear_modulus": G, "poisson": NU},
        "loading": {"confining": SIGMA_C, "axial_strain": 0.05, "steps": 10},
        "provider": {"name": "constant", "mu": MU, "beta": BETA},
        "output": {"dir": str(shared_tmp / "run")},
    })
    summary = run_continuum_triaxial(cfg)
    MPI.COMM_WORLD.Barrier()
    out = shared_tmp / "run"
    with open(out / "curves.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["step", "eps_a", "eps_v", "eps_s", "p", "q", "reaction"]
    assert len(rows) == 11 and float(rows[0]["p"]) == pytest.approx(-SIGMA_C)
    saved = json.loads((out / "summary.json").read_text())
    for key in ("peak_q", "final_q", "steps", "newton_iterations", "max_newton_iterations",
                "dofs", "ranks", "wall_time_s", "dolfinx"):
        assert key in saved
    assert saved["peak_q"] == pytest.approx(summary["peak_q"]) == pytest.approx(200e3, rel=5e-3)
    assert saved["ranks"] == MPI.COMM_WORLD.size
    xdmf = (out / "fields.xdmf").read_text()
    for name in ("u", "stress", "eps_s", "gamma", "mu", "beta"):
        assert f'<Attribute Name="{name}"' in xdmf
    assert xdmf.count('<Attribute Name="stress"') == 11  # one per step, step 0 included


def test_bad_configuration_names_the_field():
    mesh = {"kind": "cylinder", "diameter": D, "height": H, "size": 0.004}
    with pytest.raises(config.ConfigError, match=r"\[loading\] unknown key\(s\) \['confinig'\]"):
        config.from_dict({"mesh": mesh, "material": {"shear_modulus": G}, "provider": {"name": "constant"},
                          "loading": {"confinig": 1.0, "axial_strain": 0.1, "steps": 2}})
    with pytest.raises(config.ConfigError, match=r"\[material\] shear_modulus = -1.0: must be > 0 \(Pa\)"):
        config.from_dict({"mesh": mesh, "material": {"shear_modulus": -1.0}, "provider": {"name": "constant"},
                          "loading": {"confining": 1.0, "axial_strain": 0.1, "steps": 2}})


def test_rough_platens():
    """With ν = 0 there is no lateral expansion to restrain: rough platens give the
    homogeneous answer q = E |ε_a|; with ν = 0.3 they stiffen the elastic response."""
    loading = Loading(SIGMA_C, 0.004, 2, platens="rough")
    s = TriaxialSolver(cylinder("hexahedron"), Material(G, 0.0), loading, ConstantField(MU, BETA))
    recs = s.run()
    s.close()
    E = 2 * G
    assert recs[-1].q == pytest.approx(E * abs(recs[-1].eps_a), rel=1e-8)
    assert recs[-1].eps_v == pytest.approx(recs[-1].eps_a, rel=1e-8)
    _, free = solve(cylinder("hexahedron"), loading=Loading(SIGMA_C, 0.004, 2))
    _, rough = solve(cylinder("hexahedron"), loading=loading)
    assert rough[-1].reaction < free[-1].reaction < 0  # a larger compressive platen force


def test_a_rank_without_cells_takes_part():
    """A mesh of one brick on every rank of COMM_WORLD: under mpirun -n 2 one rank owns no cell
    and no point, and the run still gives the homogeneous answer (as a serial solve)."""
    loading = Loading(SIGMA_C, 0.04, 6)
    comm = MPI.COMM_WORLD
    one_brick = meshes.box(comm, (D, D, H), (1, 1, 1))
    solver, recs = solve(one_brick, loading=loading)
    assert comm.allreduce(solver.points.n, op=MPI.SUM) == 8  # 2 × 2 × 2 Gauss points
    assert recs[-1].q == pytest.approx(limit_deviator_triaxial(MU, SIGMA_C), rel=5e-3)
    _, ser = solve(meshes.box(MPI.COMM_SELF, (D, D, H), (1, 1, 1)), loading=loading)
    for a, b in zip(recs, ser):
        assert a.q == pytest.approx(b.q, rel=1e-10, abs=1e-6)
        assert a.eps_v == pytest.approx(b.eps_v, rel=1e-10, abs=1e-15)
