"""DIC readers: spam (current, pixel-search and older headers), TomoWarp2, plain CSV, load
curves; every bad file fails with an error naming the file and the line."""

import re

import numpy as np
import pytest

from granular_ms.dic.errors import DicError
from granular_ms.dic.readers import detect_format, read_field
from granular_ms.dic.readers import loadcurve

VS = 20e-6  # m per voxel
LDIC = ("NodeNumber Zpos Ypos Xpos Fzz Fzy Fzx Zdisp Fyz Fyy Fyx Ydisp Fxz Fxy Fxx Xdisp "
        "pixelSearchCC returnStatus error deltaPhiNorm iterations").split()
OLD = ("NodeNumber Zpos Ypos Xpos F11 F12 F13 Zdisp F21 F22 F23 Ydisp F31 F32 F33 Xdisp "
       "SubPixError SubPixIterations SubPixReturnStat SubPixDeltaFnorm").split()
OLD_F14 = ("NodeNumber Zpos Ypos Xpos F11 F12 F13 F14 F21 F22 F23 F24 F31 F32 F33 F34 "
           "SubPixDeltaFnorm SubPixReturnStat").split()
PIXEL = "NodeNumber Zpos Ypos Xpos Zdisp Ydisp Xdisp pixelSearchCC returnStatus".split()
TOMOWARP = "NodeNumber Zpos Ypos Xpos Zdisp Ydisp Xdisp Zrot Yrot Xrot CC Error".split()


def _nodes():
    """8 nodes of a 2x2x2 grid in spam order (Z slowest), voxels."""
    z, y, x = np.meshgrid([10.0, 30.0], [10.0, 30.0], [10.0, 30.0], indexing="ij")
    return np.column_stack([z.ravel(), y.ravel(), x.ravel()])


def _row(names, node, zyx, disp, status):
    values = {"NodeNumber": node, "Zpos": zyx[0], "Ypos": zyx[1], "Xpos": zyx[2],
              "Zdisp": disp[0], "Ydisp": disp[1], "Xdisp": disp[2],
              "F14": disp[0], "F24": disp[1], "F34": disp[2],
              "returnStatus": status, "SubPixReturnStat": status, "Error": 0 if status >= 2 else 3,
              "pixelSearchCC": 0.95, "CC": 0.95}
    for n in names:
        if n in ("Fzz", "Fyy", "Fxx", "F11", "F22", "F33"):
            values[n] = 1.0
    return [values.get(n, 0.0) for n in names]


def write(path, names, *, status=None, disp=None, sep="\t", prefix="", extra_rows=()):
    zyx = _nodes()
    status = [2.0] * 8 if status is None else status
    disp = zyx * 1e-3 + np.array([0.5, 0.25, 0.125]) if disp is None else disp
    lines = [prefix + sep.join(names)]
    for i in range(8):
        lines.append(sep.join(f"{v:.7f}" if isinstance(v, float) else str(v)
                              for v in _row(names, i, zyx[i], disp[i], status[i])))
    lines += list(extra_rows)
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("names, fmt, variant", [
    (LDIC, "spam", "spam-ldic"), (OLD, "spam", "spam-old"), (OLD_F14, "spam", "spam-old"),
    (PIXEL, "spam", "spam-pixelSearch"), (TOMOWARP, "tomowarp2", "tomowarp2")])
def test_voxel_formats_zyx_to_xyz_in_metres(tmp_path, names, fmt, variant):
    # every node good: spam-pixelSearch marks searched nodes with 1, the others converged with 2
    path = write(tmp_path / "f.tsv", names, status=[1.0 if names is PIXEL else 2.0] * 8)
    assert detect_format(path) == fmt
    f = read_field(path, voxel_size=VS)
    assert f.format == variant
    zyx = _nodes()
    assert np.allclose(f.positions, zyx[:, ::-1] * VS)
    disp = zyx * 1e-3 + np.array([0.5, 0.25, 0.125])  # (z, y, x) voxels
    assert np.allclose(f.displacements, disp[:, ::-1] * VS, rtol=1e-6)
    assert f.displacements[0, 2] == pytest.approx((0.5 + 0.01) * VS)  # Zdisp became uz
    assert f.good.all()
    assert f.lines.tolist() == list(range(2, 10))


def test_numpy_savetxt_hash_prefixed_header(tmp_path):
    f = read_field(write(tmp_path / "f.tsv", LDIC, prefix="# "), voxel_size=VS)
    assert f.format == "spam-ldic" and f.num_nodes == 8


def test_return_status_filter_and_nan_at_bad_nodes(tmp_path):
    zyx = _nodes()
    disp = zyx * 0.0
    disp[3] = np.nan  # spam leaves no displacement where the correlation diverged
    path = write(tmp_path / "f.tsv", LDIC, status=[2, 2, 1, -1, 2, -5, 2, 2], disp=disp)
    f = read_field(path, voxel_size=VS)
    assert f.good.tolist() == [True, True, False, False, True, False, True, True]
    assert read_field(path, voxel_size=VS, min_status=1).good.sum() == 6
    # pixel-search results: searched nodes carry returnStatus 1
    p = write(tmp_path / "p.tsv", PIXEL, status=[1, 1, 1, -5, 1, 1, 1, 1])
    assert read_field(p, voxel_size=VS).good.sum() == 7
    assert read_field(p, voxel_size=VS, min_cc=0.99).good.sum() == 0


def test_tomowarp_error_code_and_cc(tmp_path):
    f = read_field(write(tmp_path / "t.tsv", TOMOWARP, status=[2, 0, 2, 2, 2, 2, 2, 2]), voxel_size=VS)
    assert f.good.tolist() == [True, False] + [True] * 6


def test_plain_csv_in_metres(tmp_path):
    path = tmp_path / "f.csv"
    path.write_text("# displacements of a test\nx,y,z,ux,uy,uz,valid\n"
                    "0,0,0,1e-6,0,0,1\n1e-3,0,0,2e-6,0,0,0\n")
    assert detect_format(path) == "csv"
    f = read_field(path)
    assert f.positions[1, 0] == 1e-3 and f.displacements[1, 0] == 2e-6
    assert f.good.tolist() == [True, False]
    assert f.lines.tolist() == [3, 4]


def _error(match_file, line, *fragments):
    pattern = re.escape(f"{match_file} line {line}") if line else re.escape(str(match_file))
    return pattern + ".*" + ".*".join(re.escape(f) for f in fragments)


def test_nan_displacement_at_a_good_node_names_file_and_line(tmp_path):
    disp = _nodes() * 0.0
    disp[4, 1] = np.nan
    path = write(tmp_path / "nan.tsv", LDIC, disp=disp)
    with pytest.raises(DicError, match=_error(path, 6, "NaN")):
        read_field(path, voxel_size=VS)
    csv = tmp_path / "nan.csv"
    csv.write_text("x,y,z,ux,uy,uz\n0,0,0,0,0,0\n1,0,0,nan,0,0\n")
    with pytest.raises(DicError, match=_error(csv, 3, "NaN")):
        read_field(csv)


def test_unknown_header_names_file_and_line(tmp_path):
    path = tmp_path / "what.tsv"
    path.write_text("\nA\tB\tC\n1\t2\t3\n")
    with pytest.raises(DicError, match=_error(path, 2, "unknown header", "spam", "TomoWarp2")):
        read_field(path, voxel_size=VS)


def test_unknown_column_in_a_known_format(tmp_path):
    path = write(tmp_path / "extra.tsv", LDIC + ["Zfoo"])
    with pytest.raises(DicError, match=_error(path, 1, "unknown column", "'Zfoo'")):
        read_field(path, voxel_size=VS)
    assert read_field(path, voxel_size=VS, strict=False).num_nodes == 8


@pytest.mark.parametrize("case, line, fragments", [
    ("short row", 5, ("expected 21 fields", "found 20")),
    ("not a number", 5, ("'Ydisp'", "'abc'")),
    ("duplicate node", 10, ("NodeNumber 0", "line 2")),
])
def test_malformed_rows(tmp_path, case, line, fragments):
    path = write(tmp_path / "bad.tsv", LDIC)
    rows = path.read_text().splitlines()
    if case == "short row":
        rows[4] = rows[4].rsplit("\t", 1)[0]
    elif case == "not a number":
        fields = rows[4].split("\t")
        fields[LDIC.index("Ydisp")] = "abc"
        rows[4] = "\t".join(fields)
    else:
        rows.append(rows[1])
    path.write_text("\n".join(rows) + "\n")
    with pytest.raises(DicError, match=_error(path, line, *fragments)):
        read_field(path, voxel_size=VS)


def test_voxel_size_is_required_and_checked(tmp_path):
    path = write(tmp_path / "f.tsv", LDIC)
    with pytest.raises(DicError, match="voxel size"):
        read_field(path)
    with pytest.raises(DicError, match="implausibly large"):
        read_field(path, voxel_size=20.0)  # voxels given as micrometres by mistake


def test_discrete_label_results_are_refused(tmp_path):
    path = write(tmp_path / "ddic.tsv", ["Label"] + LDIC[1:])
    with pytest.raises(DicError, match=_error(path, 1, "Label", "not a regular grid")):
        read_field(path, format="spam", voxel_size=VS)


# ------------------------------------------------------------------------------- load curve


def test_load_curve_units_and_intermediate_records(tmp_path):
    path = tmp_path / "load_curve.csv"
    path.write_text("# test 1\nstage,axial_strain_percent,deviator_stress_kPa,mean_stress_kPa\n"
                    "0,0,0,-100\n,-0.1,50,-116.7\n1,-0.2,100,-133.3\n")
    c = loadcurve.read(path)
    assert c.stage.tolist() == [0, -1, 1]
    assert c.axial_strain[2] == pytest.approx(-0.002)
    assert c.q[2] == pytest.approx(1e5) and c.p[2] == pytest.approx(-133.3e3)
    assert c.row_of(1) == 2 and c.lines.tolist() == [3, 4, 5]
    assert np.isnan(c.eps_v).all()


@pytest.mark.parametrize("body, line, fragment", [
    ("stage,axial_strain,deviator_stress\n0,0,0\n1,-0.1,x\n", 3, "'deviator_stress' is not a number"),
    ("stage,axial_strain,deviator_stress\n0,0,0\n1,-0.1\n", 3, "expected 3 fields"),
    ("stage,axial_strain,deviator_stress\n1,0,0\n0,-0.1,1\n", 3, "stages must increase"),
    ("stage,axial_strain,deviator_stress\n0,0,-5\n", 2, "must be >= 0"),
    ("stage,axial_strain,deviator_stress,temperature\n0,0,0\n", 1, "'temperature'"),
    ("stage,axial_strain\n0,0\n", 1, "deviator_stress"),
    ("stage,axial_strain,deviator_stress\n0.5,0,0\n", 2, "integer"),
])
def test_bad_load_curves(tmp_path, body, line, fragment):
    path = tmp_path / "load_curve.csv"
    path.write_text(body)
    with pytest.raises(DicError, match=_error(path, line, fragment)):
        loadcurve.read(path)
