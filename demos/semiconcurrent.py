"""Semi-concurrent FE × DEM: the 8-brick triaxial with a live grain cell in every brick.

The DEM triaxial of the DEM multiscale demo (1800 polydisperse spheres at 170 kPa, the direct
simulation or DNS) is predicted twice by the same 2 × 2 × 2 Drucker–Prager continuum (K and G
from the DNS's small-strain probes): hierarchically, each brick taking μ and β from the PIV
history its octant of the DNS recorded; and semi-concurrently, each brick owning a live periodic
cell of 225 spheres (the grains of an octant; the DNS's size distribution and contact law,
compacted to the confining pressure with a particle friction of 0.02, which gives the solid
fraction of the DNS's consolidated core) that is driven, at
every load step, by the brick's deviatoric strain increment at the brick's mean stress and
answers μ = −q/p and β = Δε_v/Δε_s for the next step. q and ε_v against ε_s of the three,
relative L2 differences against the DNS, μ and β of every cell along its own strain path.

    mpirun -n 2 python demos/semiconcurrent.py                 # full case into results/semi_concurrent
    python demos/semiconcurrent.py --seed 1 --out DIR          # another packing
    python demos/semiconcurrent.py --engine lammps             # the cells run by LAMMPS
    python demos/semiconcurrent.py --reduced --out DIR         # the small case the tests run

The DNS runs on rank 0 and is cached in ``OUT/dem``; the cells are spread over the ranks.
``granular-ms demo semi-concurrent`` is the same job.
"""

from granular_ms.commands.demo import add_semi_arguments, report_semi, run_script, script_main, semi_demo

#: The reduced case of the tests: a DNS of 300 spheres to 0.01 axial strain at faster shearing,
#: cells of 60 spheres.
REDUCED = {"particles": 300, "axial_strain": 0.01, "inertial_number": 5e-3, "block_steps": 500,
           "cell_particles": 60, "cell_inertial_number": 2e-3}


def main(argv=None) -> dict:
    return script_main(__doc__, add_semi_arguments, semi_demo, report_semi, REDUCED,
                       "results/semi_concurrent", argv)


if __name__ == "__main__":
    run_script("demo semi-concurrent", main)
