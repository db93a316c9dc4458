"""Real LIGGGHTS output of a walled box: the contacts of compute wall/gran/local are used.

216 spheres (d = 0.9–1.05 mm) on a jittered lattice in a box of six frictionless mesh walls
(``fix mesh/surface/stress``, two triangles each, listed x− x+ y− y+ z− z+ in ``fix wall/gran``)
are compressed by moving the x+, y+ and z+ walls inwards (4000 steps), then left to settle with
the walls at rest (2000 steps, dumped every 500). LIGGGHTS prints the wall forces of its meshes
and ``compute stress/atom pair`` summed over the atoms. The stress averaged from the dumps with
the wall contacts (per-particle form) must be LIGGGHTS' wall force / wall area; without the wall
dump it is the particle-contact part only (LIGGGHTS' stress/atom pair), and lacks the wall term.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from liggghts_case import _clean_env, _num, liggghts_executable

from granular_ms.cli import main
from granular_ms.liggghts import read_snapshots
from granular_ms.micro.stress import average_stress, wall_normal_stress
from granular_ms.pivs import read_csv

N_SIDE = 6
SPACING = 1.1e-3
L0 = N_SIDE * SPACING
MARGIN = 2e-4  # the domain encloses the walls
SPEED = 0.13  # m/s, of the x+, y+, z+ walls
DT = 2e-6
STEPS_COMPRESS = 4000
STEPS_SETTLE = 2000
DUMP_EVERY = 500
L1 = L0 - SPEED * STEPS_COMPRESS * DT  # the final wall gap on every axis
TIMESTEPS = list(range(STEPS_COMPRESS, STEPS_COMPRESS + STEPS_SETTLE + 1, DUMP_EVERY))
FACES = ("xm", "xp", "ym", "yp", "zm", "zp")


def write_case(work: Path, seed: int = 2) -> None:
    rng = np.random.default_rng(seed)
    grid = np.stack(np.meshgrid(*[np.arange(N_SIDE)] * 3, indexing="ij"), -1).reshape(-1, 3)
    x = (grid + 0.5 + rng.uniform(-0.05, 0.05, grid.shape)) * SPACING
    d = rng.uniform(0.9, 1.05, len(x)) * 1e-3
    lines = ["granular-ms walled box", "", f"{len(x)} atoms", "2 atom types", ""]
    lines += [f"{_num(-MARGIN)} {_num(L0 + MARGIN)} {a}lo {a}hi" for a in "xyz"]
    lines += ["", "Atoms", ""]
    lines += [f"{k + 1} 1 {_num(d[k])} 2500 {_num(x[k, 0])} {_num(x[k, 1])} {_num(x[k, 2])}"
              for k in range(len(x))]
    (work / "packing.data").write_text("\n".join(lines) + "\n")
    for face in FACES:
        axis = "xyz".index(face[0])
        a, b = [i for i in range(3) if i != axis]
        c = 0.0 if face[1] == "m" else L0

        def vertex(u, v):
            p = [0.0, 0.0, 0.0]
            p[axis], p[a], p[b] = c, u, v
            return "vertex " + " ".join(_num(t) for t in p)

        out = [f"solid {face}"]
        for tri in (((0, 0), (L0, 0), (L0, L0)), ((0, 0), (L0, L0), (0, L0))):
            out += ["facet normal 0 0 0", "outer loop"] + [vertex(*uv) for uv in tri]
            out += ["endloop", "endfacet"]
        out.append(f"endsolid {face}")
        (work / f"{face}.stl").write_text("\n".join(out) + "\n")
    meshes = "\n".join(f"fix {f} all mesh/surface/stress file {f}.stl type 2" for f in FACES)
    forces = " ".join(f"$(f_{f}[{'xyz'.index(f[0]) + 1}])" for f in FACES)
    sums = " ".join(f"$(c_sig[{k}])" for k in range(1, 7))
    pgl = " ".join(f"c_pgl[{k}]" for k in range(1, 10))
    wgl = " ".join(f"c_wgl[{k}]" for k in range(1, 13))
    (work / "in.case").write_text(f"""# granular-ms test: walled box compressed by mesh walls
atom_style granular
atom_modify map array
boundary f f f
newton off
communicate single vel yes
units si
read_data packing.data
neighbor 2e-4 bin
neigh_modify delay 0
fix m1 all property/global kn peratomtypepair 2 1e4 1e4 1e4 1e4
fix m2 all property/global kt peratomtypepair 2 1e4 1e4 1e4 1e4
fix m3 all property/global gamman peratomtypepair 2 20 20 20 20
fix m4 all property/global gammat peratomtypepair 2 10 10 10 10
fix m5 all property/global coefficientFriction peratomtypepair 2 0.5 0.0 0.0 0.0
pair_style gran model hooke/stiffness tangential history
pair_coeff * *
timestep {_num(DT)}
{meshes}
fix walls all wall/gran model hooke/stiffness tangential history mesh n_meshes 6 meshes {' '.join(FACES)}
fix integr all nve/sphere
compute sa all stress/atom pair
compute sig all reduce sum c_sa[1] c_sa[2] c_sa[3] c_sa[4] c_sa[5] c_sa[6]
compute pgl all pair/gran/local id force contactPoint
compute wgl all wall/gran/local pos id force
variable st equal step
fix out all print {DUMP_EVERY} "${{st}} {sums} {forces}" file stress.txt screen no
fix mv1 all move/mesh mesh xp linear {_num(-SPEED)} 0. 0.
fix mv2 all move/mesh mesh yp linear 0. {_num(-SPEED)} 0.
fix mv3 all move/mesh mesh zp linear 0. 0. {_num(-SPEED)}
thermo {DUMP_EVERY}
run {STEPS_COMPRESS}
unfix mv1
unfix mv2
unfix mv3
dump da all custom {DUMP_EVERY} atoms_*.dump id type x y z radius
dump dl all local {DUMP_EVERY} contacts_*.dump {pgl}
dump dw all local {DUMP_EVERY} walls_*.dump {wgl}
run {STEPS_SETTLE}
""")


@pytest.fixture(scope="module")
def walled(tmp_path_factory):
    import shutil
    import subprocess

    work = tmp_path_factory.mktemp("liggghts_walls")
    write_case(work)
    cmd = [liggghts_executable(), "-in", "in.case", "-log", "log.case"]
    if shutil.which("stdbuf"):
        cmd = [shutil.which("stdbuf"), "-oL", "-eL"] + cmd
    proc = subprocess.run(cmd, cwd=work, env=_clean_env(), capture_output=True, text=True,
                          timeout=300)
    log = (work / "log.case").read_text() if (work / "log.case").exists() else ""
    if proc.returncode != 0 or "Loop time" not in log:
        pytest.fail(f"liggghts failed (exit {proc.returncode}) in {work}:\n{log[-3000:]}\n"
                    f"{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
    return work


def printed(work: Path) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Timestep → (Σ stress/atom pair (6,), Pa·m³; normal force on each mesh (6,), N)."""
    out = {}
    for line in (work / "stress.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            v = [float(t) for t in line.split()]
            out[int(v[0])] = (np.array(v[1:7]), np.array(v[7:13]))
    return out


def wall_stress(forces: np.ndarray) -> np.ndarray:
    """LIGGGHTS' normal stresses from its mesh forces: (F_j− − F_j+)·e_j / (2 A_j), Pa."""
    return np.array([(forces[2 * j] - forces[2 * j + 1]) / (2 * L1 * L1) for j in range(3)])


def test_wall_contacts_give_the_wall_stress(walled):
    ref = printed(walled)
    snaps = read_snapshots(walled / "atoms_*.dump", walled / "contacts_*.dump",
                           walls=walled / "walls_*.dump")
    bare = read_snapshots(walled / "atoms_*.dump", walled / "contacts_*.dump")
    assert [s.timestep for s in snaps] == TIMESTEPS
    volume = L1 ** 3
    errors, lost, pair_errors = {}, {}, {}
    for s, b in zip(snaps, bare):
        sums, forces = ref[s.timestep]
        assert s.meta["wall_meshes"] == dict(zip(map(str, range(6)),
                                                 ("x-", "x+", "y-", "y+", "z-", "z+")))
        assert s.meta["wall_contacts"].startswith("from compute wall/gran/local")
        assert b.meta["wall_contacts"].startswith("none dumped")
        assert np.all(s.contact_is_wall[b.num_contacts:]) and s.num_contacts > b.num_contacts + 100
        # the box is moved from LIGGGHTS' domain to the walls
        np.testing.assert_allclose(s.box, [0, L1] * 3, atol=1e-9)
        np.testing.assert_allclose(b.box, [-MARGIN, L0 + MARGIN] * 3, atol=1e-9)
        # the wall forces of the dumps are LIGGGHTS' mesh forces
        wf = np.array([s.wall_forces[k, k // 2] for k in range(6)])
        np.testing.assert_allclose(wf, forces, rtol=1e-3, atol=1e-4 * np.abs(forces).max())
        sigma = wall_stress(forces)
        assert np.all(sigma < -2e5)
        with_walls = np.diag(average_stress(s))
        without = np.diag(average_stress(b, volume))
        errors[s.timestep] = float(np.max(np.abs(with_walls / sigma - 1)))
        lost[s.timestep] = float(np.min(np.abs(without / sigma - 1)))
        # the particle-contact part is LIGGGHTS' stress/atom pair
        pair = np.diag(average_stress(b, volume))
        pair_errors[s.timestep] = float(np.max(np.abs(pair / (sums[:3] / volume) - 1)))
        np.testing.assert_allclose(wall_normal_stress(s), with_walls, rtol=0.01)
    print(f"walled box: |σ_jj(dumps, with wall contacts) / (wall force / area) - 1| max per "
          f"timestep {errors}; without the wall dump, min {lost}; particle-contact part vs "
          f"stress/atom pair {pair_errors}")
    assert max(errors.values()) < 0.01
    assert min(lost.values()) > 0.1  # the wall term is of order d50 / L
    assert max(pair_errors.values()) < 0.01


def test_cli_and_wall_map(walled, tmp_path):
    snaps = read_snapshots(walled / "atoms_*.dump", walled / "contacts_*.dump",
                           walls=walled / "walls_*.dump", wall_columns="wgl:pos id force",
                           wall_map="0=x-,1=x+,2=y-,3=y+,4=z-,5=z+")
    auto = read_snapshots(walled / "atoms_*.dump", walled / "contacts_*.dump",
                          walls=walled / "walls_*.dump")
    np.testing.assert_array_equal(snaps[-1].contact_ids, auto[-1].contact_ids)
    assert snaps[-1].meta["wall_map"]["5"] == "z+"
    out = tmp_path / "pivs"
    rc = main(["pivs", "--from", "liggghts", "--atoms", str(walled / "atoms_*.dump"),
               "--contacts", str(walled / "contacts_*.dump"), "--wall-contacts",
               str(walled / "walls_*.dump"), "--out", str(out), "--no-plot"])
    assert rc == 0
    g = read_csv(out / "global.csv")
    p = np.trace(average_stress(auto[-1])) / 3
    assert g.p[-1] == pytest.approx(p, rel=1e-6)
    from granular_ms import providers

    field = providers.from_config({"name": "liggghts", "atoms": str(walled / "atoms_*.dump"),
                                   "contacts": str(walled / "contacts_*.dump"),
                                   "wall_contacts": str(walled / "walls_*.dump"),
                                   "wall_map": "0=x-,1=x+,2=y-,3=y+,4=z-,5=z+"})
    assert field is not None
