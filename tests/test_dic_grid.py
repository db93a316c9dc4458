"""The DIC grid across stages, the specimen, cropping, and the data-set directory."""

import json
import re

import numpy as np
import pytest

from granular_ms.dic.dataset import open_dataset, stage_files
from granular_ms.dic.errors import DicError
from granular_ms.dic.grid import RegularGrid, Specimen, crop, estimate_specimen
from granular_ms.dic.readers import read_field

H = 1e-3  # node spacing, m


def _grid_points(n=(4, 3, 5), h=H):
    k, j, i = np.meshgrid(*(np.arange(m) for m in n[::-1]), indexing="ij")
    return np.column_stack([i.ravel(), j.ravel(), k.ravel()]) * h


def write_csv(path, points, disp, valid=None):
    lines = ["x,y,z,ux,uy,uz" + (",valid" if valid is not None else "")]
    for r, (p, u) in enumerate(zip(points, disp)):
        extra = f",{int(valid[r])}" if valid is not None else ""
        lines.append(",".join(repr(float(v)) for v in (*p, *u)) + extra)
    path.write_text("\n".join(lines) + "\n")
    return path


def test_grid_from_shuffled_rows(tmp_path):
    pts = _grid_points()
    order = np.random.default_rng(1).permutation(len(pts))
    f = read_field(write_csv(tmp_path / "f.csv", pts[order], pts[order] * 0.01))
    grid, node = RegularGrid.from_field(f)
    assert grid.shape == (4, 3, 5)
    assert np.allclose(grid.nodes()[node], f.positions)
    assert grid.num_elements == 3 * 2 * 4


def test_other_grid_in_a_later_stage_names_file_and_line(tmp_path):
    pts = _grid_points()
    grid, _ = RegularGrid.from_field(read_field(write_csv(tmp_path / "a.csv", pts, 0 * pts)))
    moved = pts.copy()
    moved[6, 0] += 0.3 * H
    b = write_csv(tmp_path / "b.csv", moved, 0 * pts)
    with pytest.raises(DicError, match=re.escape(f"{b} line 8") + ".*not on the grid"):
        grid.locate(read_field(b))
    c = write_csv(tmp_path / "c.csv", pts[:-1], 0 * pts[:-1])  # one node fewer
    with pytest.raises(DicError, match=re.escape(str(c)) + ".*lacks 1 node"):
        grid.locate(read_field(c))
    d = write_csv(tmp_path / "d.csv", np.vstack([pts, pts[:1]]), np.zeros((len(pts) + 1, 3)))
    with pytest.raises(DicError, match=re.escape(f"{d} line {len(pts) + 2}") + ".*already given at line 2"):
        grid.locate(read_field(d))


def test_specimen_distance_and_frame():
    s = Specimen((1.0, 2.0), 0.5, 0.1, 2.1)
    p = np.array([[1.0, 2.0, 1.1], [1.4, 2.0, 1.1], [1.0, 2.0, 0.15], [2.0, 2.0, 1.0]])
    assert np.allclose(s.distance(p), [0.5, 0.1, 0.05, -0.5])
    assert np.allclose(s.to_local(p)[0], [0.0, 0.0, 1.0])
    assert Specimen.from_dict(s.as_dict()) == s


def test_cropping_report_counts():
    grid = RegularGrid(*(np.arange(n) * H for n in (12, 12, 14)))
    spec = Specimen((5.5 * H, 5.5 * H), 4.6 * H, 0.4 * H, 12.6 * H)
    nodes = grid.nodes()
    inside = spec.distance(nodes) > 0
    good = np.tile(inside, (3, 1))
    interior = np.flatnonzero(spec.distance(nodes) > 2 * H)
    good[1, interior[:3]] = False  # three bad nodes in stage 2
    est = estimate_specimen(grid, good.all(axis=0))
    assert est.estimated and abs(est.radius - spec.radius) < 0.5 * H
    assert est.centre == pytest.approx(spec.centre, abs=0.2 * H)
    c = crop(grid, good, spec, margin=H, stages=[1, 2, 3])
    r = c.report
    assert r["dropped_nodes"] == int((~inside).sum()) + 3
    assert r["dropped_nodes_inside_specimen"] == 3
    assert r["bad_nodes_by_stage"] == {"1": int((~inside).sum()), "2": int((~inside).sum()) + 3,
                                       "3": int((~inside).sum())}
    conn = grid.element_nodes()
    near = (spec.distance(nodes) < H)[conn].any(axis=1)
    assert r["elements_dropped_boundary"] == int(near.sum())
    assert r["elements_kept"] + r["elements_dropped_boundary"] + r["elements_dropped_bad_node"] == grid.num_elements
    assert 0 < r["elements_dropped_bad_node"] <= 3 * 8
    kept_nodes = np.unique(conn[c.element_kept])
    assert (spec.distance(nodes[kept_nodes]) >= H).all() and c.node_ok[kept_nodes].all()


# ------------------------------------------------------------------------------- data sets


def _dataset(root, stages=(1, 2, 3), kind="incremental"):
    root.mkdir()
    pts = _grid_points((3, 3, 3))
    for k in stages:
        write_csv(root / f"stage_{k:02d}.csv", pts, pts * 1e-3)
    (root / "load_curve.csv").write_text("stage,axial_strain,deviator_stress\n0,0,0\n")
    (root / "dic.json").write_text(json.dumps({"displacements": kind}))
    return root


def test_dataset_files_in_stage_order(tmp_path):
    ds = open_dataset(_dataset(tmp_path / "d", stages=(1, 2, 3, 10, 4, 5, 6, 7, 8, 9)))
    assert [p.name for p in ds.files][:3] == ["stage_01.csv", "stage_02.csv", "stage_03.csv"]
    assert ds.num_stages == 10 and ds.kind == "incremental"
    assert open_dataset(tmp_path / "d", displacements="total").kind == "total"


def test_missing_stage_names_the_directory_and_the_file(tmp_path):
    root = _dataset(tmp_path / "d", stages=(1, 2, 4))
    with pytest.raises(DicError,
                       match=re.escape(str(root)) + ".*stage 3 is missing.*stage_3.tsv.*stage_02.csv.*stage_04.csv"):
        stage_files(root)


@pytest.mark.parametrize("change, fragment", [
    (lambda r: (r / "stage_00.csv").write_text("x"), "stage 0 is the reference"),
    (lambda r: (r / "dic.json").write_text('{"displacement": "total"}'), "unknown key(s) ['displacement']"),
    (lambda r: (r / "dic.json").write_text('{"displacements": "cumulative"}'), "must be one of"),
    (lambda r: (r / "dic.json").write_text("{}"), "incremental or total"),
    (lambda r: (r / "dic.json").write_text('{"displacements": \n "total",}'), "line 2"),
    (lambda r: (r / "load_curve.csv").unlink(), "no load curve"),
    (lambda r: (r / "stage_2.csv").write_text("x"), "stage 2 is given twice"),
])
def test_bad_dataset_directories(tmp_path, change, fragment):
    root = _dataset(tmp_path / "d")
    change(root)
    with pytest.raises(DicError, match=re.escape(fragment)):
        open_dataset(root)
