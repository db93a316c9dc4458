"""``granular-ms dic``: 3D-DIC experiments — manufactured data sets and their analysis.

``granular-ms dic synthesize OUT [options]`` writes a manufactured data set (a triaxial
cylinder with a planar dilatant shear band, :mod:`granular_ms.dic.synthesize`) into ``OUT``:
``stage_01.tsv`` … (spam-ldic TSV), ``load_curve.csv``, ``dic.json`` and ``truth.json`` (the
answer, which the analysis never reads).

``granular-ms dic analyse DIR --out OUT [options]`` reads a data set (layout in
:mod:`granular_ms.dic.dataset`: ``DIR/stage_K.tsv|csv`` for K = 1..N, ``DIR/load_curve.csv``,
optional ``DIR/dic.json``) and writes into ``OUT``:

- ``elements_stage_K.csv`` per stage (``x, y, z, eps_v, eps_s, beta, in_band, element, gamma,
  eps_v_total``, see :mod:`granular_ms.dic.output`);
- ``band_beta.csv`` (``stage, eps_s_global, beta_band, beta_outside, ...``);
- ``calibration.json`` (``mu_cv``, ``shear_modulus``, ``poisson``, ``dropped_nodes``,
  ``band_elements``, peak/elastic/critical stages, cropping report, specimen geometry, ...);
- ``dic.png`` (accumulated ε_s and β maps, β curves, load curve);
- ``strain_fields.xdmf`` + ``.h5`` (per-stage cell fields on the DIC brick mesh; needs dolfinx).

Everything is computed before the first file is written, and each file is written atomically.
``OUT/calibration.json`` is what the ``dic`` provider reads (``[provider] name = "dic"``,
``analysis = "OUT"``).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from granular_ms.commands import types as T
from granular_ms.commands.options import Option, add_options, fields_from_args, from_args
from granular_ms.dic.errors import DicError

log = logging.getLogger(__name__)


def _floats(text: str, n: int, what: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}: expected {n} comma-separated numbers, found {text!r}")
    if len(values) != n:
        raise argparse.ArgumentTypeError(f"{what}: expected {n} comma-separated numbers, found {text!r}")
    return values


#: The ``dic synthesize`` options: fields of :class:`granular_ms.dic.synthesize.Spec`, with its
#: defaults.
SYNTHESIZE_OPTIONS = (
    Option("diameter", type=T.length, help="specimen diameter"),
    Option("height", type=T.length, help="specimen height"),
    Option("voxel_size", type=T.length, help="length per voxel"),
    Option("spacing", type=T.positive_int, help="node spacing, voxels"),
    Option("confining", type=T.stress, help="confining pressure"),
    Option("young", type=T.modulus, help="Young's modulus"),
    Option("poisson", type=T.poisson, help="Poisson's ratio"),
    Option("mu_cv", type=T.friction, help="critical-state friction"),
    Option("elastic_stages", type=T.positive_int, help="elastic stages"),
    Option("hardening_stages", type=T.non_negative_int, help="homogeneous plastic stages"),
    Option("hardening_increment", type=T.negative_float,
           help="axial strain per homogeneous plastic stage, < 0"),
    Option("band_stages", type=T.positive_int, help="localised stages, the last at critical state"),
    Option("band_increment", type=T.positive_float, help="band deviatoric strain per localised stage"),
    Option("band_dip", type=T.degrees, help="band dip, from horizontal"),
    Option("band_azimuth", type=T.degrees, help="band dip direction, from x"),
    Option("band_thickness", type=T.length, help="band thickness"),
    Option("noise", type=T.non_negative_float, help="noise, voxels"),
    Option("bad_nodes", type=T.non_negative_int, help="bad nodes"),
    Option("spurious", type=T.non_negative_float, help="boundary garbage amplitude, voxels"),
    Option("seed", type=T.non_negative_int, help="seed"),
)


#: The ``dic analyse`` options that set fields of :class:`granular_ms.dic.analysis.Options`, with
#: its defaults.
ANALYSE_OPTIONS = (
    Option("margin", type=T.non_negative_float, help="crop elements with a node within this "
           "distance of the platens or membrane, m", unset="one node spacing"),
    Option("threshold", type=T.positive_float,
           help="band: accumulated eps_s above this (the paper's)"),
    Option("central", type=T.unit_fraction, metavar="F",
           help="band: look only in the central region (fraction F of radius and height)"),
    Option("average", choices=("median", "volume"),
           help="region beta from the element median or the volume-average increment"),
    Option("poisson", type=T.poisson, help="assume this Poisson's ratio",
           unset="G and K measured on the elastic stages with the DIC strain"),
    Option("dilatancy_tolerance", type=T.positive_float, help="elastic stages: their global DIC "
           "dilatancy stays within this of stage 1's"),
    Option("mu_cv_rule", choices=("stress-dilatancy", "elastic-end"),
           help="mu_cv from -q/p - beta of the homogeneous plastic stages or -q/p at the end of "
           "the elastic stages (the paper's)"),
    Option("plastic_fraction", type=T.open_fraction,
           help="elastic stages without DIC strains: those whose axial strain increment the "
           "elastic line explains but for less than this fraction"),
    Option("mu_cv", type=T.friction,
           help="impose mu_cv instead of -q/p at the end of the elastic stages"),
    Option("elastic_stages", type=T.non_negative_int, help="impose the elastic stages 1..N"),
    Option("critical_stage", type=T.non_negative_int, help="first critical-state stage (0: none)",
           unset="the last"),
)


def register(sub) -> None:
    p = sub.add_parser("dic", help="3D-DIC experiments: manufactured data sets and their analysis",
                       description=__doc__.split("\n\n")[0])
    dsub = p.add_subparsers(dest="dic_command", metavar="ACTION")
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])

    s = dsub.add_parser("synthesize", help="write a manufactured DIC data set",
                        description="A triaxial cylinder with a planar dilatant shear band whose "
                        "kinematics follow a prescribed beta(gamma) curve; spam TSV fields, load "
                        "curve, dic.json and truth.json. SI units, tension positive.")
    from granular_ms.dic.synthesize import Spec

    d = Spec()
    s.add_argument("out", type=Path, metavar="OUT", help="output directory")
    add_options(s, Spec, (), SYNTHESIZE_OPTIONS)
    s.add_argument("--beta-curve", type=str, default=None, metavar="G:B,G:B,...",
                   help="prescribed beta(gamma) table (default "
                   + ",".join(f"{g:g}:{b:g}" for g, b in zip(d.beta_gamma, d.beta_values)) + ")")
    s.add_argument("--total", action="store_true", help="write total instead of incremental fields")
    s.add_argument("--force", action="store_true", help="replace the stage files of an existing data set in OUT")
    s.set_defaults(func=run_synthesize)

    a = dsub.add_parser("analyse", aliases=["analyze"], help="element strains, band, beta curves, calibration",
                        description="Analyse a DIC data set: element strains (Eq. 3.1), shear band, "
                        "band beta curve, mu_cv and G from the load curve. Writes "
                        "elements_stage_K.csv, band_beta.csv, calibration.json, dic.png and "
                        "strain_fields.xdmf into --out.")
    a.add_argument("dir", type=Path, metavar="DIR",
                   help="data set: stage_K.tsv|csv (K = 1..N), load_curve.csv, optional dic.json")
    a.add_argument("--out", type=Path, required=True, metavar="OUT", help="output directory")
    a.add_argument("--displacements", choices=("incremental", "total"),
                   help="fields are increments K-1 -> K or totals 0 -> K (default: dic.json)")
    a.add_argument("--format", choices=("spam", "tomowarp2", "csv"), help="default: from each header")
    a.add_argument("--voxel-size", type=T.length, help="m per voxel (spam, TomoWarp2)")
    a.add_argument("--confining", type=T.stress, help="confining pressure, Pa (magnitude)")
    a.add_argument("--min-status", type=T.finite_float, help="spam: good nodes have returnStatus >= this")
    a.add_argument("--min-cc", type=T.finite_float, help="minimum pixel-search / TomoWarp2 correlation")
    a.add_argument("--specimen", type=lambda t: _floats(t, 5, "--specimen"),
                   metavar="CX,CY,R,ZBOT,ZTOP", help="specimen geometry in the DIC frame, m "
                   "(default: estimated from the good nodes)")
    from granular_ms.dic.analysis import Options

    add_options(a, Options, (), ANALYSE_OPTIONS)
    a.add_argument("--no-xdmf", action="store_true", help="do not write strain_fields.xdmf")
    a.add_argument("--no-plot", action="store_true", help="do not write dic.png")
    a.set_defaults(func=run_analyse)


def _beta_curve(text: str):
    try:
        pairs = [tuple(float(v) for v in item.split(":")) for item in text.split(",")]
        if any(len(p) != 2 for p in pairs):
            raise ValueError
    except ValueError:
        raise DicError(f"--beta-curve: expected GAMMA:BETA pairs separated by commas, found {text!r}") from None
    return tuple(p[0] for p in pairs), tuple(p[1] for p in pairs)


def run_synthesize(args) -> int:
    from granular_ms.dic.dataset import STAGE_PREFIX
    from granular_ms.dic.synthesize import Spec, synthesize
    from granular_ms.staging import staged
    from granular_ms.workflows.parallel import on_root, world

    extra = {}
    if args.beta_curve:
        extra["beta_gamma"], extra["beta_values"] = _beta_curve(args.beta_curve)
    spec = from_args(Spec, args, displacements="total" if args.total else "incremental", **extra)
    out: Path = args.out
    old = sorted(out.glob(f"{STAGE_PREFIX}*")) if out.is_dir() else []
    if old and not args.force:
        raise DicError(f"{out}: already holds stage files ({old[0].name}, ...); choose an empty "
                       "directory, or --force to replace the data set")
    comm = world()
    with staged(out, comm=comm, option="OUT") as stage:
        truth = on_root(comm, lambda: synthesize(stage, spec), "writing the data set")
    if comm is None or comm.rank == 0:
        print(f"manufactured data set: {len(truth['files'])} stages, {truth['nodes']['total']} nodes, "
              f"peak stage {truth['peak_stage']}, mu_cv {truth['mu_cv']}, G {truth['shear_modulus']:.4g} Pa; "
              f"written to {out}/ (answer in {out}/truth.json)")
    return 0


def run_analyse(args) -> int:
    from granular_ms.staging import staged
    from granular_ms.workflows.parallel import world

    comm = world()
    rank = comm.rank if comm is not None else 0
    # the files of a run go to --out together, or not at all (no mix with an older analysis)
    with staged(args.out, comm=comm, inputs=[args.dir]) as stage:
        a = _analyse(args)
        written = _write(args, a, stage, comm)
    if rank == 0:
        c = a.calibration
        print(f"{a.num_stages} stages, {len(a.elements)} elements kept "
              f"({a.cropping.report['dropped_nodes']} bad nodes), {int(a.in_band.sum())} in the band; "
              f"peak stage {c.peak_stage}, elastic stages 1..{c.last_elastic_stage}, band and "
              f"outside part at stage {a.split_stage}; mu_cv = {c.mu_cv:.4f}, "
              f"G = {c.shear_modulus:.4g} Pa (nu = {c.poisson:.3f}); beta outside ends at "
              f"{a.beta_outside[-1]:.4f}")
        print(f"elastic stages: {c.reason}")
        print(f"mu_cv: {c.mu_cv_source}")
        print(f"band: {a.split_reason()}")
        for w in a.warnings:
            print(f"WARNING: {w}")
        for name in written:
            print(f"wrote {args.out / name}")
    return 0


def _analyse(args):
    from granular_ms.dic.analysis import Options, analyse_dataset
    from granular_ms.dic.dataset import open_dataset
    from granular_ms.dic.grid import Specimen

    dataset = open_dataset(args.dir, displacements=args.displacements, voxel_size=args.voxel_size,
                           confining=args.confining, format=args.format,
                           min_status=args.min_status, min_cc=args.min_cc)
    specimen = None
    if args.specimen is not None:
        cx, cy, r, zb, zt = args.specimen
        specimen = Specimen((cx, cy), r, zb, zt)
    return analyse_dataset(dataset, **fields_from_args(Options, args, specimen=specimen))


def _write(args, a, stage: Path, comm) -> list[str]:
    """The analysis' files into ``stage``: tables and figure on rank 0, XDMF collectively."""
    from granular_ms.dic import output
    from granular_ms.workflows.parallel import on_root

    def tables() -> list[str]:
        written = output.write_all(stage, a)
        if not args.no_plot:
            from granular_ms.dic.figures import plot_analysis

            written.append(plot_analysis(a, stage / "dic.png", title=f"DIC analysis of {args.dir}"))
        return [Path(p).name for p in written]

    written = on_root(comm, tables, "writing the analysis")
    if not args.no_xdmf:
        try:
            import dolfinx  # noqa: F401 - only whether it imports
        except ImportError:
            log.warning("dolfinx is not installed: strain_fields.xdmf not written")
        else:
            from granular_ms.dic.xdmf import write_strain_fields

            write_strain_fields(stage / "strain_fields.xdmf", a, comm)
            written.append("strain_fields.xdmf")
    return written
