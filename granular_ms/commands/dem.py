"""``granular-ms dem``: the built-in DEM engine (``dem triaxial``: consolidation + shearing)."""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path

from granular_ms.commands.options import Option
from granular_ms.errors import InputError

log = logging.getLogger(__name__)

#: Keys of run.json printed at the end of a run.
SUMMARY_KEYS = ("n_particles", "steps", "dt", "wall_time_s", "particle_steps_per_s", "peak_q",
                "peak_mu", "max_inertial_number", "final_unbalanced_force", "quasi_static")


#: The ``dem triaxial`` options: fields of :class:`~granular_ms.dem.triaxial.TriaxialConfig`,
#: checked as the keys of ``[provider.triaxial]``, with their defaults.
TRIAXIAL_OPTIONS = (
    Option("n_particles", flag="--particles"),
    Option("confining", metavar="PA"),
    Option("axial_strain", metavar="E"),
    Option("seed", help="random seed of the packing"),
    Option("snapshot_spacing", metavar="DE"),
    Option("inertial_number", metavar="I"),
    Option("d50"),
    Option("distribution"),
    Option("spread"),
    Option("aspect"),
    Option("kappa"),
    Option("consolidation_friction"),
    Option("local_damping_shear", deprecated=("--local-damping",)),
    Option("dt_factor"),
    Option("probe_strain", metavar="A", help="amplitude of the elastic probes of the consolidated "
           "packing (K, G, E, nu in run.json; half of it checks linearity; 0: none)"),
    Option("block_steps", help="steps per compiled block between Python checks"),
)


def _config(args):
    """The run's settings from the options; every option is checked before any file is touched."""
    from granular_ms.commands.options import from_args
    from granular_ms.dem.triaxial import TriaxialConfig

    try:
        cfg = from_args(TriaxialConfig, args)
        # the contact law and the size distribution check the values they are made from
        cfg.contact()
        cfg.radius_distribution()
        return cfg
    except InputError:
        raise
    except (ValueError, TypeError) as exc:
        raise InputError(str(exc)) from None


def run_dem_triaxial_command(args) -> int:
    from granular_ms.dem.runcache import ensure_run
    from granular_ms.dem.triaxial import RUN_JSON
    from granular_ms.workflows.parallel import world

    comm = world()
    out = Path(args.out)
    progress = not args.no_progress and sys.stderr.isatty() or args.progress
    cfg = None if args.restart else _config(args)
    if cfg is not None and not args.no_size_check:
        from granular_ms import estimate

        estimate.check_resources(estimate.dem_triaxial_resources(cfg), f"--particles {cfg.n_particles}")
    summary = ensure_run(out, cfg, comm=comm, restart=args.restart, overwrite=args.overwrite,
                         progress=progress, checkpoint_seconds=args.checkpoint_every,
                         stop_after_steps=args.stop_after_steps)
    if comm is None or comm.rank == 0:
        print(json.dumps({k: summary.get(k) for k in SUMMARY_KEYS}, indent=2))
        log.info("wrote %s, %d snapshots, history.csv", out / RUN_JSON, len(summary["snapshots"]))
    return 0


def register(sub) -> None:
    from granular_ms.commands.options import add_options
    from granular_ms.commands.types import positive_float, positive_int
    from granular_ms.config_keys import DEM_TRIAXIAL as DEM

    p = sub.add_parser("dem", help="built-in DEM engine (numba)")
    dsub = p.add_subparsers(dest="dem_command", metavar="DEM_COMMAND")
    t = dsub.add_parser(
        "triaxial",
        help="isotropic consolidation then triaxial compression of polydisperse spheres",
        description="Quasi-static triaxial test between six rigid frictionless walls: isotropic "
        "consolidation to the confining stress by servo-controlled walls, then constant axial "
        "strain rate (z) with the lateral walls servo-controlled. Writes snapshot_NNNN.npz, "
        "history.csv, checkpoint.npz and run.json to --out, as a unit once the run ends; a "
        "failed or interrupted run is kept next to --out (.NAME.partial) and the same command "
        "continues it.",
    )
    # the defaults of [provider.triaxial], which are TriaxialConfig's (tests/test_cli_options.py),
    # so that building the parser does not import the engine (numba)
    add_options(t, None, DEM, TRIAXIAL_OPTIONS)
    t.add_argument("--out", required=True, metavar="DIR", help="output directory")
    t.add_argument("--stop-after-steps", type=positive_int, default=None, metavar="N",
                   help="stop (with a checkpoint) at the first block end after step N; "
                   "continue later with --restart")
    t.add_argument("--checkpoint-every", type=positive_float, default=300.0, metavar="S",
                   help="also write checkpoint.npz after S seconds of wall time, at the next block "
                   "end (besides every snapshot and every 50 blocks of consolidation; default 300)")
    t.add_argument("--no-size-check", action="store_true",
                   help="run even when the estimated memory or time is beyond the machine")
    t.add_argument("--restart", action="store_true",
                   help="continue the unfinished run kept next to DIR after a failure or Ctrl-C, "
                   "or the run in DIR/checkpoint.npz (settings come from the checkpoint)")
    t.add_argument("--overwrite", action="store_true",
                   help="replace a run with other settings in DIR")
    t.add_argument("--progress", action="store_true", help="progress bar even without a terminal")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.set_defaults(func=run_dem_triaxial_command)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])
