"""``granular-ms demo``: the paper's two multiscale computations, end to end.

``granular-ms demo dem-multiscale --out DIR [--cells 8|1] [--particles N] ...`` runs the
built-in DEM triaxial (cached in ``DIR/dem``), the PIV extraction, the 8-brick continuum and the
comparison (:mod:`granular_ms.workflows.dem_multiscale`); ``--cells`` restricts it to one
variant (default: both, 8 octants and the whole sample as one cell).

``granular-ms demo experiment-multiscale --out DIR [--data DIR] ...`` analyses a DIC data set
(by default a manufactured Hostun-like one written into ``DIR/data``), calibrates, runs the
gmsh cylinder and compares (:mod:`granular_ms.workflows.experiment_multiscale`).

Both run under ``mpirun -n N`` (serial parts on rank 0, files written by rank 0) and print
where the figures are.
"""

from __future__ import annotations

import argparse
import logging

log = logging.getLogger(__name__)


def add_dem_arguments(p: argparse.ArgumentParser, out_default: str | None = None) -> None:
    """Options of the DEM multiscale demo (shared with ``demos/dem_multiscale.py``)."""
    from granular_ms.workflows.dem_multiscale import DemMultiscaleConfig

    d = DemMultiscaleConfig()
    p.add_argument("--out", required=out_default is None, default=out_default, metavar="DIR",
                   help="output directory (the DEM run is cached in DIR/dem)"
                   + (f" (default {out_default})" if out_default else ""))
    p.add_argument("--cells", type=int, choices=(8, 1), action="append",
                   help="unit cells: 8 octants or 1 (the whole sample); repeat for both "
                   "(default: both)")
    p.add_argument("--particles", type=int, default=d.particles, help=f"spheres (default {d.particles})")
    p.add_argument("--confining", type=float, default=d.confining, help=f"Pa (default {d.confining:g})")
    p.add_argument("--axial-strain", type=float, default=d.axial_strain,
                   help=f"final axial strain (default {d.axial_strain})")
    p.add_argument("--snapshot-spacing", type=float, default=d.snapshot_spacing,
                   help=f"axial strain between recorded DEM stages (default {d.snapshot_spacing})")
    p.add_argument("--seed", type=int, default=d.seed, help=f"packing seed (default {d.seed})")
    p.add_argument("--inertial-number", type=float, default=d.inertial_number,
                   help=f"DEM shearing rate as an inertial number (default {d.inertial_number:g})")
    p.add_argument("--block-steps", type=int, default=d.block_steps,
                   help=f"DEM steps per compiled block (default {d.block_steps})")
    p.add_argument("--elastic", choices=("probe", "fit"), default=d.elastic,
                   help="K, G from the DEM's small-strain probes of the consolidated packing "
                   f"(probe) or fitted to the linear part of the shearing (fit) (default {d.elastic})")
    p.add_argument("--probe-strain", type=float, default=d.probe_strain,
                   help=f"amplitude of the DEM's elastic probes (default {d.probe_strain:g}; half "
                   "of it checks linearity)")
    p.add_argument("--elastic-fraction", type=float, default=d.elastic_fraction,
                   help="linear part (mu held, and the fit): the stages before q exceeds this "
                   f"fraction of the peak (default {d.elastic_fraction})")
    p.add_argument("--elastic-range", choices=("hold", "raw"), default=d.elastic_range,
                   help="mu over the linear part: held at its value where the DEM leaves it "
                   f"(hold) or the DEM's from the first stage (raw) (default {d.elastic_range})")
    p.add_argument("--drive", choices=("local", "global"), default=d.drive,
                   help=f"PIV look-up by the point's or the sample's gamma (default {d.drive})")
    p.add_argument("--smooth", type=int, default=d.smooth,
                   help=f"beta smoothing window, odd number of stages (default {d.smooth}: none)")
    p.add_argument("--steps-per-stage", type=int, default=d.steps_per_stage,
                   help=f"continuum load steps per DEM stage (default {d.steps_per_stage})")
    p.add_argument("--linear-solver", default=d.linear_solver, help=f"(default {d.linear_solver})")
    p.add_argument("--xdmf", action="store_true", help="also write cells_C/fields.xdmf")


def dem_config(args):
    from granular_ms.workflows.dem_multiscale import CELLS, DemMultiscaleConfig

    return DemMultiscaleConfig(
        particles=args.particles, confining=args.confining, axial_strain=args.axial_strain,
        snapshot_spacing=args.snapshot_spacing, seed=args.seed,
        inertial_number=args.inertial_number, block_steps=args.block_steps,
        cells=tuple(dict.fromkeys(args.cells)) if args.cells else CELLS,
        elastic=args.elastic, probe_strain=args.probe_strain,
        elastic_fraction=args.elastic_fraction, elastic_range=args.elastic_range,
        smooth=args.smooth, drive=args.drive, steps_per_stage=args.steps_per_stage,
        linear_solver=args.linear_solver, write_xdmf=args.xdmf)


def report_dem(summary: dict, out) -> None:
    """The lines a user reads at the end of the DEM demo (rank 0)."""
    e = summary["elastic"]
    print(f"DEM: {summary['dem']['n_particles']} spheres, {summary['stages']} stages, "
          f"{'reused from ' + str(out) + '/dem' if summary['dem']['cached'] else 'ran in %.0f s' % summary['wall_time_s']['dem']}; "
          f"K = {e['bulk_modulus'] / 1e6:.4g} MPa, G = {e['shear_modulus'] / 1e6:.4g} MPa "
          f"(nu = {e['poisson']:.3f}) from the {e['method']}; mu held over stages "
          f"0..{summary['linear_part']['last_stage']}")
    for cells, v in summary["variants"].items():
        print(f"multiscale, {cells} cell(s): relative L2 difference of q {100 * v['relative_l2_q']:.2f} %, "
              f"of eps_v {100 * v['relative_l2_eps_v']:.2f} %; peak q {v['peak_q_multiscale'] / 1e3:.1f} kPa "
              f"(direct {v['peak_q_direct'] / 1e3:.1f} kPa)")
    print(f"figures: {', '.join(f'{out}/{name}' for name in summary['figures'].values())}; "
          f"numbers in {out}/summary.json, curves in {out}/comparison.csv "
          f"({summary['wall_time_s']['total']:.0f} s on {summary['ranks']} rank(s))")


def run_dem(args) -> int:
    from mpi4py import MPI

    from granular_ms.workflows import dem_multiscale

    try:
        cfg = dem_config(args)
    except ValueError as exc:
        log.error("%s", exc)
        return 2
    summary = dem_multiscale.run(args.out, cfg)
    if MPI.COMM_WORLD.rank == 0:
        report_dem(summary, args.out)
    return 0


def add_experiment_arguments(p: argparse.ArgumentParser, out_default: str | None = None) -> None:
    """Options of the experiment multiscale demo (shared with ``demos/experiment_multiscale.py``)."""
    from granular_ms.workflows.experiment_multiscale import ExperimentConfig

    d = ExperimentConfig()
    p.add_argument("--out", required=out_default is None, default=out_default, metavar="DIR",
                   help="output directory" + (f" (default {out_default})" if out_default else ""))
    p.add_argument("--data", default=None, metavar="DIR",
                   help="DIC data set (stage_K.tsv|csv, load_curve.csv, dic.json); default: a "
                   "manufactured Hostun-like one written into OUT/data")
    p.add_argument("--mesh-size", type=float, default=d.mesh_size,
                   help=f"element size of the gmsh cylinder, m (default {d.mesh_size})")
    p.add_argument("--cell", choices=("hexahedron", "tetrahedron"), default=d.cell,
                   help=f"cylinder elements (default {d.cell})")
    p.add_argument("--steps-per-stage", type=int, default=d.steps_per_stage,
                   help=f"continuum load steps per DIC stage (default {d.steps_per_stage})")
    p.add_argument("--threshold", type=float, default=d.threshold,
                   help=f"band: accumulated eps_s above this (default {d.threshold})")
    p.add_argument("--poisson", type=float, default=d.poisson, help=f"assumed (default {d.poisson})")
    p.add_argument("--spacing", type=int, default=d.spacing,
                   help=f"manufactured data: DIC node spacing, voxels (default {d.spacing})")
    p.add_argument("--seed", type=int, default=d.seed, help=f"manufactured data: seed (default {d.seed})")
    p.add_argument("--linear-solver", default=d.linear_solver, help=f"(default {d.linear_solver})")


def experiment_config(args):
    from granular_ms.workflows.experiment_multiscale import ExperimentConfig

    return ExperimentConfig(data=args.data, mesh_size=args.mesh_size, cell=args.cell,
                            steps_per_stage=args.steps_per_stage, threshold=args.threshold,
                            poisson=args.poisson, spacing=args.spacing, seed=args.seed,
                            linear_solver=args.linear_solver)


def report_experiment(summary: dict, out) -> None:
    c = summary["calibration"]
    print(f"DIC: {summary['stages']} stages, {c['elements']} elements ({c['band_elements']} in the band); "
          f"G = {c['shear_modulus'] / 1e6:.4g} MPa (nu = {c['poisson']:g}), mu_cv = {c['mu_cv']:.3f}")
    cmp = summary["comparison"]
    print(f"multiscale: relative L2 difference of q {100 * cmp['relative_l2_q']:.2f} %; peak q "
          f"{cmp['peak_q_multiscale'] / 1e3:.1f} kPa (experiment {cmp['peak_q_experiment'] / 1e3:.1f} kPa); "
          f"band overlap (eps_s > {summary['band']['threshold']:g}) at stage {summary['band']['stage']}: "
          + ("none" if summary['band']['overlap'] is None else f"{100 * summary['band']['overlap']:.0f} %"))
    print(f"figures: {', '.join(f'{out}/{name}' for name in summary['figures'].values())}; "
          f"numbers in {out}/summary.json ({summary['wall_time_s']['total']:.0f} s on "
          f"{summary['ranks']} rank(s))")


def run_experiment(args) -> int:
    from mpi4py import MPI

    from granular_ms.dic.errors import DicError
    from granular_ms.workflows import experiment_multiscale

    try:
        cfg = experiment_config(args)
        summary = experiment_multiscale.run(args.out, cfg)
    except (DicError, ValueError) as exc:
        if MPI.COMM_WORLD.rank == 0:
            log.error("%s", exc)
        return 1
    if MPI.COMM_WORLD.rank == 0:
        report_experiment(summary, args.out)
    return 0


def register(sub) -> None:
    p = sub.add_parser("demo", help="the paper's two multiscale computations, end to end",
                       description="The paper's two multiscale computations, end to end: "
                       "dem-multiscale and experiment-multiscale.")
    dsub = p.add_subparsers(dest="demo_command", metavar="DEMO")
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])
    d = dsub.add_parser("dem-multiscale", help="DEM triaxial vs its 8-brick (or 1-cell) multiscale model",
                        description="Built-in DEM triaxial (cached in OUT/dem), PIVs per octant, "
                        "8-brick continuum with K, G from the DEM's linear part, comparison: "
                        "fig7_pivs_cells_8.png, fig8_response.png, comparison.csv, summary.json.")
    add_dem_arguments(d)
    d.set_defaults(func=run_dem)
    e = dsub.add_parser("experiment-multiscale", help="DIC experiment vs its multiscale prediction on a gmsh cylinder",
                        description="DIC analysis (a manufactured Hostun-like data set by "
                        "default), calibration (G with an assumed nu, mu_cv), band beta curve, gmsh "
                        "cylinder: fig10 ... fig13 PNGs, curves CSV, summary.json.")
    add_experiment_arguments(e)
    e.set_defaults(func=run_experiment)
