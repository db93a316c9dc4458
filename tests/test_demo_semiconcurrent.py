"""demos/semiconcurrent.py end to end on its reduced case (a DNS of 300 spheres to 0.01 axial
strain, live cells of 60 spheres), in-process (serially, and on 2 ranks under ``mpirun -n 2``),
and through ``granular-ms demo semi-concurrent`` on 1 and 2 ranks, whose curves must agree
(the cells' answers do not depend on the ranks for the same drives, tests/test_semiconcurrent.py;
here the drives come from the parallel FE solve, whose round-off the grains amplify)."""

from __future__ import annotations

import csv
import json
import shutil
import tomllib

import numpy as np
import pytest
from mpi4py import MPI

import dolfinx  # noqa: F401 - a missing dolfinx fails the module here

from cli_cases import assert_success, run_cli
from demo_scripts import load_demo, reduced_run

COMM = MPI.COMM_WORLD


def rows(path):
    with open(path, newline="") as fh:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(fh)]


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    return reduced_run(tmp_path_factory, "semiconcurrent.py", "semi_demo")


@pytest.mark.mpi
def test_reduced_demo_writes_its_files(demo_run):
    demo, out, summary = demo_run
    assert summary["ranks"] == COMM.size and summary["dem"]["n_particles"] == 300
    assert summary["config"]["cell_particles"] == demo.REDUCED["cell_particles"]
    if COMM.rank != 0:
        return
    for name in ("summary.json", "direct.csv", "comparison.csv", "cells.csv", "fig_response.png",
                 "fig_cells.png", "hierarchical/curves.csv", "hierarchical/run.toml",
                 "semi_concurrent/curves.csv", "semi_concurrent/summary.json",
                 "semi_concurrent/run.toml", "dem/run.json"):
        assert (out / name).stat().st_size > 0, name
    for name in ("fig_response.png", "fig_cells.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["variants"].keys() == {"hierarchical", "semi_concurrent"}
    for v in on_disk["variants"].values():
        # the reduced DNS's ε_v stays within 0.002 of 0, so its relative L2 is of the chaotic
        # grains' own size: 0.88 and 1.21 on an AMD EPYC (both releases), below 1 where this was written
        assert 0 <= v["relative_l2_q"] < 1 and np.isfinite(v["relative_l2_eps_v"])
        assert v["steps"] == 10 and v["step_cuts"] == 0
    table = rows(out / "comparison.csv")
    assert set(table[0]) == {"eps_s", "q_direct", "eps_v_direct", "q_hierarchical",
                             "eps_v_hierarchical", "q_semi_concurrent", "eps_v_semi_concurrent"}
    assert len(table) > 100 and all(np.isfinite(list(r.values())).all() for r in table)
    # all three contract while the load rises (the first half of the range)
    for r in table[1:len(table) // 2]:
        assert r["eps_v_direct"] < 0 and r["eps_v_hierarchical"] < 0 and r["eps_v_semi_concurrent"] < 0
    run = tomllib.loads((out / "semi_concurrent" / "run.toml").read_text())
    assert run["provider"]["name"] == "live" and run["provider"]["hot"] == "all"
    assert run["provider"]["particles"] == 60 and run["provider"]["seed"] == 0
    assert run["mesh"]["cells"] == [2, 2, 2]


@pytest.mark.mpi
def test_every_brick_has_its_own_cell_on_its_own_strain_path(demo_run):
    _, out, summary = demo_run
    init = summary["initial_state"]
    assert len(init["cells"]) == 8 and summary["cells"]["count"] == 8
    # the cells start at the DNS's confining pressure, about as dense as its core
    for c in init["cells"].values():
        assert c["p"] == pytest.approx(-170e3, rel=0.01) and 0.60 < c["solid_fraction"] < 0.67
    assert init["dns"]["p"] == pytest.approx(-170e3, rel=0.01)
    assert 0.55 < init["dns"]["core"]["solid_fraction"] < 0.67
    assert init["dns"]["core"]["solid_fraction"] > init["dns"]["solid_fraction_box"]  # the walls loosen
    if COMM.rank != 0:
        return
    cells = rows(out / "cells.csv")
    by = {}
    for r in cells:
        by.setdefault(int(r["element"]), []).append(r)
    assert sorted(by) == list(range(8))
    final_mu = []
    for e, h in by.items():
        assert [r["increment"] for r in h] == list(range(1, len(h) + 1))
        es = np.array([r["eps_s"] for r in h])
        assert np.all(np.diff(es) > 0) and es[-1] > 0.005  # the cell's own accumulated ε_s
        mu = np.array([r["mu"] for r in h])
        assert np.all((mu > 0.2) & (mu < 2.0)) and mu[-1] > mu[0]  # hardening from the first answer
        final_mu.append(mu[-1])
    # each brick answers with its own packing: the cells' μ differ
    assert len(set(np.round(final_mu, 6))) == 8 and np.ptp(final_mu) > 1e-3
    # the bricks' paths differ as their cells do (a homogeneous continuum would give equal ε_s)
    final_es = [by[e][-1]["eps_s"] for e in sorted(by)]
    assert np.ptp(final_es) > 0


def test_the_demo_command_gives_the_same_curves_on_one_and_two_ranks(tmp_path):
    assert_success(run_cli(["demo", "semi-concurrent", "--out", "one", *REDUCED_ARGS], cwd=tmp_path))
    (tmp_path / "two").mkdir()
    shutil.copytree(tmp_path / "one" / "dem", tmp_path / "two" / "dem")  # the DNS is reused
    assert_success(run_cli(["demo", "semi-concurrent", "--out", "two", *REDUCED_ARGS], cwd=tmp_path,
                           ranks=2))
    # both continua agree to the parallel solve's round-off: the live cells are driven on a grid
    # (elements.on_grid), so the grains get the same drive and do not amplify it
    for name, rel, strain in (("hierarchical/curves.csv", 1e-9, 1e-14), ("semi_concurrent/curves.csv", 1e-9, 1e-14),
                              ("cells.csv", 1e-9, 1e-14)):
        one, two = rows(tmp_path / "one" / name), rows(tmp_path / "two" / name)
        assert len(one) == len(two) > 8, name
        for a, b in zip(one, two):
            for k in a:
                assert b[k] == pytest.approx(a[k], rel=rel, abs=strain if "eps" in k else 0.0), (name, k)
    s1 = json.loads((tmp_path / "one" / "summary.json").read_text())
    s2 = json.loads((tmp_path / "two" / "summary.json").read_text())
    assert s2["dem"]["cached"] and s2["ranks"] == 2
    for v, rel in (("hierarchical", 1e-9), ("semi_concurrent", 1e-9)):
        assert s2["variants"][v]["relative_l2_q"] == pytest.approx(s1["variants"][v]["relative_l2_q"], rel=rel)


def _reduced_args():
    demo = load_demo("semiconcurrent.py")
    out = []
    for k, v in demo.REDUCED.items():
        out += ["--" + k.replace("_", "-"), str(v)]
    return out


REDUCED_ARGS = _reduced_args()
