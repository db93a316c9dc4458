"""Measured memory and time of the continuum triaxial against its size: the figures behind
:mod:`granular_ms.estimate`.

    python benchmarks/problem_size.py [--out results/bench] [--quick]

Each case runs in its own process (so that its peak resident memory is its own): a gmsh cylinder
(11 mm × 22 mm) of a given element size and cell type, two load steps of the constant-PIV
triaxial (μ = 1.2, β = 0.2, 5 % axial strain, so that the points yield), with MUMPS or GAMG.
It reports the cells and dofs actually built next to :func:`granular_ms.estimate.continuum_size`'s
count (which builds nothing), the resident memory after the imports, the peak resident memory,
and the wall time per Newton iteration. Prints a table and writes ``problem_size.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

CASES = [  # (cell, size m, linear solver)
    ("hexahedron", 0.003, "mumps"), ("hexahedron", 0.0015, "mumps"), ("hexahedron", 0.001, "mumps"),
    ("hexahedron", 0.0008, "mumps"), ("hexahedron", 0.0015, "gamg"), ("hexahedron", 0.001, "gamg"),
    ("hexahedron", 0.0008, "gamg"), ("hexahedron", 0.0006, "gamg"),
    ("tetrahedron", 0.003, "mumps"), ("tetrahedron", 0.002, "mumps"), ("tetrahedron", 0.0015, "mumps"),
    ("tetrahedron", 0.002, "gamg"), ("tetrahedron", 0.0015, "gamg"),
]
QUICK = [("hexahedron", 0.003, "mumps"), ("hexahedron", 0.0015, "gamg"), ("tetrahedron", 0.003, "mumps")]


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def inner(cell: str, size: float, linear: str) -> None:
    from mpi4py import MPI

    from granular_ms import estimate
    from granular_ms.continuum import meshes
    from granular_ms.continuum.triaxial import TriaxialSolver
    from granular_ms.settings import Loading, Material, SolverOptions
    from granular_ms.providers.constant import ConstantField

    base = _rss_mb()
    comm = MPI.COMM_WORLD
    guess = estimate.continuum_size({"kind": "cylinder", "diameter": 0.011, "height": 0.022,
                                     "size": size, "cell": cell})
    tagged = meshes.cylinder(comm, 0.011, 0.022, size, cell=cell)
    solver = TriaxialSolver(tagged, Material(2.6e6, 0.3), Loading(100e3, 0.05, 2),
                            ConstantField(1.2, 0.2), SolverOptions(linear=linear))
    t = time.perf_counter()
    records = solver.run()
    run_time = time.perf_counter() - t
    its = sum(r.newton_iterations for r in records[1:])
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(json.dumps({
        "cell": cell, "size": size, "linear": solver.linear_solver_name,
        "cells": tagged.num_cells_global, "dofs": solver.num_dofs,
        "estimated_cells": guess.cells, "estimated_dofs": guess.dofs,
        "base_rss_mb": base, "peak_rss_mb": peak, "newton_iterations": its,
        "s_per_newton_iteration": run_time / its,
    }))
    solver.close()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="results/bench")
    p.add_argument("--quick", action="store_true", help="three small cases only")
    p.add_argument("--inner", nargs=3, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.inner:
        inner(args.inner[0], float(args.inner[1]), args.inner[2])
        return
    results = []
    for cell, size, linear in (QUICK if args.quick else CASES):
        done = subprocess.run([sys.executable, __file__, "--inner", cell, str(size), linear],
                              capture_output=True, text=True, env=os.environ)
        if done.returncode != 0:
            print(f"{cell} {size} {linear}: failed\n{done.stderr[-2000:]}", file=sys.stderr)
            continue
        r = json.loads([line for line in done.stdout.splitlines() if line.startswith("{")][-1])
        results.append(r)
        print(f"{r['cell']:>11} {r['size']:>7g} {r['linear']:>6} cells {r['cells']:>7} "
              f"(est. {r['estimated_cells']:>7}) dofs {r['dofs']:>8} (est. {r['estimated_dofs']:>8}) "
              f"base {r['base_rss_mb']:6.0f} MB peak {r['peak_rss_mb']:7.0f} MB "
              f"{r['s_per_newton_iteration']:8.3f} s/it", flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "problem_size.json").write_text(json.dumps({"runs": results}, indent=2) + "\n")
    print(f"written {out / 'problem_size.json'}")


if __name__ == "__main__":
    main()
