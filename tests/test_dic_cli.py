"""``granular-ms dic synthesize`` → ``granular-ms dic analyse``: files, columns, values, errors."""

import json
import re

import numpy as np
import pytest

from granular_ms import cli
from granular_ms.dic.output import read_csv_columns

COLUMNS = ["x", "y", "z", "eps_v", "eps_s", "beta", "in_band"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli") / "data"
    assert cli.main(["dic", "synthesize", str(root), "--seed", "2"]) == 0
    return root


def test_synthesize_then_analyse(dataset, tmp_path, capsys):
    truth = json.loads((dataset / "truth.json").read_text())
    out = tmp_path / "out"
    assert cli.main(["dic", "analyse", str(dataset), "--out", str(out), "--no-xdmf"]) == 0
    assert "wrote" in capsys.readouterr().out
    n = len(truth["files"])
    for k in range(1, n + 1):
        path = out / f"elements_stage_{k}.csv"
        assert path.read_text().splitlines()[0].split(",")[:7] == COLUMNS
    cols = read_csv_columns(out / f"elements_stage_{n}.csv")
    assert set(np.unique(cols["in_band"])) == {0.0, 1.0}
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = cols["eps_v"] / cols["eps_s"]
    ok = np.isfinite(cols["beta"])
    assert np.allclose(cols["beta"][ok], ratio[ok])
    band = read_csv_columns(out / "band_beta.csv")
    header = (out / "band_beta.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["stage", "eps_s_global", "beta_band", "beta_outside"]
    assert band["stage"].tolist() == list(range(n + 1))
    assert np.all(np.diff(band["eps_s_global"]) > 0)
    beta = np.array([s["beta"] for s in truth["stages"]])
    assert np.abs(band["beta_band"] - beta).max() <= 0.02
    cal = json.loads((out / "calibration.json").read_text())
    for key in ("mu_cv", "shear_modulus", "poisson", "dropped_nodes", "band_elements"):
        assert key in cal
    assert cal["mu_cv_elastic_end"] == pytest.approx(truth["mu_cv"], rel=1e-3)
    assert cal["mu_cv"] == pytest.approx(truth["mu_cv"], abs=0.005)
    # measured on the elastic stages with the (noisy) DIC strain
    assert cal["shear_modulus"] == pytest.approx(truth["shear_modulus"], rel=3e-3)
    assert cal["poisson"] == pytest.approx(0.3, abs=3e-3)
    assert "stage 2 is the last elastic stage" in cal["elastic_stages"]["reason"]
    assert cal["dropped_nodes"] == truth["nodes"]["outside"] + truth["nodes"]["bad_inside"]
    assert cal["band_elements"] == int(cols["in_band"].sum())
    assert (out / "dic.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (out / "strain_fields.xdmf").exists()


def _copy(dataset, dst):
    dst.mkdir()
    for p in dataset.iterdir():
        if p.name != "truth.json":
            (dst / p.name).write_bytes(p.read_bytes())
    return dst


def _edit(path, line, column, value):
    rows = path.read_text().splitlines()
    names = rows[0].split("\t")
    fields = rows[line - 1].split("\t")
    fields[names.index(column)] = value
    rows[line - 1] = "\t".join(fields)
    path.write_text("\n".join(rows) + "\n")


def _good_line(path):
    rows = path.read_text().splitlines()
    status = rows[0].split("\t").index("returnStatus")
    return next(i for i, r in enumerate(rows[1:], start=2) if float(r.split("\t")[status]) == 2.0)


@pytest.mark.parametrize("case", ["nan", "header", "grid", "missing"])
def test_bad_data_sets_fail_naming_file_and_line(dataset, tmp_path, capsys, case):
    data = _copy(dataset, tmp_path / "data")
    f3 = data / "stage_03.tsv"
    line = _good_line(f3)
    if case == "nan":
        _edit(f3, line, "Ydisp", "nan")
        expected = re.escape(f"{f3} line {line}") + ".*NaN"
    elif case == "header":
        rows = f3.read_text().splitlines()
        rows[0] = rows[0].replace("Zdisp", "Zdisplacement")
        f3.write_text("\n".join(rows) + "\n")
        expected = re.escape(f"{f3} line 1") + ".*'Zdisplacement'"
    elif case == "grid":
        _edit(f3, line, "Xpos", "1234.5")
        expected = re.escape(f"{f3} line {line}") + ".*not on the grid"
    else:
        f3.unlink()
        expected = re.escape(str(data)) + ".*stage 3 is missing"
    out = tmp_path / "out"
    assert cli.main(["dic", "analyse", str(data), "--out", str(out), "--no-xdmf"]) == 2
    err = capsys.readouterr().err
    assert re.search(expected, err), err
    assert not out.exists()  # nothing half-written


def test_options_override_dic_json(dataset, tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["dic", "analyse", str(dataset), "--out", str(out), "--no-xdmf",
                     "--voxel-size", "20"]) == 2
    assert "implausibly large" in capsys.readouterr().err
    assert cli.main(["dic", "analyse", str(dataset), "--out", str(out), "--no-xdmf", "--no-plot",
                     "--mu-cv", "1.5", "--threshold", "0.2", "--central", "0.8"]) == 0
    cal = json.loads((out / "calibration.json").read_text())
    assert cal["mu_cv"] == 1.5 and cal["mu_cv_source"] == "given"
    assert cal["band"] == {"threshold": 0.2, "central": 0.8, "average": "median"}
    assert not (out / "dic.png").exists()
