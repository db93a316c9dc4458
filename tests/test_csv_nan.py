"""Every CSV writer of the package writes NaN one way, ``nan``, and it reads back as NaN.

For each writer a NaN goes in, and the field must be ``nan`` on disk and NaN again through
``float()``, ``numpy.loadtxt``, ``numpy.genfromtxt`` and, where the package has one, its own
reader. (pandas reads ``nan`` as NaN too, by its default ``na_values``; it is no dependency.)
"""

import csv
import math
from types import SimpleNamespace

import numpy as np
from mpi4py import MPI

from granular_ms.continuum import output as continuum_output
from granular_ms.continuum.triaxial import CURVE_COLUMNS
from granular_ms.csvformat import NAN, csv_number
from granular_ms.dem.triaxial import HISTORY_COLUMNS, write_history
from granular_ms.dic import output as dic_output
from granular_ms.pivs import CSV_COLUMNS, PivHistory, read_csv, write_csv
from granular_ms.workflows.tables import write_table


def body(path):
    """The lines of a CSV without its ``#`` comment lines: column names first."""
    return [line for line in path.read_text().splitlines() if not line.startswith("#")]


def field(path, row: int, column: str) -> str:
    rows = list(csv.reader(body(path)))
    return rows[1 + row][rows[0].index(column)]


def assert_nan_everywhere(path, row: int, column: str, usecols=None):
    """The field is ``nan`` and numpy's two readers give NaN at that place."""
    assert field(path, row, column) == NAN
    assert math.isnan(float(field(path, row, column)))
    lines = body(path)
    names = lines[0].split(",")
    k = names.index(column) if usecols is None else list(usecols).index(names.index(column))
    loaded = np.loadtxt(lines, delimiter=",", skiprows=1, ndmin=2, usecols=usecols)
    assert np.isnan(loaded[row, k])
    generated = np.genfromtxt(lines, delimiter=",", skip_header=1, usecols=usecols)
    assert np.isnan(np.atleast_2d(generated)[row, k])


def test_the_one_number_format():
    assert [csv_number(v) for v in (0.1, -2.5e-7, 3, np.float64(1 / 3))] == [
        "0.1", "-2.5e-07", "3.0", repr(1 / 3)]
    assert [csv_number(v) for v in (np.nan, float("nan"), np.inf, -np.inf)] == [NAN] * 4


def test_tables(tmp_path):
    path = write_table(tmp_path / "t.csv", {"eps_s": [0.0, 0.01], "q": [np.nan, 2e5]})
    assert_nan_everywhere(path, 0, "q")
    assert field(path, 1, "q") == "200000.0"


def test_piv_histories(tmp_path):
    g = np.linspace(0.0, 0.01, 4)
    strain = np.zeros((4, 3, 3))
    strain[:, 2, 2] = -g
    strain[:, 0, 0] = strain[:, 1, 1] = 0.3 * g
    stress = np.repeat((-1e5 * np.eye(3))[None], 4, axis=0)
    stress[:, 2, 2] -= 1e4 * np.arange(4)
    history = PivHistory.from_tensors("global", np.arange(4), strain, stress)
    assert np.isnan(history.beta[0])  # β is undefined at the first stage
    path = write_csv(tmp_path / "global.csv", history)
    assert_nan_everywhere(path, 0, "beta")
    back = read_csv(path)
    assert np.isnan(back.beta[0]) and np.array_equal(back.beta[1:], history.beta[1:])
    assert list(body(path)[0].split(",")) == list(CSV_COLUMNS)


def test_piv_histories_written_by_earlier_versions_with_empty_fields(tmp_path):
    g = np.linspace(0.0, 0.01, 3)
    strain = np.zeros((3, 3, 3))
    strain[:, 2, 2] = -g
    stress = np.repeat((-1e5 * np.eye(3))[None], 3, axis=0)
    path = write_csv(tmp_path / "old.csv", PivHistory.from_tensors("cell_0", np.arange(3), strain, stress))
    path.write_text(path.read_text().replace(",nan", ","))
    assert np.isnan(read_csv(path).beta[0])


def test_dic_analysis_tables(tmp_path):
    stages = np.array([0, 1])
    analysis = SimpleNamespace(
        band_table=lambda: {"stage": stages, "eps_s_global": np.array([0.0, 0.01]),
                            "beta_band": np.array([np.nan, 0.2])},
        elements=np.array([7]), centres=np.array([[0.001, 0.002, 0.003]]),
        eps_v=np.array([[1e-4]]), eps_s=np.array([[0.0]]), beta=np.array([[np.nan]]),
        in_band=np.array([True]), gamma=np.array([[0.0]]), eps_v_total=np.array([[1e-4]]))
    band = dic_output.write_band(tmp_path / "band_beta.csv", analysis)
    assert_nan_everywhere(band, 0, "beta_band")
    assert np.isnan(dic_output.read_csv_columns(band)["beta_band"][0])
    elements = dic_output.write_elements(tmp_path / "elements_stage_1.csv", analysis, 1)
    assert_nan_everywhere(elements, 0, "beta")
    assert np.isnan(dic_output.read_csv_columns(elements)["beta"][0])


def test_continuum_curves(tmp_path):
    record = SimpleNamespace(step=0, **{c: 1.0 for c in CURVE_COLUMNS[1:]})
    record.q = np.nan
    path = tmp_path / "curves.csv"
    continuum_output.write_curves(path, [record], MPI.COMM_SELF)
    assert_nan_everywhere(path, 0, "q")


def test_dem_history(tmp_path):
    row = {c: 0.5 for c in HISTORY_COLUMNS}
    row.update(phase="compaction", step=10, inertial=float("nan"))
    path = write_history(tmp_path / "history.csv", [row])
    numbers = [k for k, c in enumerate(HISTORY_COLUMNS) if c != "phase"]
    assert_nan_everywhere(path, 0, "inertial", usecols=numbers)
    assert field(path, 0, "phase") == "compaction" and field(path, 0, "step") == "10"
