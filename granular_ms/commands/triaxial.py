"""``granular-ms triaxial CONFIG.toml``: the continuum triaxial of a run configuration."""

from __future__ import annotations

import logging
from pathlib import Path

from granular_ms.errors import InputError

log = logging.getLogger(__name__)


def load_config(path: str):
    """The run configuration, with a file that cannot be read named in one line."""
    from granular_ms import config

    try:
        return config.load(path)
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not UTF-8 text (byte {exc.start}): a TOML file is UTF-8") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, not a configuration file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read the configuration: {exc.strerror or exc}") from None


def run(args) -> int:
    from mpi4py import MPI

    from granular_ms.staging import staged

    comm = MPI.COMM_WORLD
    cfg = load_config(args.config)
    if not args.no_size_check:
        from granular_ms.config import check_size
        from granular_ms.estimate import available_memory_mb

        # one reading for every rank, so that all of them take the same decision
        check_size(cfg, comm.size, comm.bcast(available_memory_mb(), root=0))
    out = Path(args.out) if args.out else cfg.output_dir
    option = "--out" if args.out else f"{args.config}: [output] dir"
    checkpoint = cfg.checkpoint or args.restart
    seed = None
    if checkpoint:
        from granular_ms.continuum import checkpoint as ck
        from granular_ms.workflows.parallel import on_root

        digest = ck.config_digest(cfg)
        seed = on_root(comm, lambda: ck.plan(out, digest, comm.size, args.restart, option),
                       f"checking {option} {out}")
        if seed is not None and comm.rank == 0:
            log.info("continuing the unfinished run in %s", seed)
    # with checkpoints, a failed or interrupted run keeps its work next to `out`, to be continued
    with staged(out, comm=comm, option=option, inputs=[args.config], seed=seed,
                keep_partial=checkpoint) as stage:
        from granular_ms.multiscale import run_continuum  # dolfinx: only once --out is usable

        summary = run_continuum(cfg, comm, out_dir=stage, checkpoint=checkpoint,
                                restart=seed is not None).summary
    if comm.rank == 0:
        print(f"peak q = {summary['peak_q']:.6g} Pa, final q = {summary['final_q']:.6g} Pa, "
              f"{summary['steps']} steps, {summary['newton_iterations']} Newton iterations, "
              f"{summary['wall_time_s']:.1f} s on {summary['ranks']} rank(s); "
              f"results in {out}/")
    return 0


def register(sub) -> None:
    p = sub.add_parser("triaxial", help="run the continuum triaxial test described by a TOML file")
    p.add_argument("config", help="run configuration (TOML: [mesh] [material] [loading] [solver] [provider] [output])")
    p.add_argument("--out", default=None, help="output directory (overrides [output] dir)")
    p.add_argument("--no-size-check", action="store_true",
                   help="run even when the estimated memory exceeds the available memory "
                   "(the estimate counts the mesh's dofs without building it)")
    p.add_argument("--restart", action="store_true",
                   help="continue the unfinished run of this configuration kept next to the output "
                   "directory (.NAME.partial) after a failure or Ctrl-C; it writes a checkpoint after "
                   "every load step ([output] checkpoint) and ends as the uninterrupted run")
    p.set_defaults(func=run)
