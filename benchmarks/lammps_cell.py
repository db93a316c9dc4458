"""The LAMMPS grain cell: packing, a deviatoric drive in increments at constant p, and its cost.

    python benchmarks/lammps_cell.py [--n 200] [--seed 0] [--increments 10] [--es 0.002] [--out DIR]

Builds a :class:`~granular_ms.semiconcurrent.lammps_cell.LammpsCell` (seeded packing at
p = −100 kPa), then drives it with ``--increments`` axisymmetric compression increments of
ε_s = ``--es`` each (z axial), each accepted. Prints, per increment, μ, ε_v, β = ε_v/ε_s, the
final error of p, the equilibrium measures and the steps; then the wall times and the
particle-steps per second, and writes ``lammps_cell.json`` in ``--out`` (if given).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from granular_ms.semiconcurrent.lammps_cell import LammpsCell, LammpsCellSettings
from granular_ms.tensors import to_mandel

P = -100e3


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--increments", type=int, default=10)
    ap.add_argument("--es", type=float, default=0.002)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)

    import lammps

    t0 = time.perf_counter()
    cell = LammpsCell(LammpsCellSettings(n_particles=args.n, mean_stress=P), seed=args.seed)
    t_pack = time.perf_counter() - t0
    pk = cell.packing
    print(f"LAMMPS {lammps.lammps(cmdargs=['-screen', 'none', '-log', 'none']).version()}; "
          f"{args.n} grains, dt = {cell.dt:.3g} s, transit time {cell.transit_time / cell.dt:.0f} steps")
    print(f"packing: {t_pack:.1f} s, {pk['compaction_steps']} + {pk['hold_steps']} steps, "
          f"φ = {pk['solid_fraction']:.4f}, "
          f"z = {pk['coordination']:.2f}, p = {pk['mean_stress']:.0f} Pa, μ = {pk['mu']:.4f}, "
          f"unbalanced {pk['unbalanced']:.2e}")
    inc = to_mandel(np.diag([0.5, 0.5, -1.0]) * args.es)
    rows, steps, t1 = [], 0, time.perf_counter()
    gamma = 0.0
    for k in range(args.increments):
        t = time.perf_counter()
        a = cell.advance(inc, P)
        cell.accept()
        gamma += a.eps_s
        steps += a.info["steps"]
        row = {"gamma": gamma, "mu": a.mu, "eps_v": a.eps_v, "eps_s": a.eps_s, "beta": a.eps_v / a.eps_s,
               "p_error": (a.info["mean_stress"] - P) / abs(P), "converged": a.converged,
               "unbalanced": a.info["unbalanced"], "inertial_number": a.info["inertial_number"],
               "drive_steps": a.info["drive_steps"], "relax_steps": a.info["relax_steps"],
               "wall_s": time.perf_counter() - t}
        rows.append(row)
        print(f"{k + 1:3d} γ = {gamma:.4f} μ = {a.mu:.3f} ε_v = {a.eps_v:+.2e} β = {row['beta']:+.3f} "
              f"p error {row['p_error']:+.2e} unbalanced {a.info['unbalanced']:.1e} I {a.info['inertial_number']:.1e} "
              f"steps {a.info['drive_steps']}+{a.info['relax_steps']} {'ok' if a.converged else 'NOT CONVERGED'} "
              f"{row['wall_s']:.2f} s")
    t_drive = time.perf_counter() - t1
    summary = {"n_particles": args.n, "seed": args.seed, "dt": cell.dt, "packing_s": t_pack, "packing": pk,
               "drive_s": t_drive, "steps": steps, "particle_steps_per_s": args.n * steps / t_drive,
               "increments": rows}
    print(f"drive: {t_drive:.1f} s for {steps} steps, {summary['particle_steps_per_s']:.3g} particle-steps/s")
    cell.close()
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "lammps_cell.json").write_text(json.dumps(summary, indent=1, default=float))
    return summary


if __name__ == "__main__":
    main()
