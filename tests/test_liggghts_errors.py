"""Malformed LIGGGHTS dumps fail with an error that names the file and line, and nothing is written.

The dumps are real LIGGGHTS output (tests/liggghts_case.py), then damaged: cut in the middle,
a column removed, a timestep missing from one dump, an unknown id, an atom missing.
"""

from __future__ import annotations

import gzip
import re
import shutil

import pytest
from liggghts_case import TIMESTEPS, run

from granular_ms.cli import main
from granular_ms.liggghts import (
    CountMismatchError, DumpFormatError, MissingColumnError, TimestepMismatchError,
    TruncatedDumpError, UnknownIdError, parse_columns, read_snapshots)


@pytest.fixture(scope="module")
def dumps(tmp_path_factory):
    return run(tmp_path_factory.mktemp("liggghts_errors"), procs=1)


@pytest.fixture
def copy(dumps, tmp_path):
    work = tmp_path / "dumps"
    work.mkdir()
    for p in list(dumps.glob("atoms_*.dump")) + list(dumps.glob("contacts_*.dump")):
        shutil.copy(p, work / p.name)
    return work


def read(work):
    return read_snapshots(work / "atoms_*.dump", work / "contacts_*.dump")


def cli(work, out, capsys):
    capsys.readouterr()
    rc = main(["pivs", "--from", "liggghts", "--atoms", str(work / "atoms_*.dump"),
               "--contacts", str(work / "contacts_*.dump"), "--out", str(out), "--no-plot"])
    return rc, capsys.readouterr().err


def test_cut_in_the_middle_of_a_row(copy, tmp_path, capsys):
    path = copy / f"contacts_{TIMESTEPS[3]}.dump"
    text = path.read_text()
    lines = text.splitlines(keepends=True)
    cut = "".join(lines[:200]) + lines[200][: len(lines[200]) // 2]
    path.write_text(cut)
    with pytest.raises(TruncatedDumpError) as err:
        read(copy)
    msg = str(err.value)
    assert str(path) in msg and "line 201" in msg and re.search(r"expected \d+ values", msg)
    out = tmp_path / "out"
    rc, text = cli(copy, out, capsys)
    assert rc == 2 and str(path) in text and "line 201" in text
    assert not out.exists()  # no partial output


def test_cut_between_rows_and_inside_a_header(copy):
    path = copy / f"atoms_{TIMESTEPS[2]}.dump"
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:100]))
    with pytest.raises(TruncatedDumpError, match=rf"expected 343 rows of timestep {TIMESTEPS[2]}.*"
                                                 rf"found 91 rows, then the end of the file in "
                                                 rf"{re.escape(str(path))} line 101"):
        read(copy)
    path.write_text("".join(lines[:6]))
    with pytest.raises(TruncatedDumpError, match=rf"{re.escape(str(path))} line 7"):
        read(copy)


def test_truncated_gzip(dumps, tmp_path):
    src = (dumps / "all_atoms.dump").read_bytes()
    gz = gzip.compress(src)
    path = tmp_path / "all_atoms.dump.gz"
    path.write_bytes(gz[: len(gz) // 2])
    with pytest.raises(TruncatedDumpError, match=rf"gzip.*{re.escape(str(path))} line \d+"):
        read_snapshots(path, dumps / "contacts_*.dump")


def test_a_column_removed(copy, tmp_path, capsys):
    path = copy / f"atoms_{TIMESTEPS[1]}.dump"
    lines = path.read_text().splitlines()
    k = lines[8].split()[2:].index("radius")
    out_lines = lines[:8] + [" ".join(t for j, t in enumerate(lines[8].split()) if j != k + 2)]
    out_lines += [" ".join(t for j, t in enumerate(row.split()) if j != k) for row in lines[9:]]
    path.write_text("\n".join(out_lines) + "\n")
    with pytest.raises(MissingColumnError, match=rf"expected a 'radius' \(or 'diameter'\) column, "
                                                 rf"found columns id type x y z xu .* in "
                                                 rf"{re.escape(str(path))} line 9"):
        read(copy)
    out = tmp_path / "out"
    rc, text = cli(copy, out, capsys)
    assert rc == 2 and f"{path} line 9" in text and not out.exists()


def test_a_value_column_missing_in_the_rows_only(copy):
    path = copy / f"contacts_{TIMESTEPS[1]}.dump"
    lines = path.read_text().splitlines()
    lines[20] = " ".join(lines[20].split()[:-1])
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DumpFormatError, match=rf"expected 9 values .* found 8 in "
                                              rf"{re.escape(str(path))} line 21"):
        read(copy)


def test_timestep_only_in_the_atom_dumps(copy, tmp_path, capsys):
    (copy / f"contacts_{TIMESTEPS[4]}.dump").unlink()
    atoms = copy / f"atoms_{TIMESTEPS[4]}.dump"
    with pytest.raises(TimestepMismatchError, match=rf"expected timestep {TIMESTEPS[4]} .* in the "
                                                    rf"contact dumps, found none .* in "
                                                    rf"{re.escape(str(atoms))} line 1"):
        read(copy)
    out = tmp_path / "out"
    rc, text = cli(copy, out, capsys)
    assert rc == 2 and str(atoms) in text and not out.exists()


def test_timestep_only_in_the_contact_dumps(copy):
    (copy / f"atoms_{TIMESTEPS[-1]}.dump").unlink()
    with pytest.raises(TimestepMismatchError, match=rf"contacts_{TIMESTEPS[-1]}\.dump line 1"):
        read(copy)


def test_unknown_id(copy):
    path = copy / f"contacts_{TIMESTEPS[2]}.dump"
    lines = path.read_text().splitlines()
    parts = lines[30].split()
    parts[1] = "99999"
    lines[30] = " ".join(parts)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(UnknownIdError, match=rf"found id 99999 in a contact in "
                                             rf"{re.escape(str(path))} line 31"):
        read(copy)


def test_inconsistent_atom_counts(copy):
    path = copy / f"atoms_{TIMESTEPS[5]}.dump"
    lines = path.read_text().splitlines()
    lines[3] = "342"
    del lines[50]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(CountMismatchError, match=rf"expected 343 atoms at every timestep .* found "
                                                 rf"342 at timestep {TIMESTEPS[5]} .* in "
                                                 rf"{re.escape(str(path))} line 1"):
        read(copy)
    lines[3] = "343"  # header says 343 but a row is missing: truncated
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(TruncatedDumpError, match=re.escape(str(path))):
        read(copy)


def test_duplicate_id_across_files(copy, dumps):
    shutil.copy(dumps / f"atoms_{TIMESTEPS[0]}.dump", copy / "atoms_copy.dump")
    with pytest.raises(CountMismatchError, match=r"expected particle id \d+ once at timestep"):
        read(copy)


def test_no_files_and_wrong_kind(copy):
    with pytest.raises(DumpFormatError, match="expected atom dump files matching"):
        read_snapshots(copy / "nothing_*.dump", copy / "contacts_*.dump")
    with pytest.raises(DumpFormatError, match=r"expected ITEM: NUMBER OF ATOMS .* found a local "
                                              r"dump in .*contacts_\d+\.dump line 3"):
        read_snapshots(copy / "contacts_*.dump", copy / "contacts_*.dump")


def test_column_maps():
    assert parse_columns(None) is None
    m = parse_columns("pgl:id, force contactPoint")
    assert m.compute == "pgl" and m.compute_columns()["cpx"] == 7
    m = parse_columns("pos vel id force torque history contactArea")
    assert m.compute_columns()["id1"] == 13 and m.compute_columns()["area"] == 25
    m = parse_columns("id force history=4 delta contactPoint")
    assert m.compute_columns()["delta"] == 11 and m.compute_columns()["cpz"] == 14
    assert dict(parse_columns("id1=1,id2=2,fx=4,fy=5,fz=c_x[6]").fields)["fz"] == "c_x[6]"
    with pytest.raises(DumpFormatError, match="expected keywords of compute pair/gran/local"):
        parse_columns("id force contact_point")
    with pytest.raises(MissingColumnError, match="found no fz"):
        parse_columns("id1=1,id2=2,fx=4,fy=5")
