"""The paper's first multiscale computation (Andrade et al. 2011, §4, Figs. 7 and 8).

A DEM triaxial test of 1800 polydisperse spheres at 170 kPa (the direct simulation) is split
into its 8 octants; each octant's friction μ = −q/p and dilatancy β = Δε_v/Δε_s, recorded every
0.001 of axial strain against its accumulated deviatoric strain γ, drive one brick of a
2 × 2 × 2 Drucker–Prager continuum whose only calibrated parameters are K and G, measured by
the DEM with small strain probes of the consolidated packing. The continuum then predicts the
test, and the prediction is compared with the DEM: q and ε_v versus ε_s, relative L2
differences, peak q. The same with the whole sample as one unit cell (the paper's Remark 4,
``--cells 1``).

    mpirun -n 2 python demos/dem_multiscale.py             # full case into results/dem_multiscale
    python demos/dem_multiscale.py --cells 1               # only the one-cell variant
    python demos/dem_multiscale.py --reduced --out DIR     # the small case a test pins

The DEM runs on rank 0 and is cached in ``OUT/dem``: a second run only redoes the upscaling and
the continuum (seconds). ``granular-ms demo dem-multiscale`` is the same job.
"""

from granular_ms.commands.demo import add_dem_arguments, dem_demo, report_dem, run_script, script_main

#: The reduced case of the test: 300 spheres to 0.02 axial strain, faster shearing.
REDUCED = {"particles": 300, "axial_strain": 0.02, "inertial_number": 5e-3, "block_steps": 500}
#: What the reduced case gives on Debian 12 (tests/test_demo_dem_multiscale.py checks the bound
#: L2 q < 0.10 on every build, since another numpy/numba build shears another valid sample).
PINNED = {"8": {"relative_l2_q": 0.0482, "peak_q_multiscale": 235.8e3},
          "1": {"relative_l2_q": 0.0690, "peak_q_multiscale": 218.8e3}}


def main(argv=None) -> dict:
    return script_main(__doc__, add_dem_arguments, dem_demo, report_dem, REDUCED, "results/dem_multiscale", argv)


if __name__ == "__main__":
    run_script("demo dem-multiscale", main)
