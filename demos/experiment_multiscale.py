"""The paper's second multiscale computation (Andrade et al. 2011, §5, Figs. 10 to 13).

A triaxial experiment imaged by X-ray CT and 3D-DIC — by default a manufactured Hostun-like
data set: an 11 mm × 22 mm cylinder at 100 kPa, 8 stages, elastic to about 0.044 axial strain,
peak near 0.094 and a dilatant shear band after it — is analysed: element strains per stage,
the elastic stages, G and K, μ_cv, the band (accumulated ε_s above 0.15) and its plastic
dilatancy β versus the global ε_s, μ = β + μ_cv (docs/dic-calibration.md). These drive a
Drucker–Prager model of the gmsh cylinder (or of bricks on the DIC element centroids) whose
band, once it forms, slips on the plane the DIC band fits (``--band-law``), looked up at the
DIC's γ at each step's platen travel (``--drive``); its predicted q(ε_s) and ε_s map are
compared with the experiment's.

    mpirun -n 2 python demos/experiment_multiscale.py            # into results/experiment_multiscale
    python demos/experiment_multiscale.py --data DIR --out OUT   # a data set of your own
    python demos/experiment_multiscale.py --reduced --out DIR    # the coarse case a test pins
    python demos/experiment_multiscale.py --mesh dic-bricks      # bricks on the DIC centroids (Fig. 9)

``granular-ms demo experiment-multiscale`` is the same job.
"""

from granular_ms.commands.demo import (add_experiment_arguments, experiment_demo, report_experiment, run_script,
                                       script_main)

#: The reduced case of the test: a coarse mesh, one load step per DIC stage.
REDUCED = {"mesh_size": None, "mesh_divisions": 2.75, "steps_per_stage": 1}
#: What the reduced case gives on the default set and on the second family
#: (tests/dic_family_b.py), checked by tests/test_demo_experiment_multiscale.py.
PINNED = {
    # the defaults: the slip band on linear tetrahedra, looked up by the travel; where Debian 12
    # (dolfinx 0.5, gmsh 4.8) and Debian 13 (0.9, gmsh 4.13) differ beyond the tests'
    # tolerances, both are given, measured
    "default": {"relative_l2_q": {"0.5": 0.0024188, "0.9": 0.0023623}, "peak_q_multiscale": 461031.5,
                "final_q_multiscale": 378730.2, "band_overlap": {"0.5": 0.9255, "0.9": 0.9119},
                "mean_eps_s_model": {"0.5": 0.215012, "0.9": 0.214340}},
    "family_b": {"relative_l2_q": {"0.5": 0.0353142, "0.9": 0.0350880}, "peak_q_multiscale": 794184.4,
                 "final_q_multiscale": 731653.5, "band_overlap": 0.7231,
                 "mean_eps_s_model": {"0.5": 0.220187, "0.9": 0.219391}},
    # the other band laws on the default set, looked up by the model's γ (--drive sample)
    "drucker-prager": {"relative_l2_q": {"0.5": 0.0424728, "0.9": 0.0421413}, "peak_q_multiscale": 455235.0,
                       "final_q_multiscale": 369891.7, "band_overlap": {"0.5": 0.6265, "0.9": 0.6342},
                       "mean_eps_s_model": 0.157983},
    "cone-slip": {"relative_l2_q": 0.0231621, "peak_q_multiscale": 456395.6, "final_q_multiscale": 389850.1,
                  "band_overlap": {"0.5": 0.8481, "0.9": 0.8381},
                  "mean_eps_s_model": {"0.5": 0.161047, "0.9": 0.159951}},
}


def main(argv=None) -> dict:
    return script_main(__doc__, add_experiment_arguments, experiment_demo, report_experiment, REDUCED,
                       "results/experiment_multiscale", argv)


if __name__ == "__main__":
    run_script("demo experiment-multiscale", main)
