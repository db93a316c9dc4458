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

from granular_ms.commands import types as T
from granular_ms.config_keys import DEM_TRIAXIAL as DEM
from granular_ms.errors import InputError
from granular_ms.validation import Real

log = logging.getLogger(__name__)

#: Inputs the demos cache inside their output directory, kept across reruns.
DEM_CACHE = "dem"
DATA_CACHE = "data"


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
    p.add_argument("--particles", type=T.of(DEM, "n_particles"), default=d.particles, help=f"spheres (default {d.particles})")
    p.add_argument("--confining", type=T.of(DEM, "confining"), default=d.confining, help=f"Pa (default {d.confining:g})")
    p.add_argument("--axial-strain", type=T.checked(Real(gt=0.0, le=0.5), "axial strain"), default=d.axial_strain,
                   help=f"final axial strain (default {d.axial_strain})")
    p.add_argument("--snapshot-spacing", type=T.of(DEM, "snapshot_spacing"), default=d.snapshot_spacing,
                   help=f"axial strain between recorded DEM stages (default {d.snapshot_spacing})")
    p.add_argument("--seed", type=T.non_negative_int, default=d.seed, help=f"packing seed (default {d.seed})")
    p.add_argument("--inertial-number", type=T.of(DEM, "inertial_number"), default=d.inertial_number,
                   help=f"DEM shearing rate as an inertial number (default {d.inertial_number:g})")
    p.add_argument("--block-steps", type=T.of(DEM, "block_steps"), default=d.block_steps,
                   help=f"DEM steps per compiled block (default {d.block_steps})")
    p.add_argument("--elastic", choices=("probe", "fit"), default=d.elastic,
                   help="K, G from the DEM's small-strain probes of the consolidated packing "
                   f"(probe) or fitted to the linear part of the shearing (fit) (default {d.elastic})")
    p.add_argument("--probe-strain", type=T.of(DEM, "probe_strain"), default=d.probe_strain,
                   help=f"amplitude of the DEM's elastic probes (default {d.probe_strain:g}; half "
                   "of it checks linearity)")
    p.add_argument("--elastic-fraction", type=T.checked(Real(gt=0.0, lt=1.0), key="elastic_fraction"),
                   default=d.elastic_fraction,
                   help="linear part (mu held, and the fit): the stages before q exceeds this "
                   f"fraction of the peak (default {d.elastic_fraction})")
    p.add_argument("--elastic-range", choices=("hold", "raw"), default=d.elastic_range,
                   help="mu over the linear part: held at its value where the DEM leaves it "
                   f"(hold) or the DEM's from the first stage (raw) (default {d.elastic_range})")
    p.add_argument("--drive", choices=("local", "global"), default=d.drive,
                   help=f"PIV look-up by the point's or the sample's gamma (default {d.drive})")
    p.add_argument("--smooth", type=T.odd_positive_int, default=d.smooth,
                   help=f"beta smoothing window, odd number of stages (default {d.smooth}: none)")
    p.add_argument("--steps-per-stage", type=T.positive_int, default=d.steps_per_stage,
                   help=f"continuum load steps per DEM stage (default {d.steps_per_stage})")
    p.add_argument("--linear-solver", default=d.linear_solver, choices=("mumps", "gamg", "hypre", "auto"), help=f"(default {d.linear_solver})")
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


def _checked(make, args):
    """A workflow configuration from the options; a refused value is bad input."""
    try:
        return make(args)
    except InputError:
        raise
    except (ValueError, TypeError) as exc:
        raise InputError(str(exc)) from None


def dem_demo(args) -> dict:
    """The DEM demo into ``args.out``, written as a unit; returns its summary."""
    from mpi4py import MPI

    from granular_ms.staging import staged
    from granular_ms.workflows import dem_multiscale

    comm = MPI.COMM_WORLD
    cfg = _checked(dem_config, args)
    # the DEM run in OUT/dem is a cache: the new result starts from it
    with staged(args.out, comm=comm, carry=(DEM_CACHE,)) as stage:
        return dem_multiscale.run(stage, cfg, comm, final=args.out)


def run_dem(args) -> int:
    from mpi4py import MPI

    summary = dem_demo(args)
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
    p.add_argument("--mesh", choices=("cylinder", "dic-bricks"), default=d.mesh,
                   help="FE mesh: the gmsh cylinder, or trilinear bricks whose nodes are the DIC "
                   f"element centroids (the paper's Fig. 9) (default {d.mesh})")
    p.add_argument("--mesh-size", type=T.length, default=d.mesh_size,
                   help="element size of the gmsh cylinder, m (default: the specimen's diameter "
                   f"/ {d.mesh_divisions:g})")
    p.add_argument("--mesh-divisions", type=T.checked(Real(ge=1.0, le=1000.0), key="mesh_divisions"),
                   default=d.mesh_divisions,
                   help=f"element size = diameter / this when --mesh-size is not given (default {d.mesh_divisions:g})")
    p.add_argument("--no-size-check", action="store_true",
                   help="run even when the estimated memory or time of the cylinder is beyond the machine")
    p.add_argument("--cell", choices=("hexahedron", "tetrahedron"), default=d.cell,
                   help=f"cylinder elements (default {d.cell})")
    p.add_argument("--steps-per-stage", type=T.positive_int, default=d.steps_per_stage,
                   help=f"continuum load steps per DIC stage (default {d.steps_per_stage})")
    p.add_argument("--threshold", type=T.positive_float, default=d.threshold,
                   help=f"band: accumulated eps_s above this (default {d.threshold})")
    p.add_argument("--poisson", type=T.poisson, default=d.poisson,
                   help="assume this Poisson's ratio (default: G and K measured on the elastic "
                   "stages with the DIC)")
    p.add_argument("--central", type=T.unit_fraction, metavar="F", default=d.central,
                   help="band beta: average over the band elements in the central region "
                   "(fraction F of radius and height); the band itself spans the specimen")
    p.add_argument("--elastic-stages", type=T.non_negative_int, default=d.elastic_stages,
                   help="impose the elastic stages 1..N (default: those whose global DIC "
                   "dilatancy stays at stage 1's)")
    p.add_argument("--drive", choices=("sample", "measured-region"), default=d.drive,
                   help="PIV look-up by the accumulated gamma of the whole model or of the region "
                   f"the DIC measures (default {d.drive})")
    p.add_argument("--mu-cv", type=T.friction, default=d.mu_cv,
                   help="impose mu_cv (default: found by --mu-cv-rule)")
    p.add_argument("--mu-cv-rule", choices=("stress-dilatancy", "elastic-end"), default=d.mu_cv_rule,
                   help="mu_cv from -q/p - beta of the homogeneous plastic stages, or -q/p at the "
                   f"end of the elastic stages (the paper's) (default {d.mu_cv_rule})")
    p.add_argument("--voxel-size", type=T.length, default=d.voxel_size,
                   help="m per voxel of spam / TomoWarp2 fields (default: dic.json)")
    p.add_argument("--displacements", choices=("incremental", "total"), default=d.displacements,
                   help="fields are increments K-1 -> K or totals 0 -> K (default: dic.json)")
    p.add_argument("--confining", type=T.stress, default=d.confining,
                   help="confining pressure, Pa (default: dic.json)")
    p.add_argument("--spacing", type=T.positive_int, default=d.spacing,
                   help=f"manufactured data: DIC node spacing, voxels (default {d.spacing})")
    p.add_argument("--seed", type=T.non_negative_int, default=d.seed, help=f"manufactured data: seed (default {d.seed})")
    p.add_argument("--linear-solver", default=d.linear_solver, choices=("mumps", "gamg", "hypre", "auto"), help=f"(default {d.linear_solver})")


def experiment_config(args):
    from granular_ms.workflows.experiment_multiscale import ExperimentConfig

    return ExperimentConfig(data=args.data, mesh=args.mesh, mesh_size=args.mesh_size,
                            mesh_divisions=args.mesh_divisions,
                            cell=args.cell, steps_per_stage=args.steps_per_stage,
                            threshold=args.threshold, poisson=args.poisson, central=args.central,
                            elastic_stages=args.elastic_stages, mu_cv=args.mu_cv,
                            mu_cv_rule=args.mu_cv_rule, drive=args.drive,
                            voxel_size=args.voxel_size, displacements=args.displacements,
                            confining=args.confining, spacing=args.spacing, seed=args.seed,
                            linear_solver=args.linear_solver,
                            size_check=not args.no_size_check)


def report_experiment(summary: dict, out) -> None:
    c = summary["calibration"]
    print(f"DIC: {summary['stages']} stages, {c['elements']} elements ({c['band_elements']} in the band); "
          f"G = {c['shear_modulus'] / 1e6:.4g} MPa (nu = {c['poisson']:.3f}), mu_cv = {c['mu_cv']:.3f}; "
          f"elastic stages 1..{c['last_elastic_stage']}, band from stage {c['split_stage']}")
    cmp = summary["comparison"]
    b = summary["band"]
    print(f"multiscale: relative L2 difference of q {100 * cmp['relative_l2_q']:.2f} %; peak q "
          f"{cmp['peak_q_multiscale'] / 1e3:.1f} kPa (experiment {cmp['peak_q_experiment'] / 1e3:.1f} kPa); "
          f"final q {cmp['final_q_multiscale'] / 1e3:.1f} kPa (experiment {cmp['final_q_experiment'] / 1e3:.1f} kPa); "
          f"band overlap (eps_s > {b['threshold']:g}) at stage {b['stage']}: "
          + ("none" if b['overlap'] is None else f"{100 * b['overlap']:.0f} %")
          + ("" if b.get("mean_eps_s_ratio") is None else
             f", mean eps_s over the measured band {b['mean_eps_s_model']:.3f} (measured {b['mean_eps_s_measured']:.3f})"))
    for w in summary.get("warnings", []):
        print(f"WARNING: {w}")
    print(f"figures: {', '.join(f'{out}/{name}' for name in summary['figures'].values())}; "
          f"numbers in {out}/summary.json ({summary['wall_time_s']['total']:.0f} s on "
          f"{summary['ranks']} rank(s))")


def experiment_demo(args) -> dict:
    """The experiment demo into ``args.out``, written as a unit; returns its summary."""
    from mpi4py import MPI

    from granular_ms.staging import staged
    from granular_ms.workflows import experiment_multiscale

    comm = MPI.COMM_WORLD
    cfg = _checked(experiment_config, args)
    # the manufactured data set in OUT/data is a cache: the new result starts from it
    carry = (DATA_CACHE,) if cfg.data is None else ()
    inputs = (cfg.data,) if cfg.data is not None else ()
    with staged(args.out, comm=comm, carry=carry, inputs=inputs) as stage:
        summary = experiment_multiscale.run(stage, cfg, comm)
        if cfg.data is None:
            summary = _data_moved(summary, stage, args.out, comm)
    return summary


def run_experiment(args) -> int:
    from mpi4py import MPI

    summary = experiment_demo(args)
    if MPI.COMM_WORLD.rank == 0:
        report_experiment(summary, args.out)
    return 0


def _data_moved(summary: dict, stage, out, comm) -> dict:
    """``summary.json`` names the cached data set where it will be once the result is in place."""
    import json
    from pathlib import Path

    from granular_ms.atomic import atomic_write

    summary = {**summary, "data": str(Path(out) / DATA_CACHE)}
    if comm.rank == 0:
        text = json.dumps(summary, indent=2, default=_plain) + "\n"
        atomic_write(Path(stage) / "summary.json", lambda fh: fh.write(text), text=True)
    return summary


def _plain(x):
    import numpy as np

    if isinstance(x, (np.generic, np.ndarray)):
        return x.tolist()
    raise TypeError(f"{type(x).__name__} is not JSON serialisable")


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
