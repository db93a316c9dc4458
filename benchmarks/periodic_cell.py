"""Speed of the periodic grain cell: isotropic compression and deviatoric increments.

    python benchmarks/periodic_cell.py [--particles 300 1000] [--increments 5] [--seed 1]
        [--out results/periodic_cell]

For each size: a random cell (solid fraction 0.3) is compressed frictionless to 100 kPa
(then friction on), and sheared by ``--increments`` increments of triaxial compression of
ε_s = 0.001 each at servo-held mean stress (inertial number 1e-3), each ending in quasi-static
equilibrium. The kernels are compiled (and cached) before the clock starts. Prints a table
and writes ``periodic_cell.json`` (per size: steps, wall times, particle-steps per second of
the compression and of the increments, the state reached, μ and β per increment) into
``--out``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from granular_ms.dem.params import andrade2011
from granular_ms.dem.periodic_loading import (CellSettings, compress_isotropically,
                                              deviatoric_increment, random_cell)

P = -100e3
STEP = np.diag([0.5, 0.5, -1.0]) * 1e-3


def one(n: int, increments: int, seed: int) -> dict:
    contact = andrade2011(-P, 1e-3)
    cell = random_cell(n, contact, seed=seed)
    t0 = time.perf_counter()
    rec = compress_isotropically(cell, P, CellSettings(compaction_friction=0.0))
    t_comp = time.perf_counter() - t0
    steps_comp = cell.step_count
    t0 = time.perf_counter()
    out = [deviatoric_increment(cell, STEP, P) for _ in range(increments)]
    t_inc = time.perf_counter() - t0
    steps_inc = cell.step_count - steps_comp
    return {
        "particles": n, "dt": cell.dt,
        "compression": {"steps": steps_comp, "wall_time_s": t_comp,
                        "particle_steps_per_s": n * steps_comp / t_comp,
                        "solid_fraction": rec["solid_fraction"], "coordination": rec["coordination"],
                        "p": rec["p"], "q": rec["q"]},
        "increments": {"count": increments, "steps": steps_inc, "wall_time_s": t_inc,
                       "particle_steps_per_s": n * steps_inc / t_inc,
                       "mu": [r["mu"] for r in out], "beta": [r["beta"] for r in out],
                       "max_inertial_number": max(r["inertial_number"] for r in out)},
        "neighbour_rebuilds": int(cell.counters[0]),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, nargs="+", default=[300, 1000])
    ap.add_argument("--increments", type=int, default=5)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("results/periodic_cell"))
    args = ap.parse_args(argv)
    one(30, 1, args.seed)  # compile (or load the cached kernels) before timing
    results = [one(n, args.increments, args.seed) for n in args.particles]
    print(f"{'n':>6} {'comp. steps':>12} {'comp. s':>8} {'p-steps/s':>10} "
          f"{'incr. steps':>12} {'incr. s':>8} {'p-steps/s':>10} {'phi':>6} {'Z':>5}")
    for r in results:
        c, i = r["compression"], r["increments"]
        print(f"{r['particles']:>6} {c['steps']:>12} {c['wall_time_s']:>8.2f} "
              f"{c['particle_steps_per_s']:>10.3g} {i['steps']:>12} {i['wall_time_s']:>8.2f} "
              f"{i['particle_steps_per_s']:>10.3g} {c['solid_fraction']:>6.3f} {c['coordination']:>5.2f}")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "periodic_cell.json").write_text(json.dumps(results, indent=2) + "\n")
    print(f"written {args.out / 'periodic_cell.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
