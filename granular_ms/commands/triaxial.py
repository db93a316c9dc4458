"""``granular-ms triaxial CONFIG.toml``: the continuum triaxial of a run configuration."""

from __future__ import annotations


def run(args) -> int:
    from granular_ms import config
    from granular_ms.multiscale import run_triaxial

    cfg = config.load(args.config)
    if not args.no_size_check:
        from mpi4py import MPI

        from granular_ms.estimate import available_memory_mb

        comm = MPI.COMM_WORLD
        # one reading for every rank, so that all of them take the same decision
        config.check_size(cfg, comm.size, comm.bcast(available_memory_mb(), root=0))
    summary = run_triaxial(cfg, out_dir=args.out)
    from mpi4py import MPI

    if MPI.COMM_WORLD.rank == 0:
        print(f"peak q = {summary['peak_q']:.6g} Pa, final q = {summary['final_q']:.6g} Pa, "
              f"{summary['steps']} steps, {summary['newton_iterations']} Newton iterations, "
              f"{summary['wall_time_s']:.1f} s on {summary['ranks']} rank(s); "
              f"results in {args.out or cfg.output_dir}/")
    return 0


def register(sub) -> None:
    p = sub.add_parser("triaxial", help="run the continuum triaxial test described by a TOML file")
    p.add_argument("config", help="run configuration (TOML: [mesh] [material] [loading] [solver] [provider] [output])")
    p.add_argument("--out", default=None, help="output directory (overrides [output] dir)")
    p.add_argument("--no-size-check", action="store_true",
                   help="run even when the estimated memory exceeds the available memory "
                   "(the estimate counts the mesh's dofs without building it)")
    p.set_defaults(func=run)
