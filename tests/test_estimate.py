"""The size estimate: counts of cells and dofs without building the mesh (checked against the
meshes built), and the memory and time figures."""

from __future__ import annotations

import pytest
from mpi4py import MPI

from granular_ms import estimate
from granular_ms.continuum import meshes
from granular_ms.errors import InputError


def _built(mesh_table):
    tagged = meshes.from_config(MPI.COMM_WORLD, mesh_table)
    return tagged


@pytest.mark.parametrize("size", [0.004, 0.0015])
def test_hexahedral_cylinder_counts_are_exact(size):
    table = {"kind": "cylinder", "diameter": 0.011, "height": 0.022, "size": size, "cell": "hexahedron"}
    guess = estimate.continuum_size(table)
    tagged = _built(table)
    assert guess.cells == tagged.num_cells_global
    assert guess.vertices == tagged.mesh.topology.index_map(0).size_global
    assert guess.dofs == 3 * guess.vertices


@pytest.mark.parametrize("size", [0.002, 0.001])
def test_tetrahedral_cylinder_counts_within_twenty_percent(size):
    table = {"kind": "cylinder", "diameter": 0.011, "height": 0.022, "size": size, "cell": "tetrahedron"}
    guess = estimate.continuum_size(table)
    tagged = _built(table)
    mesh = tagged.mesh
    mesh.topology.create_entities(1)
    nodes = mesh.topology.index_map(0).size_global + mesh.topology.index_map(1).size_global
    assert guess.cells == pytest.approx(tagged.num_cells_global, rel=0.2)
    assert guess.dofs == pytest.approx(3 * nodes, rel=0.2)  # P2: vertices and edges


def test_box_counts_are_exact():
    for cell in ("hexahedron", "tetrahedron"):
        table = {"kind": "box", "lengths": [1.0, 1.0, 1.0], "cells": [3, 2, 4], "cell": cell}
        guess = estimate.continuum_size(table)
        tagged = _built(table)
        mesh = tagged.mesh
        mesh.topology.create_entities(1)
        assert guess.cells == tagged.num_cells_global
        nodes = mesh.topology.index_map(0).size_global
        if cell == "tetrahedron":
            nodes += mesh.topology.index_map(1).size_global
        assert guess.dofs == 3 * nodes


def test_a_tiny_element_size_is_counted_without_building_anything():
    table = {"kind": "cylinder", "diameter": 0.011, "height": 0.022, "size": 1e-7}
    size = estimate.continuum_size(table)
    assert size.cells > 10**15
    need = estimate.continuum_resources(size, 3, "mumps")
    with pytest.raises(InputError, match=r"where: cylinder of .* dofs \(mumps\): about .* TB and .* years, "
                                         r"but only 1,000 MB are available"):
        estimate.check_resources(need, "where", available_mb=1000)


def test_memory_grows_faster_with_mumps_than_with_gamg():
    small = estimate.MeshSize("cylinder", "hexahedron", 1, 0, 0, 10_000)
    large = estimate.MeshSize("cylinder", "hexahedron", 1, 0, 0, 1_000_000)
    m = [estimate.continuum_resources(s, 1, "mumps").memory_mb for s in (small, large)]
    g = [estimate.continuum_resources(s, 1, "gamg").memory_mb for s in (small, large)]
    assert m[1] / m[0] > g[1] / g[0] > 10
    # the measured points: 24k dofs took 414 MB above the imports with MUMPS, 57k took 344 MB with GAMG
    mid = estimate.MeshSize("cylinder", "hexahedron", 1, 0, 0, 24_012)
    assert estimate.continuum_resources(mid, 1, "mumps").memory_mb - estimate.BASE_MB == pytest.approx(414, rel=0.15)
    big = estimate.MeshSize("cylinder", "hexahedron", 1, 0, 0, 56_544)
    assert estimate.continuum_resources(big, 1, "gamg").memory_mb - estimate.BASE_MB == pytest.approx(344, rel=0.15)
    assert estimate.solver_family("auto", 10_000) == "mumps" and estimate.solver_family("auto", 50_000) == "gamg"


def test_dem_estimate_and_the_time_limit():
    from granular_ms.dem.triaxial import TriaxialConfig

    paper = estimate.dem_triaxial_resources(TriaxialConfig())
    assert paper.memory_mb < 200 and 60 < paper.time_s < 900  # the README's 2-3 min
    huge = estimate.dem_triaxial_resources(TriaxialConfig(n_particles=9_000_000))
    with pytest.raises(InputError, match=r"--particles 9000000: DEM of 9,000,000 spheres.* more than 30.0 days"):
        estimate.check_resources(huge, "--particles 9000000", available_mb=1e9)


def test_available_memory_reads_meminfo(tmp_path):
    fake = tmp_path / "meminfo"
    fake.write_text("MemTotal:       1000 kB\nMemAvailable:    2048 kB\n")
    assert estimate.available_memory_mb(str(fake)) == 2.0
    assert estimate.available_memory_mb(str(tmp_path / "none")) is None
    assert estimate.available_memory_mb() > 0
