"""The cost of the semi-concurrent coupling: the cells' engines, the farm, one FE step.

    python benchmarks/semiconcurrent.py [--particles 225] [--cells 8] [--increments 5] [--out DIR]
    mpirun -n 2 python benchmarks/semiconcurrent.py ...          # the farm on 1 and on 2 ranks

1. **Engines, the same cell.** A built-in periodic cell of ``--particles`` spheres (the DEM
   triaxial's size distribution and contact law at 170 kPa) is compacted frictionless to
   p = −170 kPa; LAMMPS gets the same grains in the same box (rotated so that the box is upper
   triangular, the grains at rest). Both are driven by ``--increments`` increments of triaxial
   compression, ε_s = 0.001 each, at p = −170 kPa, on one core (rank 0): cell-steps (increments)
   per second, DEM steps per increment, particle-steps per second.
2. **The farm.** ``--cells`` prepared cells (copies, made once) driven by the same
   ``--increments`` drives, by a :class:`~granular_ms.semiconcurrent.farm.Farm` on one rank
   (rank 0 alone) and, under ``mpirun -n 2``, on two: wall times, cell-steps per second per
   core, and the efficiency T₁ / (n T_n).
3. **One FE step.** The 2 × 2 × 2 continuum of the semi-concurrent demo (the DNS's box and
   elastic constants) with these cells in its bricks, ``--fe-steps`` load steps of 0.001 axial
   strain: the wall time of a step split into the cells' part (the live provider's query) and
   the rest (the FE solve, assembly, output).

Prints the figures and writes ``semiconcurrent.json`` in ``--out`` (if given).
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

P = -170e3
D_EPS_S = 0.001
#: The DNS's box (m) and elastic constants (its probe, seed 0) for the continuum of part 3.
BOX = (0.01151, 0.01160, 0.01316)
SHEAR, POISSON = 48.75e6, 0.1093


def increment():
    from granular_ms.tensors import to_mandel

    # triaxial compression along z, ε_s = D_EPS_S
    return to_mandel(np.diag([0.5, 0.5, -1.0]) * D_EPS_S)


def prepare(n: int, ids, comm) -> dict:
    """Built-in cells of the elements ``ids`` compacted to P, made over the ranks; every rank
    gets the state of each (element id -> state dict)."""
    from granular_ms.semiconcurrent.dem_cell import DemGrainCell

    mine = {i: DemGrainCell.prepared(i, P, particles=n).cell.state_dict()
            for k, i in enumerate(ids) if k % comm.size == comm.rank}
    return {k: v for d in comm.allgather(mine) for k, v in d.items()}


def builtin_cell(state):
    from granular_ms.dem.periodic import PeriodicCell
    from granular_ms.semiconcurrent.dem_cell import DemGrainCell

    return DemGrainCell(PeriodicCell.from_state_dict(state))


def lammps_twin(state):
    """The same grains in LAMMPS: box rotated to upper triangular, grains at rest."""
    from granular_ms.dem.periodic import PeriodicCell
    from granular_ms.semiconcurrent.lammps_cell import LammpsCell, LammpsCellSettings, _qr_positive

    cell = PeriodicCell.from_state_dict(state)
    q, r = _qr_positive(cell.h)
    positions = cell.positions @ q  # Qᵀ x
    positions = (positions @ np.linalg.inv(r).T % 1.0) @ r.T  # wrapped into the box
    settings = LammpsCellSettings(n_particles=cell.n, mean_stress=P)
    return LammpsCell.from_arrays(positions, 2.0 * cell.radius, r, settings)


def drive(cell, n: int, increments: int, steps_of) -> dict:
    t0 = time.perf_counter()
    steps, mu = 0, []
    for _ in range(increments):
        a = cell.advance(increment(), P)
        if not a.converged:
            raise RuntimeError(f"the cell did not reach equilibrium: {a.info}")
        cell.accept()
        steps += steps_of(a)
        mu.append(a.mu)
    wall = time.perf_counter() - t0
    return {"increments": increments, "wall_s": wall, "cell_steps_per_s": increments / wall,
            "dem_steps_per_increment": steps / increments, "particle_steps_per_s": n * steps / wall,
            "mu": mu}


def engines(states: dict, increments: int) -> dict:
    state = states[min(states)]
    n = len(state["radius"])
    out = {"builtin": drive(builtin_cell(state), n, increments,
                            lambda a: a.info["drive_steps"] + a.info["relax_steps"])}
    import importlib.util

    # (not lammps_available(): its test instance opens on COMM_WORLD, and only rank 0 is here)
    ok = importlib.util.find_spec("lammps") is not None
    why = "the lammps Python module is not installed (scripts/setup installs python3-lammps)"
    if ok:
        twin = lammps_twin(state)
        out["lammps"] = drive(twin, n, increments, lambda a: a.info["steps"])
        twin.close()
    else:
        out["lammps"] = {"skipped": why}
    return out


def farm_time(states: dict, cells: int, increments: int, comm) -> float:
    from granular_ms.semiconcurrent.farm import Farm

    farm = Farm(lambda i, p: builtin_cell(states[i]), comm)
    ids = sorted(states)[:cells]
    mine = [i for k, i in enumerate(ids) if k % comm.size == comm.rank]  # any split: the farm places
    farm.drive({i: (np.zeros(6), P) for i in mine})  # made, not driven (zero increment)
    comm.Barrier()
    t0 = time.perf_counter()
    for _ in range(increments):
        farm.drive({i: (increment(), P) for i in mine})
    comm.Barrier()
    return time.perf_counter() - t0


def fe_step(states: dict, steps: int, comm) -> dict:
    """The semi-concurrent continuum with the prepared cells: seconds per step, cells and rest."""
    from granular_ms import config
    from granular_ms.multiscale import run_continuum
    from granular_ms.providers.constant import ConstantField
    from granular_ms.semiconcurrent.hot import HotElements
    from granular_ms.workflows.semiconcurrent import SemiConcurrentField

    data = {"mesh": {"kind": "box", "lengths": list(BOX), "cells": [2, 2, 2]},
            "material": {"shear_modulus": SHEAR, "poisson": POISSON},
            "loading": {"confining": -P, "axial_strain": D_EPS_S * steps, "steps": steps},
            "solver": {"linear": "mumps"},
            "provider": {"name": "live", "fallback": {"name": "constant", "mu": 1.5, "beta": 0.0}},
            "output": {"xdmf": False}}
    cfg = config.from_dict(data, source="benchmarks/semiconcurrent.py")
    field = SemiConcurrentField(lambda i, p: builtin_cell(states[i]), ConstantField(1.5, 0.0, "global"),
                                HotElements("all"), steps=steps)
    t0 = time.perf_counter()
    run = run_continuum(cfg, comm, None, field=field)
    wall = time.perf_counter() - t0
    cells = max(comm.allgather(field.cell_seconds))
    return {"steps": steps, "ranks": comm.size, "wall_s": wall, "per_step_s": wall / steps,
            "cells_per_step_s": cells / steps, "fe_per_step_s": (wall - cells) / steps,
            "cells_share": cells / wall, "q_final": run.records[-1].q}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=225)
    ap.add_argument("--cells", type=int, default=8)
    ap.add_argument("--increments", type=int, default=5)
    ap.add_argument("--fe-steps", type=int, default=5)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    comm = MPI.COMM_WORLD
    root = comm.rank == 0

    t0 = time.perf_counter()
    states = prepare(args.particles, range(max(args.cells, 8)), comm)  # 8: the bricks of part 3
    t_prep = time.perf_counter() - t0
    if root:
        print(f"prepared {len(states)} cells of {args.particles} spheres at {P / 1e3:g} kPa in "
              f"{t_prep:.1f} s on {comm.size} rank(s)")

    result = {"particles": args.particles, "cells": args.cells, "increments": args.increments,
              "ranks": comm.size, "prepare_s": t_prep}
    if root:
        result["engines"] = engines(states, args.increments)
        for name, e in result["engines"].items():
            if "skipped" in e:
                print(f"{name:8s}: skipped ({e['skipped']})")
            else:
                print(f"{name:8s}: {e['cell_steps_per_s']:.2f} cell-steps/s on one core, "
                      f"{e['dem_steps_per_increment']:.0f} DEM steps per increment, "
                      f"{e['particle_steps_per_s']:.3g} particle-steps/s; mu {e['mu'][0]:.3f} -> {e['mu'][-1]:.3f}")
    comm.Barrier()

    # the farm on rank 0 alone, then on every rank
    one = farm_time(states, args.cells, args.increments, MPI.COMM_SELF) if root else 0.0
    one = comm.bcast(one)
    farm = {"1": {"wall_s": one}}
    if comm.size > 1:
        many = farm_time(states, args.cells, args.increments, comm)
        farm[str(comm.size)] = {"wall_s": many}
    for ranks, f in farm.items():
        n = int(ranks)
        f["cell_steps_per_s_per_core"] = args.cells * args.increments / f["wall_s"] / n
        f["efficiency"] = one / (n * f["wall_s"])
    result["farm"] = farm
    if root:
        for ranks, f in farm.items():
            print(f"farm, {ranks} rank(s): {args.cells} cells x {args.increments} increments in "
                  f"{f['wall_s']:.1f} s, {f['cell_steps_per_s_per_core']:.2f} cell-steps/s per core, "
                  f"efficiency {100 * f['efficiency']:.0f} %")

    fe = fe_step(states, args.fe_steps, comm)
    result["fe_step"] = fe
    if root:
        print(f"one FE step of the 8-brick continuum on {comm.size} rank(s): {fe['per_step_s']:.2f} s, "
              f"cells {fe['cells_per_step_s']:.2f} s ({100 * fe['cells_share']:.0f} %), "
              f"FE and the rest {fe['fe_per_step_s']:.2f} s")
        if args.out is not None:
            args.out.mkdir(parents=True, exist_ok=True)
            (args.out / "semiconcurrent.json").write_text(json.dumps(result, indent=1, default=float))
            print(f"wrote {args.out / 'semiconcurrent.json'}")
    return result


if __name__ == "__main__":
    main()
