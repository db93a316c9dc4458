"""What a Drucker–Prager cylinder with a planar weak band carries, against the slab limit.

    python benchmarks/band_capacity.py [--out results/bench] [--quick]
    mpirun -n 2 python benchmarks/band_capacity.py --case 1.57 0.07 1.82 0.318
    python benchmarks/band_capacity.py --case 1.5 0 2.6 0 --law slip [--viscosity 0.1] [--height 0.03]

The manufactured DIC experiments take the load after localisation from a limit analysis of a
weak slab between rigid blocks (:func:`granular_ms.dic.slab.slab_q`). This script asks the
continuum itself: the gmsh cylinder of the default experiment (11 mm × 22 mm, 100 kPa,
G = 2.6 MPa, ν = 0.3, tetrahedra of the diameter / 5.5) with a 3 mm band dipping 65° through
its centre (the elements whose centre lies in it) of constant μ_b and β_b, and the rest of
constant μ_out and β_out, loaded to 12 % axial strain in 24 steps. It prints, per case, the
q of the last steps next to the slab limit of the band, its value at β = 0 and the homogeneous
flow stress of μ_b, and writes ``band_capacity.json``. The outside at μ = 2.6 (it never
yields) is the slab analysis's rigid block; the outside at the friction it had at the peak of
the default set (μ = 1.82, β = 0.318) is what the multiscale model gives it.

``--law slip`` gives the band the slip-plane law instead (:mod:`granular_ms.continuum.plane_slip`,
overstress modulus ``--viscosity`` times G) on a cylinder whose elements lie wholly in the band
or out of it (:func:`granular_ms.continuum.meshes.cylinder` with ``band``).
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

import numpy as np

CONFINING, SHEAR, POISSON = 100e3, 2.6e6, 0.3
DIAMETER, HEIGHT, DIP, THICKNESS = 0.011, 0.022, 65.0, 0.003
CASES = [  # (mu_band, beta_band, mu_outside, beta_outside)
    (1.5, 0.0, 2.6, 0.0), (1.57, 0.07, 2.6, 0.0), (1.5, 0.0, 1.82, 0.318), (1.53, 0.03, 1.82, 0.318),
    (1.57, 0.07, 1.82, 0.318),
]
QUICK = [(1.57, 0.07, 2.6, 0.0), (1.57, 0.07, 1.82, 0.318)]


class PlanarBand:
    """PIVs of a planar band through the cylinder's centre: (μ_b, β_b) in it, (μ_out, β_out) elsewhere."""

    drive = "global"

    def __init__(self, mu_band, beta_band, mu_out, beta_out, height: float = HEIGHT):
        a = np.radians(DIP)
        self.normal = np.array([np.sin(a), 0.0, np.cos(a)])
        self.centre = np.array([0.0, 0.0, 0.5 * height])
        self.values = (mu_band, beta_band, mu_out, beta_out)

    def inside(self, points):
        """True for points (m) within the band."""
        return np.abs((np.asarray(points) - self.centre) @ self.normal) <= 0.5 * THICKNESS

    def __call__(self, query):
        mu_b, beta_b, mu_o, beta_o = self.values
        inside = self.inside(query.cell_centres)
        return np.where(inside, mu_b, mu_o), np.where(inside, beta_b, beta_o)


def run_case(case, divisions: float, comm, law: str = "drucker-prager", viscosity: float = 0.1,
             height: float = HEIGHT) -> dict:
    from granular_ms.continuum import meshes
    from granular_ms.continuum.plane_slip import BandSlip
    from granular_ms.continuum.triaxial import Loading, Material, SolverOptions, TriaxialSolver
    from granular_ms.dic import slab

    t0 = time.perf_counter()
    field = PlanarBand(*case, height=height)
    material = Material(SHEAR, POISSON)
    band, band_law = None, None
    if law == "slip":
        band = (field.centre, field.normal, THICKNESS)
        band_law = BandSlip(material.bulk_modulus, material.shear_modulus, field.inside, field.normal,
                            viscosity=viscosity * SHEAR)
    tagged = meshes.cylinder(comm, DIAMETER, height, DIAMETER / divisions, "tetrahedron", band=band)
    solver = TriaxialSolver(tagged, material, Loading(CONFINING, 0.12, 24), field,
                            SolverOptions(linear="mumps"), law=band_law)
    try:
        solver.run()
    finally:
        solver.close()
    q = [r.q for r in solver.records]
    mu_b, beta_b, mu_o, beta_o = case
    return {"law": law, "viscosity": viscosity if law == "slip" else None, "height": height,
            "mu_band": mu_b, "beta_band": beta_b, "mu_outside": mu_o, "beta_outside": beta_o,
            "q_steps": q, "q_last_steps": q[-4:], "q_max": max(q),
            "slab": float(slab.slab_q(mu_b, beta_b, DIP, CONFINING)),
            "slab_beta_0": float(slab.slab_q(mu_b, 0.0, DIP, CONFINING)),
            "homogeneous": float(slab.homogeneous_q(mu_b, CONFINING)),
            "wall_time_s": time.perf_counter() - t0}


def main(argv=None) -> list[dict]:
    from mpi4py import MPI

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="results/bench", help="directory of band_capacity.json")
    parser.add_argument("--quick", action="store_true", help=f"only the cases {QUICK}")
    parser.add_argument("--case", nargs=4, type=float, metavar=("MU_B", "BETA_B", "MU_OUT", "BETA_OUT"),
                        help="one case instead of the table")
    parser.add_argument("--divisions", type=float, default=5.5, help="element size = diameter / this")
    parser.add_argument("--law", choices=("drucker-prager", "slip"), default="drucker-prager",
                        help="the band's law")
    parser.add_argument("--viscosity", type=float, default=0.1, help="slip law: overstress modulus / G")
    parser.add_argument("--height", type=float, default=HEIGHT, help="specimen height, m")
    args = parser.parse_args(argv)
    comm = MPI.COMM_WORLD
    cases = [tuple(args.case)] if args.case else (QUICK if args.quick else CASES)
    results = []
    for k, case in enumerate(cases, 1):
        r = run_case(case, args.divisions, comm, args.law, args.viscosity, args.height)
        results.append(r)
        if comm.rank == 0:
            print(f"[{k}/{len(cases)}] {r['law']} band mu {r['mu_band']:.3f} beta {r['beta_band']:.3f}, outside mu "
                  f"{r['mu_outside']:.3f} beta {r['beta_outside']:.3f}: "
                  f"q at the end {r['q_last_steps'][-1] / 1e3:.1f} kPa, "
                  f"slab {r['slab'] / 1e3:.1f} kPa (beta 0: {r['slab_beta_0'] / 1e3:.1f}), homogeneous "
                  f"{r['homogeneous'] / 1e3:.1f} kPa ({r['wall_time_s']:.0f} s)", flush=True)
    if comm.rank == 0:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "band_capacity.json").write_text(json.dumps({"ranks": comm.size, "divisions": args.divisions,
                                                           "cases": results}, indent=2))
        print(f"written {out / 'band_capacity.json'}")
    return results


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    main()
