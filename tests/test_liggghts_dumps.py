"""Real LIGGGHTS output, serial and on 2 processes: the stress of the dumps is LIGGGHTS' stress.

The case (tests/liggghts_case.py) runs Debian's ``liggghts`` on 343 spheres in a periodic cell;
the stress averaged from the atom and contact dumps (Love–Weber over the pair/gran/local
contacts) must match LIGGGHTS' own ``compute stress/atom pair`` summed over the atoms, / V.
"""

from __future__ import annotations

import gzip
import shutil

import numpy as np
import pytest
from liggghts_case import TIMESTEPS, reference_stress, run

from granular_ms.cli import main
from granular_ms.liggghts import read_contacts, read_snapshots
from granular_ms.micro.cells import octants
from granular_ms.micro.stress import average_stress, cell_stresses
from granular_ms.pivs import CSV_COLUMNS, read_csv


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    return run(tmp_path_factory.mktemp("liggghts_serial"), procs=1)


@pytest.fixture(scope="module")
def parallel(tmp_path_factory):
    return run(tmp_path_factory.mktemp("liggghts_mpi2"), procs=2)


def relative_errors(snaps, work):
    ref = reference_stress(work)
    errors = {}
    for s in snaps:
        sig = average_stress(s)
        errors[s.timestep] = float(np.linalg.norm(sig - ref[s.timestep]) / np.linalg.norm(ref[s.timestep]))
    return errors


def test_serial_dump_stress_matches_liggghts(serial):
    snaps = read_snapshots(serial / "atoms_*.dump", serial / "contacts_*.dump")
    assert [s.timestep for s in snaps] == TIMESTEPS
    assert [s.stage for s in snaps] == list(range(len(TIMESTEPS)))
    assert all(s.num_particles == 343 and s.num_contacts > 1000 for s in snaps)
    assert np.all(snaps[0].periodic)
    p = [np.trace(average_stress(s)) / 3 for s in snaps]
    assert max(p) < -5e5  # a dense, loaded packing, about -1 MPa
    errors = relative_errors(snaps, serial)
    print(f"serial: dump stress vs LIGGGHTS stress/atom, relative error per timestep {errors}")
    assert max(errors.values()) < 0.01


def test_two_process_dumps_match_liggghts_and_the_serial_run(serial, parallel):
    # LIGGGHTS writes the header of a per-processor dump local on processor 0 only
    assert (parallel / f"contacts_0_{TIMESTEPS[0]}.dump").read_text().startswith("ITEM: TIMESTEP")
    assert not (parallel / f"contacts_1_{TIMESTEPS[0]}.dump").read_text().startswith("ITEM:")
    snaps = read_snapshots(parallel / "atoms_%_*.dump", parallel / "contacts_%_*.dump")
    assert [s.timestep for s in snaps] == TIMESTEPS
    errors = relative_errors(snaps, parallel)
    print(f"2 processes: dump stress vs LIGGGHTS stress/atom, relative error per timestep {errors}")
    assert max(errors.values()) < 0.01
    ser = read_snapshots(serial / "atoms_*.dump", serial / "contacts_*.dump")
    for a, b in zip(ser, snaps):
        assert a.num_contacts == b.num_contacts
        np.testing.assert_array_equal(a.ids, b.ids)
        # the same physics up to round-off growing over the run
        np.testing.assert_allclose(b.positions, a.positions, atol=1e-6 * 9e-3)
        np.testing.assert_allclose(average_stress(b), average_stress(a), rtol=0,
                                   atol=1e-3 * np.abs(average_stress(a)).max())


def test_one_file_gzip_scaled_coordinates_and_a_column_subset(serial, tmp_path):
    for name in ("all_atoms.dump", "sub_contacts.dump"):
        with open(serial / name, "rb") as src, gzip.open(tmp_path / (name + ".gz"), "wb") as dst:
            shutil.copyfileobj(src, dst)
    columns = "id1=c_pgl[1],id2=c_pgl[2],fx=c_pgl[4],fy=c_pgl[5],fz=c_pgl[6]"
    snaps = read_snapshots(tmp_path / "all_atoms.dump.gz", tmp_path / "sub_contacts.dump.gz",
                           columns)
    ref = read_snapshots(serial / "atoms_*.dump", serial / "contacts_*.dump")
    assert [s.timestep for s in snaps] == TIMESTEPS
    for a, b in zip(ref, snaps):
        np.testing.assert_array_equal(a.ids, b.ids)
        # scaled coordinates carry 6 digits of the box fraction
        np.testing.assert_allclose(b.positions, a.positions, atol=2e-6 * a.lengths.max())
        np.testing.assert_allclose(b.displacements, a.displacements, atol=4e-6 * a.lengths.max())
        np.testing.assert_allclose(average_stress(b), average_stress(a), rtol=0,
                                   atol=1e-4 * np.abs(average_stress(a)).max())
        # contact points from the radii instead of the dumped ones: cell stresses barely move
        cells = octants(ref[0])
        ca, cb = cell_stresses(a, cells), cell_stresses(b, cells)
        assert np.abs(cb - ca).max() < 0.02 * np.abs(ca).max()
    # keyword form of the same map: the subset is found by column names
    c = read_contacts(tmp_path / "sub_contacts.dump.gz", "pgl:id force contactPoint")
    assert sorted(c) == TIMESTEPS and c[TIMESTEPS[0]].points is None


def test_displacements_follow_the_deformation(serial):
    snaps = read_snapshots(serial / "atoms_*.dump", serial / "contacts_*.dump")
    first, last = snaps[0], snaps[-1]
    # fix deform remaps x affinely: the mean displacement gradient is near the box stretch
    # (non-affine motion of the grains adds to it)
    x0 = first.positions - first.box[0::2]
    stretch = last.lengths / first.lengths - 1
    for a in range(3):
        slope = np.polyfit(x0[:, a], last.displacements[:, a], 1)[0]
        assert slope == pytest.approx(stretch[a], abs=0.2 * abs(stretch).max())
    # no particle jumps by a box length: the periodic unwrapping holds
    assert np.abs(last.displacements).max() < 0.1 * first.lengths.min()


def test_cli_pivs_from_liggghts(parallel, tmp_path, capsys):
    out = tmp_path / "pivs"
    rc = main(["pivs", "--from", "liggghts", "--atoms", str(parallel / "atoms_%_*.dump"),
               "--contacts", str(parallel / "contacts_%_*.dump"), "--columns",
               "id force contactPoint", "--out", str(out), "--no-plot"])
    assert rc == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(["pivs.npz", "global.csv"] + [f"cell_{k}.csv" for k in range(8)])
    rows = (out / "global.csv").read_text().splitlines()
    header = next(r for r in rows if not r.startswith("#")).split(",")
    assert tuple(header) == CSV_COLUMNS + ("timestep",)
    g = read_csv(out / "global.csv")
    assert g.stage.tolist() == list(range(len(TIMESTEPS)))
    assert g.meta["extra_columns"]["timestep"] == [float(t) for t in TIMESTEPS]
    assert np.all(g.p < 0) and np.all(np.isfinite(g.mu))
    # global μ from the dumps equals −q/p of LIGGGHTS' own stress
    ref = reference_stress(parallel)
    from granular_ms import tensors

    for k, ts in enumerate(TIMESTEPS):
        p, q = tensors.stress_invariants(ref[ts])
        assert g.mu[k] == pytest.approx(-q / p, rel=0.02)
