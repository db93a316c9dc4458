"""Unit cells: octants, grids, labels; membership fixed at the reference stage."""

import numpy as np
import pytest

from granular_ms.micro.averaging import Averager
from granular_ms.micro.cells import (
    CellError,
    cells_from_spec,
    grid_cells,
    label_cells,
    octants,
    read_labels,
)

from synthetic_snapshots import cubic_lattice, random_packing


def test_octants_of_a_lattice_hold_equal_counts_and_named_by_side():
    snap = cubic_lattice((4, 4, 6), 1e-3)
    cells = octants(snap)
    assert len(cells) == 8 and cells.kind == "octants"
    assert cells.counts.tolist() == [12] * 8
    assert cells.names[0] == "x-y-z-" and cells.names[7] == "x+y+z+"
    assert cells.names[1] == "x+y-z-"  # x runs fastest, as in the continuum's grid
    np.testing.assert_allclose(cells.fractions.sum(), 1.0)
    assert "cell 5 (x+y-z+)" in cells.describe(5)


def test_grid_cells_contain_their_members():
    snap = random_packing(300, seed=3)
    cells = grid_cells(snap, 3, 2, 2)
    assert len(cells) == 12 and cells.counts.sum() == 300
    for k in range(12):
        b = cells.bounds[k]
        x = snap.positions[snap.rows_of(cells.members(k))]
        assert np.all((x >= b[0::2]) & (x <= b[1::2]))
    assert cells.names[cells.labels[0]].startswith("grid ")


def test_labels_from_mapping_and_from_file(tmp_path):
    snap = cubic_lattice((4, 4, 4), 1e-3)
    band = {int(i): ("band" if z < 4e-3 else "outside")
            for i, z in zip(snap.ids, snap.positions[:, 2])}
    cells = label_cells(snap, band)
    assert cells.names == ("band", "outside") and cells.counts.tolist() == [32, 32]
    np.testing.assert_allclose(cells.fractions, [0.5, 0.5])
    path = tmp_path / "labels.csv"
    path.write_text("id,label\n# comment\n" + "\n".join(f"{i},{v}" for i, v in band.items()))
    assert read_labels(path) == {i: v for i, v in band.items()}
    assert cells_from_spec(f"labels:{path}", snap).counts.tolist() == [32, 32]


def test_numeric_labels_sort_numerically_and_unlabelled_particles_are_left_out():
    snap = cubic_lattice((4, 4, 4), 1e-3)
    labels = {int(i): str(10 if k % 2 else 2) for k, i in enumerate(snap.ids[:40])}
    cells = label_cells(snap, labels)
    assert cells.names == ("2", "10") and cells.counts.sum() == 40


def test_bad_labels_name_the_id_or_line(tmp_path):
    snap = cubic_lattice((3, 3, 3), 1e-3)
    with pytest.raises(CellError, match="particle id 999 is not in the reference snapshot"):
        label_cells(snap, {1: "a", 999: "b"})
    path = tmp_path / "l.txt"
    path.write_text("1 a\n2 b\nthree c\n")
    with pytest.raises(CellError, match=rf"labels file {path} line 3: particle id 'three'"):
        read_labels(path)
    path.write_text("1 a\n1 b\n")
    with pytest.raises(CellError, match="line 2: particle id 1 labelled twice"):
        read_labels(path)


def test_empty_cell_is_an_error_naming_the_cell():
    snap = cubic_lattice((4, 4, 1), 1e-3)  # one layer on the mid-plane: z- octants are empty
    with pytest.raises(CellError, match=r"cell 0 \(x-y-z-\) .* is empty"):
        octants(snap)


def test_too_small_or_flat_cells_are_errors_naming_the_cell():
    snap = cubic_lattice((4, 4, 4), 1e-3)
    few = {int(i): ("few" if k < 3 else "rest") for k, i in enumerate(snap.ids)}
    with pytest.raises(CellError, match=r"cell 0 \(few\) has 3 particles: a convex hull needs "
                                        "at least 4 non-coplanar"):
        Averager(snap, label_cells(snap, few))
    flat = cubic_lattice((4, 4, 2), 1e-3)  # each z-half is one flat layer
    with pytest.raises(CellError, match=r"cell 0 \(x-y-z-\) .* coplanar"):
        Averager(flat, octants(flat))


def test_bad_specs():
    snap = cubic_lattice((2, 2, 2), 1e-3)
    for spec in ("grid:2,2", "grid:a,b,c", "hexes", "octants:3", "labels:"):
        with pytest.raises(CellError, match=f"cells spec '{spec}'"):
            cells_from_spec(spec, snap)
    with pytest.raises(CellError, match="three positive integers"):
        grid_cells(snap, 2, 0, 1)


def test_membership_is_fixed_at_the_reference_stage():
    ref = cubic_lattice((4, 4, 4), 1e-3)
    cells = octants(ref)
    later = cubic_lattice((4, 4, 4), 1e-3, stretch=(0.0, 0.0, 0.0), stage=1)
    later.positions[:, 0] += 3e-3  # everything drifts into the x+ half
    later.displacements[:, 0] += 3e-3
    avg = Averager(ref, cells)
    eps = avg.strain(later)  # rigid translation: zero strain in every original cell
    np.testing.assert_allclose(eps.cells, 0.0, atol=1e-15)
    assert cells.counts.tolist() == [8] * 8
