"""The paper's second multiscale computation (Andrade et al. 2011, §5, Figs. 10 to 13).

A triaxial experiment imaged by X-ray CT and 3D-DIC — by default a manufactured Hostun-like
data set: an 11 mm × 22 mm cylinder at 100 kPa, 8 stages, elastic to about 0.044 axial strain,
peak near 0.094 and a dilatant shear band after it — is analysed: element strains per stage,
the elastic stages, G and K, μ_cv, the band (accumulated ε_s above 0.15) and its plastic
dilatancy β versus the global ε_s, μ = β + μ_cv (docs/dic-calibration.md). These drive a
Drucker–Prager model of the gmsh cylinder (or of bricks on the DIC element centroids), whose
predicted q(ε_s) and ε_s map are compared with the experiment's.

    mpirun -n 2 python demos/experiment_multiscale.py            # into results/experiment_multiscale
    python demos/experiment_multiscale.py --data DIR --out OUT   # a data set of your own
    python demos/experiment_multiscale.py --reduced --out DIR    # the coarse case a test pins
    python demos/experiment_multiscale.py --mesh dic-bricks      # bricks on the DIC centroids (Fig. 9)

``granular-ms demo experiment-multiscale`` is the same job.
"""

import argparse

from granular_ms.commands.demo import add_experiment_arguments, experiment_demo, report_experiment

#: The reduced case of the test: a coarse mesh, one load step per DIC stage.
REDUCED = {"mesh_size": None, "mesh_divisions": 2.75, "steps_per_stage": 1}
#: What the reduced case gives on the default set and on the second family
#: (tests/dic_family_b.py), checked by tests/test_demo_experiment_multiscale.py.
PINNED = {
    # the relative L2 of q differs by 8e-3 relative between Debian 12 (dolfinx 0.5, gmsh 4.8)
    # and Debian 13 (0.9, gmsh 4.13), measured; the others agree within the tests' tolerances
    "default": {"relative_l2_q": {"0.5": 0.0392208, "0.9": 0.0389096}, "peak_q_multiscale": 455426.3,
                "final_q_multiscale": 371702.7, "band_overlap": 0.6254, "mean_eps_s_model": 0.156945},
    "family_b": {"relative_l2_q": 0.1064946, "peak_q_multiscale": 703410.8,
                 "final_q_multiscale": 703410.8, "band_overlap": 0.1237, "mean_eps_s_model": 0.13674},
}


def main(argv=None) -> dict:
    from mpi4py import MPI

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_experiment_arguments(parser, out_default="results/experiment_multiscale")
    parser.add_argument("--reduced", action="store_true", help=f"the coarse test case {REDUCED}")
    args = parser.parse_args(argv)
    if args.reduced:
        vars(args).update(REDUCED)
    summary = experiment_demo(args)
    if MPI.COMM_WORLD.rank == 0:
        report_experiment(summary, args.out)
    return summary


if __name__ == "__main__":
    import logging
    import sys

    from granular_ms.cli import guarded

    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("granular_ms.continuum").setLevel(logging.WARNING)
    # errors as the command line reports them: one line, every rank ending
    sys.exit(guarded("demo experiment-multiscale", lambda: main() and 0))
