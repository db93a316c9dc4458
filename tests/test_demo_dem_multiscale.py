"""demos/dem_multiscale.py end to end on a reduced case (300 spheres to 0.02 axial strain).

The DEM runs on rank 0, the 8-brick continuum on every rank; the run is repeated under
``mpirun -n 2`` and must give the numbers the demo pins. A second run in the same directory
reuses the cached DEM and gives the same numbers.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from mpi4py import MPI

import dolfinx  # noqa: F401 - a missing dolfinx fails the module here

from granular_ms.pivs import PivHistory
from granular_ms.workflows import compare, on_root
from granular_ms.micro.upscale import hold_elastic_range
from demo_scripts import reduced_run

COMM = MPI.COMM_WORLD


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    return reduced_run(tmp_path_factory, "dem_multiscale.py", "dem_demo")


@pytest.mark.mpi
def test_reduced_demo_writes_its_files(demo_run):
    _, out, summary = demo_run
    assert summary["dem"]["n_particles"] == 300 and summary["ranks"] == COMM.size
    if COMM.rank == 0:
        for name in ("summary.json", "direct.csv", "comparison.csv", "fig7_pivs_cells_8.png",
                     "fig8_response.png", "cells_8/curves.csv", "cells_8/summary.json",
                     "cells_8/run.toml", "cells_1/run.toml",
                     "cells_1/curves.csv", "pivs/cells_8/global.csv", "pivs/cells_8/cell_7.csv",
                     "pivs/cells_1/cell_0.csv", "dem/run.json"):
            assert (out / name).stat().st_size > 0, name
        for name in ("fig7_pivs_cells_8.png", "fig8_response.png"):
            assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        on_disk = json.loads((out / "summary.json").read_text())
        assert on_disk["variants"].keys() == {"8", "1"}
        with open(out / "comparison.csv") as f:
            rows = list(csv.DictReader(f))
        assert set(rows[0]) == {"eps_s", "q_direct", "eps_v_direct", "q_cells_8", "eps_v_cells_8",
                                "q_cells_1", "eps_v_cells_1"}
        assert len(rows) > 100
        with open(out / "cells_8" / "curves.csv") as f:
            steps = list(csv.DictReader(f))
        assert len(steps) == summary["stages"]  # one load step per recorded DEM stage, plus step 0


@pytest.mark.mpi
def test_reduced_demo_numbers(demo_run):
    demo, _, summary = demo_run
    e = summary["elastic"]
    # K, G are the DEM's probe of the consolidated packing, linear within a few %
    assert e["source"] == "probe" and e["shear_modulus"] == e["probe"]["shear_modulus"]
    assert e["probe"]["linearity"] < 0.05 and 0 < e["poisson"] < 0.5 and e["shear_modulus"] > 1e6
    assert summary["linear_part"]["stages"] >= 2
    for cells, pinned in demo.PINNED.items():
        v = summary["variants"][cells]
        for key in ("relative_l2_q", "relative_l2_eps_v", "peak_q_multiscale", "peak_q_direct"):
            assert math.isfinite(v[key]) and v[key] >= 0, key
        assert v["step_cuts"] == 0
        # The DEM is deterministic for a seed and build, but a granular packing is chaotic:
        # another numpy/numba build (Debian 12 vs 13) gives another, equally valid, sample
        # (the 8-cell L2 of q was 0.057 on one and 0.072 on the other). So the test checks the
        # physics the demo is about, on every build: the multiscale q within 10% of the direct
        # simulation (the goal of the comparison), in L2 and at the peak. (With 300 spheres an
        # octant holds ~40 of them; its peak μ is noisy: 8-cell peaks were 2.5% and 7.6% above
        # the direct one on the two builds.)
        assert v["relative_l2_q"] < 0.10, (cells, v["relative_l2_q"], pinned)
        assert v["peak_q_multiscale"] == pytest.approx(v["peak_q_direct"], rel=0.10), cells


@pytest.mark.mpi
def test_triaxial_on_the_demo_run_toml_gives_its_curves_exactly(demo_run):
    """Each variant's run.toml run by ``granular-ms triaxial`` (its dem provider reads the
    demo's DEM run through the same upscaling) writes the demo's curves.csv: byte for byte on
    one rank; on two, where MUMPS is not bitwise repeatable (two runs of the demo itself
    differ in the 12th digit), to 1e-9."""
    import tomllib

    from granular_ms.cli import main

    _, out, summary = demo_run
    for cells in summary["variants"]:
        toml = out / f"cells_{cells}" / "run.toml"
        table = tomllib.loads(toml.read_text())["provider"]
        assert table["elastic_range"] == "hold" and table["run"] == str(out / "dem")
        rerun = out.with_name(f"{out.name}_triaxial_{cells}")
        assert main(["triaxial", str(toml), "--out", str(rerun)]) == 0
        if COMM.rank == 0:
            demo, again = ((d / "curves.csv").read_text() for d in (out / f"cells_{cells}", rerun))
        else:
            demo = again = None
        demo, again = COMM.bcast((demo, again))
        if COMM.size == 1:
            assert again == demo, cells
        else:
            a, b = (np.loadtxt(text.splitlines(), delimiter=",", skiprows=1) for text in (demo, again))
            np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-12 * np.abs(a).max())


@pytest.mark.mpi
def test_second_run_reuses_the_dem_and_repeats_the_numbers(demo_run):
    from granular_ms.cli import main

    _, out, first = demo_run
    assert main(["demo", "dem-multiscale", "--out", str(out), "--cells", "8", "--particles", "300",
                 "--axial-strain", "0.02", "--inertial-number", "5e-3", "--block-steps", "500"]) == 0
    again = json.loads((out / "summary.json").read_text()) if COMM.rank == 0 else None
    again = COMM.bcast(again)
    assert again["dem"]["cached"] is True and list(again["variants"]) == ["8"]
    for key in ("relative_l2_q", "relative_l2_eps_v", "peak_q_multiscale"):
        assert again["variants"]["8"][key] == pytest.approx(first["variants"]["8"][key], rel=1e-10)


def test_relative_l2_on_a_common_axis():
    x = np.linspace(0.0, 1.0, 11)
    # y = 1.1 x against y = x: 10 % everywhere, whatever the sampling of either curve
    d = compare.relative_l2(x, x, np.linspace(0.0, 2.0, 7), 1.1 * np.linspace(0.0, 2.0, 7))
    assert d.relative_l2 == pytest.approx(0.1, rel=1e-12) and (d.x_lo, d.x_hi) == (0.0, 1.0)
    assert compare.relative_l2(x, x ** 2, x[::-1], (x ** 2)[::-1]).relative_l2 == pytest.approx(0.0, abs=1e-15)
    with pytest.raises(ValueError, match="share no abscissa"):
        compare.relative_l2(x, x, x + 2.0, x)
    with pytest.raises(ValueError, match="zero"):
        compare.relative_l2(x, 0 * x, x, x)


def test_hold_elastic_range_keeps_the_cone_open_over_the_linear_part():
    eps = np.zeros((5, 3, 3))
    eps[:, 2, 2] = -np.arange(5) * 1e-3
    eps[:, 0, 0] = eps[:, 1, 1] = np.arange(5) * 0.3e-3
    sig = np.tile(-1e5 * np.eye(3), (5, 1, 1))
    sig[:, 2, 2] -= np.array([0.1, 60, 100, 120, 125]) * 1e3
    h = PivHistory.from_tensors("cell_0", np.arange(5), eps, sig)
    held = hold_elastic_range(h, 3)
    assert np.all(held.mu[:3] == h.mu[2]) and np.array_equal(held.mu[3:], h.mu[3:])
    assert np.array_equal(held.beta, h.beta, equal_nan=True) and np.array_equal(held.gamma, h.gamma)
    assert held.meta["elastic_range"]["last_linear_stage"] == 2 and "elastic_range" not in h.meta
    with pytest.raises(ValueError):
        hold_elastic_range(h, 0)


@pytest.mark.mpi
def test_on_root_returns_the_same_value_and_error_everywhere():
    assert on_root(COMM, lambda: COMM.rank + 41) == 41

    def fail():
        raise OSError("disk full")
    with pytest.raises(RuntimeError, match="disk full"):
        on_root(COMM, fail, "writing")
