"""``granular-ms pivs``: μ and β per stage for the unit cells and the whole sample.

Writes into ``--out DIR``: ``pivs.npz`` (every region, :func:`granular_ms.pivs.save_histories`),
``global.csv`` and ``cell_K.csv`` (one per cell, :func:`granular_ms.pivs.write_csv`), and
``pivs.png`` (μ and β versus γ, :func:`granular_ms.plots.plot_pivs`); with ``--elastic-below``
also ``elastic.json``. Everything is computed before the first file is written. The histories
come from the upscaling pipeline of the ``dem`` and ``liggghts`` providers
(:func:`granular_ms.micro.upscale.cell_histories`): ``--cells``, ``--reference-stage``,
``--increments``, ``--mu-cv``, ``--smooth``, ``--smooth-mu``, ``--elastic-range`` and
``--elastic-fraction`` set its ``[provider]`` keys ``cells``, ``reference_stage``,
``increments``, ``mu_cv``, ``smooth``, ``smooth_mu``, ``elastic_range`` and
``elastic_fraction``.

Grain-scale data come from a *source* chosen with ``--from`` (default ``snapshots``: snapshot
directories or files). A source is a :class:`Source` in :data:`SOURCES`: a loader
``(args) -> list[Snapshot]`` and a function adding its own options to the parser, so a new
source (e.g. LIGGGHTS dumps with ``--atoms GLOB --contacts GLOB``) is one entry there.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
from collections.abc import Callable
from pathlib import Path

import numpy as np

from granular_ms.atomic import atomic_write
from granular_ms.commands import types as T
from granular_ms.commands.options import Deprecated, Option, add_options, from_args
from granular_ms.config_keys import UPSCALE
from granular_ms.micro.history import GLOBAL
from granular_ms.micro.snapshot import Snapshot, SnapshotError, load_snapshots
from granular_ms.micro.upscale import UpscaleOptions, cell_histories
from granular_ms.pivs import PivError, elastic_constants, save_histories, write_csv

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class Source:
    """A ``--from`` choice: ``load(args)`` returns the snapshots, sorted or not;
    ``add_arguments(parser)`` adds the source's options (all optional: other sources share the
    parser); ``help`` is a one-line description."""

    load: Callable[[argparse.Namespace], list[Snapshot]]
    add_arguments: Callable[[argparse.ArgumentParser], None] | None = None
    help: str = ""
    #: add a ``timestep`` column (the snapshots' step counter) to the CSVs
    timestep_column: bool = False


def _from_snapshots(args: argparse.Namespace) -> list[Snapshot]:
    if not args.snapshots:
        raise SnapshotError("no SNAPSHOTS given: name snapshot directories or snapshot_*.npz "
                            "files")
    return load_snapshots(args.snapshots)


def _from_liggghts(args: argparse.Namespace) -> list[Snapshot]:
    from granular_ms.liggghts import read_snapshots

    if not args.atoms or not args.contacts:
        raise SnapshotError("--from liggghts needs --atoms GLOB and --contacts GLOB")
    return read_snapshots(args.atoms, args.contacts, args.columns, walls=args.wall_contacts,
                          wall_columns=args.wall_columns, wall_map=args.wall_map,
                          units=args.units, timestep_size=args.timestep_size)


def _liggghts_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("--from liggghts")
    g.add_argument("--atoms", action="append", metavar="GLOB",
                   help="LIGGGHTS atom dumps (dump custom: id, radius, x y z / xs ys zs / xu yu zu "
                   "...); '*' and '%%' as in the dump name, shell globs, .gz; repeatable")
    g.add_argument("--contacts", action="append", metavar="GLOB",
                   help="local dumps of compute pair/gran/local (same patterns); repeatable")
    g.add_argument("--columns", metavar="MAP",
                   help="column map of the local dumps: the compute's keywords ('id force "
                   "contactPoint', optionally 'ID:...') or fields 'id1=1,id2=2,fx=4,fy=5,fz=6"
                   ",cpx=..'; default: inferred from 6, 9 or 25 columns")
    g.add_argument("--wall-contacts", action="append", metavar="GLOB",
                   help="local dumps of compute wall/gran/local (mesh walls of fix wall/gran; "
                   "same patterns; repeatable): added as wall contacts, with the wall forces; "
                   "without them a walled box loses the wall-contact part of the stress")
    g.add_argument("--wall-columns", metavar="MAP",
                   help="keywords of compute wall/gran/local ('pos id force ...', optionally "
                   "'ID:...'; 'pos' is needed); default: inferred from 12 or 15 columns")
    g.add_argument("--wall-map", metavar="MAP",
                   help="mesh id -> wall, e.g. '0=z-,1=z+' (walls x- x+ y- y+ z- z+); default: "
                   "from the contact normals, one box face per mesh")
    g.add_argument("--units", choices=("si", "cgs"), default="si",
                   help="LIGGGHTS unit style of the run (default si)")
    g.add_argument("--dump-units", dest="units", choices=("si", "cgs"), default=argparse.SUPPRESS,
                   action=Deprecated, replacement="--units", help=argparse.SUPPRESS)
    g.add_argument("--timestep-size", type=T.positive_float, metavar="DT",
                   help="LIGGGHTS time step, s (fills the snapshot times)")


#: Grain-scale sources for ``--from``, by name.
SOURCES: dict[str, Source] = {
    "snapshots": Source(_from_snapshots, help="granular-ms snapshot files (the DEM writes them)"),
    "liggghts": Source(_from_liggghts, _liggghts_arguments,
                       help="LIGGGHTS atom dumps (--atoms), pair/gran/local dumps (--contacts) and "
                       "wall/gran/local dumps (--wall-contacts); "
                       "one stage per dumped timestep", timestep_column=True),
}


#: The options of the upscaling (:class:`~granular_ms.micro.upscale.UpscaleOptions`), checked
#: as its ``[provider]`` keys and with its defaults.
UPSCALE_OPTIONS = (
    Option("cells", metavar="SPEC", help="unit cells: octants, grid:NX,NY,NZ or labels:FILE "
           "(lines 'id label')"),
    Option("reference_stage", metavar="STAGE", deprecated=("--reference",),
           help="reference stage (cell membership, hull geometry, zero strain); "
           "default: the first stage"),
    Option("increments", help="hull configuration for strain increments (reference: small strain)"),
    Option("mu_cv", metavar="MU",
           help="use the stress-dilatancy relation μ = β + MU (2.16) instead of -q/p"),
    Option("smooth", type=T.odd_positive_int, metavar="W",
           help="smooth β over W increments (odd; 1 = none), see PivHistory.smoothed"),
    Option("smooth_mu", help="also smooth μ from stress (moving average over W stages)"),
    Option("elastic_range", help="μ over the linear part: as measured (raw), or held at its "
           "value where the sample leaves the linear part (hold)"),
    Option("elastic_fraction", metavar="F", help="the linear part (--elastic-range hold): the "
           "stages before the sample's q first exceeds F times its peak, at least 0 and 1"),
)


def register(sub) -> None:
    p = sub.add_parser(
        "pivs", help="friction μ and dilatancy β per unit cell from grain-scale snapshots",
        description="Average stress (Eq. 2.12) and convex-hull strain (Eq. 2.13) per unit cell "
        "and for the whole sample, then μ = -q/p (2.14) and β = Δε_v/Δε_s (2.15), or "
        "μ = β + μ_cv (2.16) with --mu-cv. SI units, tension positive.")
    p.add_argument("snapshots", nargs="*", metavar="SNAPSHOTS",
                   help="snapshot directories (their snapshot_*.npz) or files (--from snapshots)")
    p.add_argument("--from", dest="source", choices=sorted(SOURCES), default="snapshots",
                   help="where the grain-scale data come from: "
                   + "; ".join(f"{k}: {v.help}" for k, v in sorted(SOURCES.items()))
                   + " (default: snapshots)")
    for source in SOURCES.values():
        if source.add_arguments is not None:
            source.add_arguments(p)
    add_options(p, UpscaleOptions, UPSCALE, UPSCALE_OPTIONS)
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="output directory")
    p.add_argument("--elastic-below", type=T.stress, metavar="Q",
                   help="calibrate K and G on the stages with q <= Q Pa; writes elastic.json")
    p.add_argument("--no-plot", action="store_true", help="do not write pivs.png")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from granular_ms.staging import staged
    from granular_ms.workflows.parallel import on_root, world

    comm = world()
    with staged(args.out, comm=comm, inputs=args.snapshots or ()) as stage:
        lines = on_root(comm, lambda: _run(args, stage), "the PIV extraction")
    if comm is None or comm.rank == 0:
        print("\n".join(lines))
    return 0


def _run(args: argparse.Namespace, out: Path) -> list[str]:
    """Compute, then write into ``out`` (the staging directory); returns the report lines."""
    if args.source != "snapshots" and args.snapshots:
        raise SnapshotError(f"SNAPSHOTS are read only with --from snapshots, not with --from "
                            f"{args.source}")
    snaps = SOURCES[args.source].load(args)
    if len(snaps) < 2:  # β = Δε_v/Δε_s needs an increment: one stage would give β = NaN
        where = ", ".join(str(s) for s in (args.snapshots or args.atoms or [])) or args.source
        raise SnapshotError(f"{where}: {len(snaps)} stage(s); PIVs need at least 2 (a reference "
                            "and one more), since beta is a ratio of strain increments")
    histories = cell_histories(snaps, from_args(UpscaleOptions, args)).histories
    if args.mu_cv is None and not histories[GLOBAL].has_stress:
        raise PivError("the snapshots hold no contact forces, so μ = -q/p is undefined; give "
                       "--mu-cv to use μ = β + μ_cv (Eq. 2.16)")
    elastic = None
    if args.elastic_below is not None:
        elastic = {k: _elastic(h, args.elastic_below) for k, h in histories.items()}

    extra = {}
    if SOURCES[args.source].timestep_column:
        step_of = {s.stage: s.timestep for s in snaps}
        extra = {key: {"timestep": np.array([step_of[int(k)] for k in h.stage], dtype=np.int64)}
                 for key, h in histories.items()}

    written = [save_histories(out / "pivs.npz", histories)]
    for key, h in histories.items():
        written.append(write_csv(out / f"{key}.csv", h, extra.get(key)))
    if elastic is not None:
        text = json.dumps({"q_max_Pa": args.elastic_below, "regions": elastic}, indent=2)
        written.append(atomic_write(out / "elastic.json", lambda fh: fh.write(text), text=True))
    if not args.no_plot:
        from granular_ms.plots import plot_pivs

        written.append(plot_pivs(histories, out / "pivs.png",
                                 title=f"PIVs: {len(histories) - 1} cells ({args.cells})"))
    g = histories[GLOBAL]
    lines = [f"{len(histories) - 1} cells, {g.num_stages} stages "
             f"({int(g.stage[0])}..{int(g.stage[-1])}); global at the last stage: "
             f"γ = {g.gamma[-1]:.4g}, ε_v = {g.eps_v[-1]:.4g}, μ = {g.mu[-1]:.4g}, "
             f"β = {g.beta[-1]:.4g}"]
    return lines + [f"wrote {args.out / Path(path).name}" for path in written]


def _elastic(history, q_max: float) -> dict:
    try:
        c = elastic_constants(history, q_max)
    except PivError as exc:
        log.warning("%s", exc)
        return {"error": str(exc)}
    return {"K_Pa": c.bulk, "G_Pa": c.shear, "E_Pa": c.young, "nu": c.poisson,
            "stages_used": c.stages_used}
