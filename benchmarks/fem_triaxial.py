"""Benchmark of the continuum triaxial: cost of a Newton iteration against one elastic solve.

    python benchmarks/fem_triaxial.py [--size 0.0015] [--steps 20] [--ranks 1 2] [--out results/bench]

For each rank count it runs (under mpirun) the constant-PIV triaxial of a hexahedral cylinder
(11 mm × 22 mm) and reports dofs, Newton iterations per step, wall time per Newton iteration
(strain evaluation, return map, residual and Jacobian assembly, factorisation and solve), and
the time of one elastic assemble + solve of the same mesh as the peer figure, with their ratio,
and the Krylov iterations per Newton iteration against those of the elastic solve.
Prints a table and writes ``fem_triaxial.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path


def inner(args) -> None:
    import numpy as np
    from mpi4py import MPI

    from granular_ms.continuum import compat, meshes
    from granular_ms.continuum.triaxial import TriaxialSolver
    from granular_ms.settings import Loading, Material, SolverOptions
    from granular_ms.providers.constant import ConstantField

    comm = MPI.COMM_WORLD
    tagged = meshes.cylinder(comm, 0.011, 0.022, args.size, cell="hexahedron")
    solver = TriaxialSolver(tagged, Material(2.6e6, 0.3), Loading(100e3, 0.05, args.steps),
                            ConstantField(1.2, 0.2), SolverOptions(linear=args.linear))

    # peer figure: one elastic assemble + solve (the work of a linear-elastic step); the law's
    # tangent at the initial state with a cone too wide to reach (μ = 1000) is the elastic one
    n = solver.points.n
    _, elastic, _ = solver.law.update(solver.state, np.zeros((n, 6)), {"mu": np.full(n, 1e3), "beta": np.zeros(n)})
    solver.points.set_tangent(elastic)
    rhs, x = solver.b.duplicate(), solver.b.duplicate()
    rhs.set(1.0)
    times = []
    for _ in range(3):
        comm.Barrier()
        t = time.perf_counter()
        compat.assemble_matrix_into(solver.A, solver.J, solver.bcs)
        solver.ksp.solve(rhs, x)
        comm.Barrier()
        times.append(time.perf_counter() - t)
    elastic_time = min(times)
    elastic_krylov = solver.ksp.getIterationNumber()

    comm.Barrier()
    t = time.perf_counter()
    records = solver.run()
    comm.Barrier()
    run_time = time.perf_counter() - t
    its = [r.newton_iterations for r in records[1:]]
    # every step also evaluates one residual more than it solves
    per_iteration = run_time / sum(its)
    if comm.rank == 0:
        print(json.dumps({
            "ranks": comm.size, "dofs": solver.num_dofs, "steps": args.steps,
            "newton_iterations_per_step": its, "newton_iterations": sum(its),
            "run_time_s": run_time, "time_per_newton_iteration_s": per_iteration,
            "elastic_assemble_solve_s": elastic_time,
            "elastic_krylov_iterations": elastic_krylov, "krylov_iterations": solver.linear.iterations,
            "preconditioner_setups": solver.linear.setups,
            "ratio_newton_iteration_to_elastic_solve": per_iteration / elastic_time,
            "linear_solver": solver.linear_solver_name, "peak_q": max(r.q for r in records),
            "dolfinx": compat.DOLFINX_VERSION,
        }))
    solver.close()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", type=float, default=0.0015, help="element size, m")
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    p.add_argument("--linear", default="mumps")
    p.add_argument("--out", default="results/bench")
    p.add_argument("--inner", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.inner:
        inner(args)
        return
    results = []
    for n in args.ranks:
        cmd = ["mpirun", "--allow-run-as-root", "--oversubscribe", "-n", str(n), sys.executable, __file__,
               "--inner", "--size", str(args.size), "--steps", str(args.steps), "--linear", args.linear]
        print(f"running on {n} rank(s) ...", flush=True)
        done = subprocess.run(cmd, capture_output=True, text=True, env=os.environ)
        if done.returncode != 0:
            sys.exit(f"benchmark on {n} ranks failed:\n{done.stderr[-3000:]}")
        results.append(json.loads([line for line in done.stdout.splitlines() if line.startswith("{")][-1]))
    print(f"{'ranks':>5} {'dofs':>8} {'its/step (max)':>15} {'s/Newton it':>12} {'s/elastic solve':>16} "
          f"{'ratio':>6} {'run s':>7} {'Krylov/it':>9} {'elastic':>7}")
    for r in results:
        print(f"{r['ranks']:>5} {r['dofs']:>8} {max(r['newton_iterations_per_step']):>15} "
              f"{r['time_per_newton_iteration_s']:>12.4f} {r['elastic_assemble_solve_s']:>16.4f} "
              f"{r['ratio_newton_iteration_to_elastic_solve']:>6.2f} {r['run_time_s']:>7.2f} "
              f"{r['krylov_iterations'] / r['newton_iterations']:>9.1f} {r['elastic_krylov_iterations']:>7}")
    report = {"runs": results}
    by = {r["ranks"]: r for r in results}
    if 1 in by and 2 in by:
        report["speedup_2_ranks"] = by[1]["run_time_s"] / by[2]["run_time_s"]
        print(f"2-rank speed-up of the whole run: {report['speedup_2_ranks']:.2f}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "fem_triaxial.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"written {out / 'fem_triaxial.json'}")


if __name__ == "__main__":
    main()
