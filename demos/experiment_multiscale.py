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
    "default": {"relative_l2_q": {"0.5": 0.00832738, "0.9": 0.00795863}, "peak_q_multiscale": 461031.5,
                "final_q_multiscale": 378978.1, "band_overlap": 0.9255,
                "mean_eps_s_model": {"0.5": 0.211962, "0.9": 0.211306}},
    "family_b": {"relative_l2_q": {"0.5": 0.0357794, "0.9": 0.0356151}, "peak_q_multiscale": 794669.0,
                 "final_q_multiscale": 731653.4, "band_overlap": 0.7231,
                 "mean_eps_s_model": {"0.5": 0.210952, "0.9": 0.210162}},
    # the other band laws on the default set, looked up by the model's γ (--drive sample)
    "drucker-prager": {"relative_l2_q": {"0.5": 0.0392208, "0.9": 0.0389096}, "peak_q_multiscale": 455426.3,
                       "final_q_multiscale": 371702.7, "band_overlap": 0.6254, "mean_eps_s_model": 0.156945},
    "cone-slip": {"relative_l2_q": 0.0221116, "peak_q_multiscale": 456531.8, "final_q_multiscale": 392085.7,
                  "band_overlap": {"0.5": 0.8309, "0.9": 0.8034},
                  "mean_eps_s_model": {"0.5": 0.156230, "0.9": 0.155320}},
}


def main(argv=None) -> dict:
    return script_main(__doc__, add_experiment_arguments, experiment_demo, report_experiment, REDUCED,
                       "results/experiment_multiscale", argv)


if __name__ == "__main__":
    run_script("demo experiment-multiscale", main)
