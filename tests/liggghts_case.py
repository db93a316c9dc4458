"""A small LIGGGHTS run written and executed by the tests: real dumps to read.

343 polydisperse spheres (d = 0.8–1.2 mm) on a jittered lattice in a periodic cell are
compressed isotropically by ``fix deform`` (3000 steps) to about 1 MPa, then sheared (z
shortened, x and y stretched; 3000 steps), with ``pair_style gran model hooke/stiffness
tangential history``. Every 500 steps of the shearing LIGGGHTS dumps the atoms and the contacts
of ``compute pair/gran/local id force contactPoint`` in several layouts, and prints its own
stress, the sum of ``compute stress/atom pair`` over all atoms (Pa·m³), with the cell volume.

Serially (``procs=1``) the dumps are:

- ``atoms_*.dump``: one file per timestep, ``id type x y z radius xu yu zu ix iy iz``;
- ``all_atoms.dump``: every timestep in one file, scaled coordinates in another column order,
  ``radius zs ys xs id ix iy iz type``;
- ``contacts_*.dump``: one file per timestep, ``c_pgl[1..9]`` (id1 id2 flag, force, point);
- ``sub_contacts.dump``: every timestep in one file, a reordered subset without the flag and
  the contact point, ``c_pgl[6] c_pgl[2] c_pgl[4] c_pgl[1] c_pgl[5]``.

Under ``mpirun -n 2`` (``procs=2``, ``processors 2 1 1``): per-processor files
``atoms_%_*.dump`` and ``contacts_%_*.dump``.

Tests that use this fail (they do not skip) when ``liggghts`` is not installed: scripts/setup
installs it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

N_SIDE = 7
D50 = 1e-3
L0 = 9e-3
DUMP_EVERY = 500
STEPS_COMPRESS = 3000
STEPS_SHEAR = 3000
#: dumped timesteps
TIMESTEPS = list(range(STEPS_COMPRESS, STEPS_COMPRESS + STEPS_SHEAR + 1, DUMP_EVERY))


def _num(value) -> str:
    """A number as LIGGGHTS reads it: the shortest round-trip decimal of a plain float.

    ``repr`` of a NumPy scalar is ``np.float64(0.001)`` since NumPy 2 (Debian 13), which
    LIGGGHTS' ``atof`` reads as 0 without an error (zero radii and positions)."""
    return repr(float(value))


def write_data(path: Path, seed: int = 1) -> None:
    rng = np.random.default_rng(seed)
    n = N_SIDE ** 3
    spacing = L0 / N_SIDE
    grid = np.stack(np.meshgrid(*[np.arange(N_SIDE)] * 3, indexing="ij"), -1).reshape(-1, 3)
    x = (grid + 0.5 + rng.uniform(-0.1, 0.1, grid.shape)) * spacing
    d = rng.uniform(0.8, 1.2, n) * D50
    lines = ["granular-ms test packing", "", f"{n} atoms", "1 atom types", ""]
    lines += [f"0 {_num(L0)} {a}lo {a}hi" for a in "xyz"]
    lines += ["", "Atoms", ""]
    lines += [f"{k + 1} 1 {_num(d[k])} 2500 {_num(x[k, 0])} {_num(x[k, 1])} {_num(x[k, 2])}"
              for k in range(n)]
    path.write_text("\n".join(lines) + "\n")


def input_script(procs: int) -> str:
    c = " ".join(f"c_pgl[{k}]" for k in range(1, 10))
    if procs == 1:
        dumps = f"""dump da all custom {DUMP_EVERY} atoms_*.dump id type x y z radius xu yu zu ix iy iz
dump db all custom {DUMP_EVERY} all_atoms.dump radius zs ys xs id ix iy iz type
dump dl all local {DUMP_EVERY} contacts_*.dump {c}
dump dm all local {DUMP_EVERY} sub_contacts.dump c_pgl[6] c_pgl[2] c_pgl[4] c_pgl[1] c_pgl[5]"""
    else:
        dumps = f"""dump da all custom {DUMP_EVERY} atoms_%_*.dump id type x y z radius xu yu zu ix iy iz
dump dl all local {DUMP_EVERY} contacts_%_*.dump {c}"""
    lo, hi = 0.15 * L0, 0.85 * L0
    printed = " ".join(f"${{{name}}}" for name in ("st", "s1", "s2", "s3", "s4", "s5", "s6", "vol"))
    final = " ".join(f"{axis} final {_num(lo)} {_num(hi)}" for axis in "xyz")
    return f"""# granular-ms test: periodic cell, compression then shear
atom_style granular
atom_modify map array
boundary p p p
newton off
communicate single vel yes
units si
processors {2 if procs == 2 else 1} 1 1
read_data packing.data
neighbor 2e-4 bin
neigh_modify delay 0
fix m1 all property/global kn peratomtypepair 1 1e4
fix m2 all property/global kt peratomtypepair 1 1e4
fix m3 all property/global gamman peratomtypepair 1 20
fix m4 all property/global gammat peratomtypepair 1 10
fix m5 all property/global coefficientFriction peratomtypepair 1 0.5
pair_style gran model hooke/stiffness tangential history
pair_coeff * *
timestep 2e-6
fix integr all nve/sphere
compute sa all stress/atom pair
compute sig all reduce sum c_sa[1] c_sa[2] c_sa[3] c_sa[4] c_sa[5] c_sa[6]
compute pgl all pair/gran/local id force contactPoint
variable st equal step
variable vol equal vol
variable s1 equal c_sig[1]
variable s2 equal c_sig[2]
variable s3 equal c_sig[3]
variable s4 equal c_sig[4]
variable s5 equal c_sig[5]
variable s6 equal c_sig[6]
fix out all print {DUMP_EVERY} "{printed}" file stress.txt screen no
fix deform all deform 1 {final} remap x
thermo {DUMP_EVERY}
run {STEPS_COMPRESS}
unfix deform
fix deform all deform 1 z erate -5 x erate 2 y erate 2 remap x
{dumps}
run {STEPS_SHEAR}
"""


def _clean_env() -> dict:
    """The environment without the MPI variables of this (possibly MPI-initialised) process."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("OMPI_", "PMIX_", "PMI_", "OPAL_", "PRTE_"))}
    env["OMP_NUM_THREADS"] = "1"
    return env


def liggghts_executable() -> str:
    exe = shutil.which("liggghts")
    if exe is None:
        pytest.fail("the 'liggghts' executable is not installed (Debian package liggghts; "
                    "scripts/setup installs it)")
    return exe


def run(work: Path, procs: int = 1) -> Path:
    """Write the case into ``work`` and run LIGGGHTS on ``procs`` processes; returns ``work``."""
    exe = liggghts_executable()
    work.mkdir(parents=True, exist_ok=True)
    write_data(work / "packing.data")
    (work / "in.case").write_text(input_script(procs))
    # The screen goes to the captured stdout, line-buffered: an error of one processor
    # (``ERROR on proc N``) is written to the screen only, and MPI_Abort would drop a buffer.
    cmd = [exe, "-in", "in.case", "-log", "log.case"]
    stdbuf = shutil.which("stdbuf")
    if stdbuf is not None:
        cmd = [stdbuf, "-oL", "-eL"] + cmd
    if procs > 1:
        mpirun = shutil.which("mpirun")
        if mpirun is None:
            pytest.fail("mpirun is not installed (Debian package openmpi-bin)")
        cmd = [mpirun, "--allow-run-as-root", "--oversubscribe", "-n", str(procs)] + cmd
    proc = subprocess.run(cmd, cwd=work, env=_clean_env(), capture_output=True, text=True,
                          timeout=300)
    log = (work / "log.case").read_text() if (work / "log.case").exists() else ""
    if proc.returncode != 0 or "Loop time" not in log:
        pytest.fail(f"liggghts failed (exit {proc.returncode}) in {work}:\n{log[-3000:]}\n"
                    f"{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
    return work


def reference_stress(work: Path) -> dict[int, np.ndarray]:
    """LIGGGHTS' own stress per printed timestep: Σ stress/atom (pair) / V, ``(3, 3)`` Pa."""
    out = {}
    for line in (work / "stress.txt").read_text().splitlines():
        if line.startswith("#") or not line.strip():
            continue
        v = [float(t) for t in line.split()]
        s = np.array(v[1:7]) / v[7]
        out[int(v[0])] = np.array([[s[0], s[3], s[4]], [s[3], s[1], s[5]], [s[4], s[5], s[2]]])
    return out
