"""Speed of the built-in DEM against LIGGGHTS on the same dense packing, and of a full triaxial.

    python benchmarks/dem_vs_liggghts.py [--particles 1800] [--steps 20000] [--repeats 2]
        [--out results/dem_vs_liggghts] [--triaxial-run DIR | --skip-triaxial]

1. **Triaxial**: the built-in engine runs the full test (isotropic consolidation to 170 kPa,
   then shearing to 0.2 axial strain) and its wall time is reported (``--triaxial-run DIR``
   reuses a finished run instead; ``--skip-triaxial`` only consolidates). Its consolidated
   reference stage (``snapshot_0000.npz``) is the dense packing of the comparison.
2. **Same packing, same model, one core**: the packing is written as a LIGGGHTS data file and
   both codes integrate it for ``--steps`` steps between six fixed frictionless walls, from rest
   and without tangential history: LIGGGHTS 3.8 (``pair_style gran model hooke/stiffness
   tangential history``, ``fix wall/gran`` primitive planes, ``fix nve/sphere``, ``neighbor``
   bin with the same skin, ``OMP_NUM_THREADS=1``, no MPI) and the built-in engine with the same
   ``k_n``, ``k_t``, ``μ_p``, time step and skin, local damping off. LIGGGHTS takes one damping
   coefficient per type pair (``γ = c / m*``): it is set to ``2 ζ sqrt(k / m*)`` for the
   reduced mass ``m*`` of two median spheres (of a median sphere for the walls), which is the
   built-in engine's per-contact value for that pair. LIGGGHTS' time is its ``Loop time``; the
   built-in engine's is the time of its stepping call, after compilation. Each code runs
   ``--repeats`` times, alternating, and the best is kept (the machine is shared).
   Fairness is checked by the mean coordination number (particle contacts, ``compute
   contact/atom``) and the mean stress of the particle contacts of both codes, at start and end.

Prints a table and writes ``dem_vs_liggghts.json`` (particle-steps per second of both codes and
their ratio, coordination numbers, stresses, triaxial time) into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def write_liggghts_data(path: Path, positions, radii, density: float, box) -> None:
    """LIGGGHTS ``atom_style granular`` data file: ``id type diameter density x y z``."""
    pad = 0.05 * float(np.max(radii))
    lines = ["LIGGGHTS data file written by granular-ms benchmarks/dem_vs_liggghts.py", "",
             f"{len(radii)} atoms", "2 atom types", ""]
    for a, name in enumerate("xyz"):
        lines.append(f"{box[2 * a] - pad:.16e} {box[2 * a + 1] + pad:.16e} {name}lo {name}hi")
    lines += ["", "Atoms", ""]
    for k, (x, r) in enumerate(zip(positions, radii)):
        lines.append(f"{k + 1} 1 {2 * r:.16e} {density:.16e} {x[0]:.16e} {x[1]:.16e} {x[2]:.16e}")
    path.write_text("\n".join(lines) + "\n")


def liggghts_input(data: str, contact, dt: float, skin: float, box, steps: int,
                   m50: float) -> str:
    """Input script of the comparison (two types: 1 particles, 2 walls)."""
    g_pp = 2.0 * contact.zeta_n * math.sqrt(contact.kn / (0.5 * m50))
    gt_pp = 2.0 * contact.zeta_t * math.sqrt(contact.kt / (0.5 * m50))
    g_pw = 2.0 * contact.zeta_wall * math.sqrt(contact.kn_wall / m50)
    kn, kt, kw = contact.kn, contact.kt, contact.kn_wall
    walls = "\n".join(
        f"fix w{k} all wall/gran model hooke/stiffness tangential history primitive type 2 "
        f"{'xyz'[k // 2]}plane {box[k]:.16e}" for k in range(6))
    every = max(1, steps // 10)
    return f"""# granular-ms benchmark: same packing and contact law as the built-in engine
atom_style granular
atom_modify map array
boundary f f f
newton off
communicate single vel yes
units si
processors 1 1 1
read_data {data}
neighbor {skin:.16e} bin
neigh_modify delay 0
fix m1 all property/global kn peratomtypepair 2 {kn:.16e} {kw:.16e} {kw:.16e} {kw:.16e}
fix m2 all property/global kt peratomtypepair 2 {kt:.16e} {kt:.16e} {kt:.16e} {kt:.16e}
fix m3 all property/global gamman peratomtypepair 2 {g_pp:.16e} {g_pw:.16e} {g_pw:.16e} {g_pw:.16e}
fix m4 all property/global gammat peratomtypepair 2 {gt_pp:.16e} 0 0 0
fix m5 all property/global coefficientFriction peratomtypepair 2 {contact.mu:.16e} 0 0 0
pair_style gran model hooke/stiffness tangential history
pair_coeff * *
timestep {dt:.16e}
{walls}
fix integr all nve/sphere
compute cn all contact/atom
compute zavg all reduce ave c_cn
compute sa all stress/atom
compute sig all reduce sum c_sa[1] c_sa[2] c_sa[3]
thermo_style custom step atoms ke c_zavg c_sig[1] c_sig[2] c_sig[3]
thermo_modify norm no
thermo {every}
run {steps}
"""


def run_liggghts(work: Path, steps: int) -> dict:
    exe = shutil.which("liggghts")
    if exe is None:
        raise SystemExit("liggghts not found (Debian package 'liggghts')")
    env = dict(os.environ, OMP_NUM_THREADS="1")
    # The screen goes to the captured stdout, line-buffered: an error of one processor
    # (``ERROR on proc N``) is written to the screen only, and MPI_Abort would drop a buffer.
    cmd = [exe, "-in", "in.bench", "-log", "log.bench"]
    stdbuf = shutil.which("stdbuf")
    if stdbuf is not None:
        cmd = [stdbuf, "-oL", "-eL"] + cmd
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    log = (work / "log.bench").read_text() if (work / "log.bench").exists() else ""
    if proc.returncode != 0 or "Loop time" not in log:
        raise SystemExit(f"liggghts failed (exit {proc.returncode}); see {work / 'log.bench'}\n"
                         f"{proc.stdout[-2000:]}{proc.stderr[-2000:]}")
    m = re.search(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", log)
    loop, procs, nsteps, natoms = float(m.group(1)), int(m.group(2)), int(m.group(3)), int(m.group(4))
    rows, columns, reading = [], None, False
    for line in log.splitlines():
        parts = line.split()
        if parts[:2] == ["Step", "Atoms"]:
            columns, reading = parts, True
            continue
        if reading:
            try:
                values = [float(p) for p in parts]
            except ValueError:
                values = []
            if len(values) != len(columns):
                reading = False
                continue
            rows.append(values)
    if not rows:
        raise SystemExit(f"no thermo output in {work / 'log.bench'}")
    return {"loop_time_s": loop, "wall_time_s": wall, "procs": procs, "steps": nsteps,
            "atoms": natoms, "thermo": np.array(rows), "columns": columns}


def pair_stress(engine) -> np.ndarray:
    """Love–Weber stress of the particle contacts only (3,) diagonal, Pa: the part LIGGGHTS'
    ``compute stress/atom`` of the pair style reports."""
    act = engine.active_pairs()
    d = engine.pos[engine.pair_j[act]] - engine.pos[engine.pair_i[act]]
    vol = float(np.prod(engine.wall_pos[1::2] - engine.wall_pos[0::2]))
    return np.einsum("ci,ci->i", engine.pair_force[act], d) / vol


def builtin_engine(snap, contact, density, dt, skin):
    from granular_ms.dem.engine import Engine

    eng = Engine(snap.positions, snap.radii, contact, density, dt, box=snap.box, skin=skin,
                 ids=snap.ids)
    return eng


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--particles", type=int, default=1800)
    ap.add_argument("--steps", type=int, default=20000, help="steps of the side-by-side run")
    ap.add_argument("--repeats", type=int, default=2, help="runs of each code (best kept)")
    ap.add_argument("--axial-strain", type=float, default=0.2, help="strain of the full triaxial")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/dem_vs_liggghts")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--triaxial-run", metavar="DIR", help="reuse this finished triaxial run")
    g.add_argument("--skip-triaxial", action="store_true", help="only consolidate the packing")
    args = ap.parse_args(argv)

    from granular_ms.dem.triaxial import TriaxialConfig, TriaxialRun
    from granular_ms.micro.snapshot import load_snapshot

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report: dict = {"machine": {"cpus": os.cpu_count(), "load_average_start": os.getloadavg()}}

    # 1. full triaxial (or reuse), whose reference stage is the dense packing
    if args.triaxial_run:
        tri_dir = Path(args.triaxial_run)
        summary = json.loads((tri_dir / "run.json").read_text())
    else:
        tri_dir = out / "triaxial"
        if tri_dir.exists():
            shutil.rmtree(tri_dir)
        strain = 0.0 if args.skip_triaxial else args.axial_strain
        cfg = TriaxialConfig(n_particles=args.particles, axial_strain=strain, seed=args.seed)
        print(f"triaxial: {args.particles} spheres to axial strain {strain} ...", flush=True)
        summary = TriaxialRun(cfg, tri_dir, progress=sys.stderr.isatty()).run()
    report["triaxial"] = {k: summary.get(k) for k in (
        "completed", "n_particles", "axial_strain", "steps", "consolidation_steps", "shear_steps",
        "dt", "wall_time_s", "kernel_time_s", "particle_steps_per_s", "peak_q", "peak_mu",
        "axial_strain_at_peak_q", "final_mu", "final_eps_v", "max_inertial_number",
        "final_unbalanced_force", "consolidated")}
    report["triaxial"]["directory"] = str(tri_dir)
    snap = load_snapshot(tri_dir / "snapshot_0000.npz")
    cfg = TriaxialConfig.from_dict(summary["config"])
    contact = cfg.contact(local_damping=0.0)
    density, dt = cfg.density, summary["dt"]
    skin = 0.2 * float(snap.radii.mean())  # the engine's default
    m50 = density * 4.0 / 3.0 * math.pi * (0.5 * cfg.d50) ** 3

    # 2. the same packing in both codes
    work = out / "liggghts"
    work.mkdir(exist_ok=True)
    write_liggghts_data(work / "packing.data", snap.positions, snap.radii, density, snap.box)
    (work / "in.bench").write_text(liggghts_input("packing.data", contact, dt, skin, snap.box,
                                                  args.steps, m50))
    warm = builtin_engine(snap, contact, density, dt, skin)
    warm.run(10)  # compile (or load the cache) outside the timing

    lig_runs, own_runs = [], []
    for rep in range(args.repeats):
        print(f"repeat {rep + 1}/{args.repeats}: LIGGGHTS {args.steps} steps ...", flush=True)
        lig_runs.append(run_liggghts(work, args.steps))
        print(f"repeat {rep + 1}/{args.repeats}: built-in {args.steps} steps ...", flush=True)
        eng = builtin_engine(snap, contact, density, dt, skin)
        z0, s0 = eng.coordination_number(), pair_stress(eng)
        t0 = time.perf_counter()
        eng.run(args.steps)
        own_runs.append({"time_s": time.perf_counter() - t0, "engine": eng, "z0": z0, "s0": s0})

    lig = min(lig_runs, key=lambda r: r["loop_time_s"])
    own = min(own_runs, key=lambda r: r["time_s"])
    n = snap.num_particles
    cols = lig["columns"]
    th = lig["thermo"]
    vol = float(np.prod(snap.lengths))

    def lig_sig(row):
        return row[[cols.index(f"sig[{k}]") for k in (1, 2, 3)]] / vol

    eng = own["engine"]
    report["packing"] = {"n_particles": n, "solid_fraction": float(
        np.sum(4 / 3 * np.pi * snap.radii**3) / vol), "box": snap.box.tolist(),
        "source": str(tri_dir / "snapshot_0000.npz")}
    report["model"] = {"kn": contact.kn, "kt": contact.kt, "mu_p": contact.mu,
                       "zeta_n": contact.zeta_n, "zeta_t": contact.zeta_t, "kn_wall": contact.kn_wall,
                       "dt": dt, "skin": skin, "steps": args.steps,
                       "liggghts_damping": "gamman/gammat = 2 zeta sqrt(k/m*) of the median pair"}
    report["liggghts"] = {
        "version": "3.8.0 (Debian)", "loop_time_s": lig["loop_time_s"],
        "particle_steps_per_s": n * args.steps / lig["loop_time_s"],
        "all_loop_times_s": [r["loop_time_s"] for r in lig_runs],
        "coordination_start": float(th[0, cols.index("zavg")]),
        "coordination_end": float(th[-1, cols.index("zavg")]),
        "pair_stress_start_pa": lig_sig(th[0]).tolist(),
        "pair_stress_end_pa": lig_sig(th[-1]).tolist(),
    }
    report["builtin"] = {
        "time_s": own["time_s"],
        "particle_steps_per_s": n * args.steps / own["time_s"],
        "all_times_s": [r["time_s"] for r in own_runs],
        "coordination_start": own["z0"],
        "coordination_end": eng.coordination_number(),
        "pair_stress_start_pa": own["s0"].tolist(),
        "pair_stress_end_pa": pair_stress(eng).tolist(),
        "neighbour_rebuilds": int(eng.counters[0]),
    }
    report["ratio_builtin_over_liggghts"] = (report["builtin"]["particle_steps_per_s"]
                                             / report["liggghts"]["particle_steps_per_s"])
    report["machine"]["load_average_end"] = os.getloadavg()
    (out / "dem_vs_liggghts.json").write_text(json.dumps(report, indent=2) + "\n")

    L, B, T = report["liggghts"], report["builtin"], report["triaxial"]
    print(f"\nsame dense packing, {n} spheres, {args.steps} steps, one core")
    print(f"{'':24s}{'LIGGGHTS':>14s}{'built-in':>14s}")
    print(f"{'particle-steps/s':24s}{L['particle_steps_per_s']:14.4g}{B['particle_steps_per_s']:14.4g}")
    print(f"{'time (s)':24s}{L['loop_time_s']:14.4g}{B['time_s']:14.4g}")
    print(f"{'coordination start':24s}{L['coordination_start']:14.4f}{B['coordination_start']:14.4f}")
    print(f"{'coordination end':24s}{L['coordination_end']:14.4f}{B['coordination_end']:14.4f}")
    for k, name in enumerate("xyz"):
        print(f"{'pair stress ' + name * 2 + ' end (kPa)':24s}{L['pair_stress_end_pa'][k] / 1e3:14.4f}"
              f"{B['pair_stress_end_pa'][k] / 1e3:14.4f}")
    print(f"ratio built-in / LIGGGHTS: {report['ratio_builtin_over_liggghts']:.3f}")
    if T.get("wall_time_s") is not None:
        print(f"\ntriaxial ({T['n_particles']} spheres, axial strain {T['axial_strain']:.3g}): "
              f"{T['wall_time_s']:.1f} s wall, {T['steps']} steps "
              f"({T['consolidation_steps']} consolidation), "
              f"{T['particle_steps_per_s']:.4g} particle-steps/s; peak q {T['peak_q']:.4g} Pa, "
              f"peak mu {T['peak_mu']:.4g}, max inertial number {T['max_inertial_number']}")
    print(f"wrote {out / 'dem_vs_liggghts.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
