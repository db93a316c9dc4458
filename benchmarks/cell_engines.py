"""The built-in and the LAMMPS grain cell on the same packing and the same strain path.

    python benchmarks/cell_engines.py [--n 300] [--seeds 1 2] [--es 0.01] [--total 0.15]
                                      [--local-damping 0.0] [--lammps-damping pair] [--out DIR]
    python benchmarks/cell_engines.py --combine DIR1/cell_engines.json DIR2/cell_engines.json ...

The built-in engine prepares the packing (``--n`` spheres of the triaxial's uniform diameters,
d50 = 1 mm, the paper's Table 1 contact law at 100 kPa, compressed isotropically to
p = −100 kPa, then at rest without tangential springs); LAMMPS gets that packing
(:meth:`~granular_ms.semiconcurrent.lammps_cell.LammpsCell.from_periodic_cell`). Both cells are
then driven by axisymmetric compression increments of ε_s = ``--es`` up to ``--total`` at
servo-held p, each accepted. ``--local-damping`` is the built-in engine's Cundall damping while
shearing (LAMMPS has none). ``--lammps-damping``: ``pair`` (``pair_style granular``, every pair
damped at the contact law's ζ, as the built-in engine) or ``reference`` (``gran/hooke/history``,
exact for two spheres of d50 only; see ``LammpsCellSettings.pair_damping``). Prints μ and β of
both per increment, and the differences
(:func:`~granular_ms.semiconcurrent.crosscheck.compare`), also of the moving means over 3
increments, for each seed and for the mean over the seeds; writes ``cell_engines.json`` in
``--out`` (if given). ``--combine`` reads such files (seeds run in separate processes) and
prints and writes the mean over all their seeds.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from granular_ms.dem.periodic_loading import CellSettings
from granular_ms.semiconcurrent.crosscheck import compare, drive_path, prepared_packing
from granular_ms.semiconcurrent.dem_cell import DemGrainCell
from granular_ms.semiconcurrent.lammps_cell import LammpsCell, LammpsCellSettings

P = -100e3
D50 = 1e-3
WINDOW = 3  #: increments of the moving means


def mean_record(records: list[list[dict]]) -> list[dict]:
    """The increment-by-increment mean of μ and of Δε_v over records of the same path (β of the
    mean: the mean Δε_v over the common Δε_s)."""
    out = []
    for rows in zip(*records):
        eps_v = float(np.mean([r["eps_v"] for r in rows]))
        d_es = rows[0]["eps_s"] - (out[-1]["eps_s"] if out else 0.0)
        out.append({"eps_s": rows[0]["eps_s"], "mu": float(np.mean([r["mu"] for r in rows])),
                    "eps_v": eps_v, "beta": eps_v / d_es})
    return out


def table(rows_b, rows_l) -> dict:
    print("   ε_s    μ builtin  μ lammps   rel      β builtin  β lammps")
    for a, b in zip(rows_b, rows_l):
        print(f"{a['eps_s']:7.4f}  {a['mu']:8.4f}  {b['mu']:8.4f}  {(b['mu'] - a['mu']) / a['mu']:+7.3%}  "
              f"{a['beta']:+8.3f}  {b['beta']:+8.3f}")
    diff = compare(rows_b, rows_l)
    print(f"μ: largest relative difference {diff['mu_rel_max']:.2%} (at ε_s = {diff['mu_rel_max_at']:.3f}), "
          f"mean {diff['mu_rel_mean']:.2%}; peaks {diff['peak_mu'][0]:.4f}, {diff['peak_mu'][1]:.4f} "
          f"at ε_s = {diff['peak_eps_s'][0]:.3f}, {diff['peak_eps_s'][1]:.3f}")
    print(f"β past the peak (ε_s ≥ {diff['post_peak_from_eps_s']:.3f}): largest difference "
          f"{diff['beta_abs_max_post_peak']:.3f}")
    smooth = compare(rows_b, rows_l, window=WINDOW)
    print(f"moving means over {WINDOW} increments: μ largest relative difference {smooth['mu_rel_max']:.2%} "
          f"(at ε_s = {smooth['mu_rel_max_at']:.3f}), mean {smooth['mu_rel_mean']:.2%}; β past the peak "
          f"(ε_s ≥ {smooth['post_peak_from_eps_s']:.3f}) largest difference {smooth['beta_abs_max_post_peak']:.3f}")
    return {**diff, "smoothed": {"window": WINDOW, **smooth}}


def combine(paths: list[Path], out: Path | None) -> dict:
    runs = [run for p in paths for run in json.loads(Path(p).read_text())["runs"]]
    print(f"mean over seeds {[r['seed'] for r in runs]} ({runs[0]['n']} spheres):")
    mb, ml = mean_record([r["builtin"] for r in runs]), mean_record([r["lammps"] for r in runs])
    summary = {"runs": runs, "mean": {"builtin": mb, "lammps": ml, "difference": table(mb, ml)}}
    if out:
        out.mkdir(parents=True, exist_ok=True)
        (out / "cell_engines.json").write_text(json.dumps(summary, indent=1, default=float))
    return summary


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=300)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--es", type=float, default=0.01)
    ap.add_argument("--total", type=float, default=0.15)
    ap.add_argument("--local-damping", type=float, default=0.0)
    ap.add_argument("--lammps-damping", choices=("pair", "reference"), default="pair")
    ap.add_argument("--out", type=Path)
    ap.add_argument("--combine", type=Path, nargs="+")
    args = ap.parse_args(argv)
    if args.combine:
        return combine(args.combine, args.out)
    runs = [one_seed(args, seed) for seed in args.seeds]
    summary = {"runs": runs}
    if len(runs) > 1:
        print(f"mean over seeds {args.seeds}:")
        mb, ml = mean_record([r["builtin"] for r in runs]), mean_record([r["lammps"] for r in runs])
        summary["mean"] = {"builtin": mb, "lammps": ml, "difference": table(mb, ml)}
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "cell_engines.json").write_text(json.dumps(summary, indent=1, default=float))
    return summary


def one_seed(args, seed: int) -> dict:
    t0 = time.perf_counter()
    packing = prepared_packing(args.n, P, seed, D50)
    t_pack = time.perf_counter() - t0
    print(f"{args.n} spheres, seed {seed}: packed in {t_pack:.1f} s, φ = {packing.solid_fraction():.4f}, "
          f"z = {packing.coordination_number():.2f}, dt = {packing.dt:.4g} s")
    lammps = LammpsCell.from_periodic_cell(packing, LammpsCellSettings(mean_stress=P, d50=D50,
                                                                       pair_damping=args.lammps_damping))
    builtin = DemGrainCell(packing.copy(), CellSettings(d50=D50, local_damping=args.local_damping))
    t1 = time.perf_counter()
    rows_b = drive_path(builtin, P, args.es, args.total)
    t_b = time.perf_counter() - t1
    t1 = time.perf_counter()
    rows_l = drive_path(lammps, P, args.es, args.total)
    t_l = time.perf_counter() - t1
    lammps.close()
    diff = table(rows_b, rows_l)
    print(f"wall: built-in {t_b:.1f} s, LAMMPS {t_l:.1f} s")
    return {"n": args.n, "seed": seed, "es": args.es, "total": args.total,
            "local_damping": args.local_damping, "lammps_damping": args.lammps_damping, "dt": packing.dt,
            "pack_s": t_pack,
            "builtin_s": t_b, "lammps_s": t_l, "builtin": rows_b, "lammps": rows_l, "difference": diff}


if __name__ == "__main__":
    main()
