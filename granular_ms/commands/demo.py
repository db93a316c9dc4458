"""``granular-ms demo``: the paper's two multiscale computations, end to end.

``granular-ms demo dem-multiscale --out DIR [--cells 8|1] [--particles N] ...`` runs the
built-in DEM triaxial (cached in ``DIR/dem``), the PIV extraction, the 8-brick continuum and the
comparison (:mod:`granular_ms.workflows.dem_multiscale`); ``--cells`` restricts it to one
variant (default: both, 8 octants and the whole sample as one cell).

``granular-ms demo experiment-multiscale --out DIR [--data DIR] ...`` analyses a DIC data set
(by default a manufactured Hostun-like one written into ``DIR/data``), calibrates, runs the
gmsh cylinder and compares (:mod:`granular_ms.workflows.experiment_multiscale`).

``granular-ms demo semi-concurrent --out DIR [--seed S] [--engine builtin|lammps] ...`` runs
the same DEM triaxial (the DNS, cached in ``DIR/dem``), the hierarchical 8-brick continuum of its
octant PIVs and the 8-brick continuum with a live grain cell per brick, and compares the three
(:mod:`granular_ms.workflows.semiconcurrent`).

All run under ``mpirun -n N`` (serial parts on rank 0, files written by rank 0) and print
where the figures are.
"""

from __future__ import annotations

import argparse
import logging

from granular_ms.commands import types as T
from granular_ms.commands.options import Option, add_options, from_args
from granular_ms.config_keys import DEM_TRIAXIAL as DEM
from granular_ms.config_keys import CELL, OUTPUT, SOLVER, UPSCALE
from granular_ms.errors import InputError
from granular_ms.validation import Integer, Real

log = logging.getLogger(__name__)

#: Inputs the demos cache inside their output directory, kept across reruns.
DEM_CACHE = "dem"
DATA_CACHE = "data"


#: The options of the DEM demo: fields of
#: :class:`~granular_ms.workflows.dem_multiscale.DemMultiscaleConfig`, with their defaults, checked
#: as the configuration keys they stand for (``[provider.triaxial]``, ``[provider]``, ``[solver]``).
DEM_OPTIONS = (
    Option("particles", key="n_particles"),
    Option("confining", metavar="PA"),
    Option("axial_strain", type=T.checked(Real(gt=0.0, le=0.5), "axial strain"), metavar="E",
           help="final axial strain"),
    Option("snapshot_spacing", metavar="DE", help="axial strain between recorded DEM stages"),
    Option("seed", type=T.non_negative_int, help="packing seed"),
    Option("inertial_number", metavar="I", help="DEM shearing rate as an inertial number"),
    Option("block_steps", help="DEM steps per compiled block"),
    Option("elastic", choices=("probe", "fit"),
           help="K, G from the DEM's small-strain probes of the consolidated packing (probe) or "
           "fitted to the linear part of the shearing (fit)"),
    Option("probe_strain", metavar="A",
           help="amplitude of the DEM's elastic probes (half of it checks linearity)"),
    Option("elastic_fraction", metavar="F", help="linear part (mu held, and the fit): the stages "
           "before q exceeds this fraction of the peak"),
    Option("elastic_range", choices=("hold", "raw"),
           help="mu over the linear part: held at its value where the DEM leaves it (hold) or "
           "the DEM's from the first stage (raw)"),
    Option("drive", choices=("local", "global"), help="PIV look-up by the point's or the sample's gamma"),
    Option("smooth", type=T.odd_positive_int, help="beta smoothing window, odd number of stages (1: none)"),
    Option("steps_per_stage", type=T.positive_int, help="continuum load steps per DEM stage"),
    Option("linear_solver", key="linear", flag="--linear", deprecated=("--linear-solver",)),
    Option("write_xdmf", key="xdmf", flag="--xdmf", help="also write cells_C/fields.xdmf"),
)


def add_dem_arguments(p: argparse.ArgumentParser, out_default: str | None = None) -> None:
    """Options of the DEM multiscale demo (shared with ``demos/dem_multiscale.py``)."""
    from granular_ms.workflows.dem_multiscale import DemMultiscaleConfig

    p.add_argument("--out", required=out_default is None, default=out_default, metavar="DIR",
                   help="output directory (the DEM run is cached in DIR/dem)"
                   + (f" (default {out_default})" if out_default else ""))
    p.add_argument("--cells", type=int, choices=(8, 1), action="append",
                   help="unit cells: 8 octants or 1 (the whole sample); repeat for both "
                   "(default: both)")
    add_options(p, DemMultiscaleConfig, DEM + UPSCALE + SOLVER + OUTPUT, DEM_OPTIONS)


def dem_config(args):
    from granular_ms.workflows.dem_multiscale import CELLS, DemMultiscaleConfig

    return from_args(DemMultiscaleConfig, args,
                     cells=tuple(dict.fromkeys(args.cells)) if args.cells else CELLS)


def report_dem(summary: dict, out) -> None:
    """The lines a user reads at the end of the DEM demo (rank 0)."""
    e = summary["elastic"]
    dem = f"reused from {out}/dem" if summary["dem"]["cached"] else "ran in %.0f s" % summary["wall_time_s"]["dem"]
    print(f"DEM: {summary['dem']['n_particles']} spheres, {summary['stages']} stages, {dem}; "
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


def _with_dem_cache(args, make_config, run) -> dict:
    """A demo whose DNS is cached in ``OUT/dem``, into ``args.out`` written as a unit: the new
    result starts from the cache; returns the summary ``run(stage, cfg, comm, final=OUT)``
    gives."""
    from mpi4py import MPI

    from granular_ms.staging import staged

    comm = MPI.COMM_WORLD
    cfg = _checked(make_config, args)
    with staged(args.out, comm=comm, carry=(DEM_CACHE,)) as stage:
        return run(stage, cfg, comm, final=args.out)


def _reported(summary: dict, report, out) -> int:
    """Status 0, ``report(summary, out)`` printed by rank 0."""
    from mpi4py import MPI

    if MPI.COMM_WORLD.rank == 0:
        report(summary, out)
    return 0


def dem_demo(args) -> dict:
    """The DEM demo into ``args.out``, written as a unit; returns its summary."""
    from granular_ms.workflows import dem_multiscale

    return _with_dem_cache(args, dem_config, dem_multiscale.run)


def run_dem(args) -> int:
    return _reported(dem_demo(args), report_dem, args.out)


#: The options of the semi-concurrent demo: the DNS's (as the DEM demo's) and the live cells'.
SEMI_OPTIONS = tuple(o for o in DEM_OPTIONS if o.field in (
    "particles", "confining", "axial_strain", "snapshot_spacing", "seed", "inertial_number",
    "block_steps", "probe_strain", "steps_per_stage", "linear_solver")) + (
    Option("engine", help="engine of the live cells: the built-in DEM's periodic cell or LAMMPS's"),
    Option("cell_particles", key="particles", help="spheres per live cell (1800/8: the grains of one "
           "octant of the DNS)"),
    Option("cell_inertial_number", type=T.checked(Real(gt=0.0, le=1e-2), "cell inertial number"),
           metavar="I", help="inertial number of the cells' deviatoric drive"),
    Option("compaction_friction", help="particle friction while the cells are compacted (0: the "
           "densest packing; the default gives the solid fraction of the DNS's core)"),
    Option("strain_measure", help="the cells' increments: in the continuum's small-strain measure "
           "(F = I + eps, as the DNS's strain) or their own logarithmic ones"),
    Option("beta_window", help="increments each cell's beta is taken over (its last ones)"),
    Option("first_step_mu", type=T.checked(Real(gt=0.0, lt=3.0), "first-step mu"), metavar="MU",
           help="friction of the bricks before their cell has answered (the first step, elastic)"),
)


def add_semi_arguments(p: argparse.ArgumentParser, out_default: str | None = None) -> None:
    """Options of the semi-concurrent demo (shared with ``demos/semiconcurrent.py``)."""
    from granular_ms.config_keys import PROVIDERS
    from granular_ms.workflows.semiconcurrent import SemiConcurrentConfig

    p.add_argument("--out", required=out_default is None, default=out_default, metavar="DIR",
                   help="output directory (the DNS is cached in DIR/dem)"
                   + (f" (default {out_default})" if out_default else ""))
    add_options(p, SemiConcurrentConfig, DEM + SOLVER + PROVIDERS["live"], SEMI_OPTIONS)


def semi_config(args):
    from granular_ms.workflows.semiconcurrent import SemiConcurrentConfig

    return from_args(SemiConcurrentConfig, args)


def report_semi(summary: dict, out) -> None:
    """The lines a user reads at the end of the semi-concurrent demo (rank 0)."""
    init = summary["initial_state"]
    dns = init["dns"]
    sf = init["cells_solid_fraction"]
    dem = f"reused from {out}/dem" if summary["dem"]["cached"] else "ran in %.0f s" % summary["wall_time_s"]["dem"]
    print(f"DNS: {summary['dem']['n_particles']} spheres, {dem}; consolidated at p {dns['p'] / 1e3:.1f} kPa, "
          f"solid fraction {dns['core']['solid_fraction']:.4f} in its core "
          f"({dns['solid_fraction_box']:.4f} over the box)")
    print(f"live cells: {summary['cells']['count']} of {summary['config']['cell_particles']} spheres "
          f"({summary['config']['engine']}), solid fraction {sf[0]:.4f}..{sf[2]:.4f} "
          f"(mean {100 * init['solid_fraction_difference']:+.2f} % against the DNS's core), "
          f"p {init['cells_p'][1] / 1e3:.1f} kPa")
    for name, v in summary["variants"].items():
        print(f"{name.replace('_', '-')}: relative L2 difference of q {100 * v['relative_l2_q']:.2f} %, "
              f"of eps_v {100 * v['relative_l2_eps_v']:.2f} %; peak q {v['peak_q_multiscale'] / 1e3:.1f} kPa "
              f"(DNS {v['peak_q_direct'] / 1e3:.1f} kPa)")
    print(f"figures: {', '.join(f'{out}/{name}' for name in summary['figures'].values())}; "
          f"numbers in {out}/summary.json, curves in {out}/comparison.csv and {out}/cells.csv "
          f"({summary['wall_time_s']['total']:.0f} s on {summary['ranks']} rank(s))")


def semi_demo(args) -> dict:
    """The semi-concurrent demo into ``args.out``, written as a unit; returns its summary."""
    from granular_ms.workflows import semiconcurrent

    return _with_dem_cache(args, semi_config, semiconcurrent.run)


def run_semi(args) -> int:
    return _reported(semi_demo(args), report_semi, args.out)


#: The options of the experiment demo: fields of
#: :class:`~granular_ms.workflows.experiment_multiscale.ExperimentConfig`, with their defaults.
EXPERIMENT_OPTIONS = (
    Option("mesh", choices=("cylinder", "dic-bricks"),
           help="FE mesh: the gmsh cylinder, or trilinear bricks whose nodes are the DIC element "
           "centroids (the paper's Fig. 9)"),
    Option("mesh_size", type=T.length, help="element size of the gmsh cylinder",
           unset="the specimen's diameter / --mesh-divisions"),
    Option("mesh_divisions", type=T.checked(Real(ge=1.0, le=1000.0), key="mesh_divisions"),
           help="element size = diameter / this when --mesh-size is not given"),
    Option("cell", help="cylinder elements"),
    Option("displacement_degree", type=T.checked(Integer(ge=1, le=2), key="displacement_degree"),
           help="degree of the displacement's elements",
           unset="linear on tetrahedra with a slip --band-law, else 2 on tetrahedra, 1 on hexahedra"),
    Option("steps_per_stage", type=T.positive_int, help="continuum load steps per DIC stage"),
    Option("threshold", type=T.positive_float, help="band: accumulated eps_s above this"),
    Option("poisson", type=T.poisson, help="assume this Poisson's ratio",
           unset="G and K measured on the elastic stages with the DIC"),
    Option("central", type=T.unit_fraction, metavar="F",
           help="band beta: average over the band elements in the central region (fraction F of "
           "radius and height); the band itself spans the specimen"),
    Option("elastic_stages", type=T.non_negative_int, help="impose the elastic stages 1..N",
           unset="those whose global DIC dilatancy stays at stage 1's"),
    Option("drive", choices=("sample", "measured-region", "travel"),
           help="PIV look-up by the accumulated gamma of the whole model or of the region the "
           "DIC measures, or by the DIC's gamma at the platen's travel"),
    Option("band_law", choices=("slip", "cone-slip", "drucker-prager"),
           help="law of the band's points once it forms: plasticity on a slip plane of the DIC "
           "band's fitted orientation, that plane beside the Drucker-Prager cone, or "
           "Drucker-Prager like the rest"),
    Option("mu_cv", type=T.friction, help="impose mu_cv", unset="found by --mu-cv-rule"),
    Option("mu_cv_rule", choices=("stress-dilatancy", "elastic-end"),
           help="mu_cv from -q/p - beta of the homogeneous plastic stages, or -q/p at the end of "
           "the elastic stages (the paper's)"),
    Option("voxel_size", type=T.length, help="length per voxel of spam / TomoWarp2 fields",
           unset="dic.json"),
    Option("displacements", choices=("incremental", "total"),
           help="fields are increments K-1 -> K or totals 0 -> K", unset="dic.json"),
    Option("confining", type=T.stress, help="confining pressure", unset="dic.json"),
    Option("spacing", type=T.positive_int, help="manufactured data: DIC node spacing, voxels"),
    Option("seed", type=T.non_negative_int, help="manufactured data: seed"),
    Option("linear_solver", key="linear", flag="--linear", deprecated=("--linear-solver",)),
)


def add_experiment_arguments(p: argparse.ArgumentParser, out_default: str | None = None) -> None:
    """Options of the experiment multiscale demo (shared with ``demos/experiment_multiscale.py``)."""
    from granular_ms.workflows.experiment_multiscale import ExperimentConfig

    p.add_argument("--out", required=out_default is None, default=out_default, metavar="DIR",
                   help="output directory" + (f" (default {out_default})" if out_default else ""))
    p.add_argument("--data", default=None, metavar="DIR",
                   help="DIC data set (stage_K.tsv|csv, load_curve.csv, dic.json); default: a "
                   "manufactured Hostun-like one written into OUT/data")
    add_options(p, ExperimentConfig, SOLVER + [CELL], EXPERIMENT_OPTIONS)
    p.add_argument("--no-size-check", action="store_true",
                   help="run even when the estimated memory or time of the cylinder is beyond the machine")
    p.add_argument("--no-band-hardening", action="store_true",
                   help="a band that forms before the peak keeps its slip friction from its mu and "
                   "beta, looked up like the rest, instead of hardening by its own gamma")


def experiment_config(args):
    from granular_ms.workflows.experiment_multiscale import ExperimentConfig

    return from_args(ExperimentConfig, args, size_check=not args.no_size_check,
                     band_hardening=not args.no_band_hardening)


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
             f", mean eps_s over the measured band {b['mean_eps_s_model']:.3f} "
             f"(measured {b['mean_eps_s_measured']:.3f})"))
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
    return _reported(experiment_demo(args), report_experiment, args.out)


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


def script_main(doc: str, add_arguments, run, report, reduced: dict, out_default: str, argv=None) -> dict:
    """The ``main`` of a demo script: the command's options, ``--reduced`` (the case the tests
    pin, ``reduced``), the run, and the report printed by rank 0; returns the summary."""
    from mpi4py import MPI

    parser = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    add_arguments(parser, out_default=out_default)
    parser.add_argument("--reduced", action="store_true", help=f"the reduced test case {reduced}")
    args = parser.parse_args(argv)
    if args.reduced:
        vars(args).update(reduced)
    summary = run(args)
    if MPI.COMM_WORLD.rank == 0:
        report(summary, args.out)
    return summary


def run_script(name: str, main) -> None:
    """Run a demo script's ``main`` as the command ``name`` runs: INFO logging (the continuum's
    per-step lines left out), errors reported as the command line does (one line, every rank
    ending), the exit status."""
    import sys

    from granular_ms.cli import guarded, leave

    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("granular_ms.continuum").setLevel(logging.WARNING)
    sys.exit(leave(guarded(name, lambda: main() and 0)))


def register(sub) -> None:
    p = sub.add_parser("demo", help="the paper's two multiscale computations, end to end",
                       description="The paper's two multiscale computations, end to end: "
                       "dem-multiscale and experiment-multiscale; and semi-concurrent, the DEM "
                       "triaxial with a live grain cell per brick.")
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
    c = dsub.add_parser("semi-concurrent", help="DEM triaxial vs the 8-brick model with a live grain cell per brick",
                        description="Built-in DEM triaxial (the DNS, cached in OUT/dem), the "
                        "hierarchical 8-brick continuum of its octant PIVs, and the 8-brick "
                        "continuum with a live periodic grain cell in every brick: fig_response.png, "
                        "fig_cells.png, comparison.csv, cells.csv, summary.json.")
    add_semi_arguments(c)
    c.set_defaults(func=run_semi)
