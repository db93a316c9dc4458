"""Region maps and the cell PIV field: octant k of the sample ↔ octant k of the FE box."""

from __future__ import annotations

import numpy as np
import pytest

from granular_ms import providers
from granular_ms.micro.cells import grid_cells
from granular_ms.micro.snapshot import Snapshot
from granular_ms.pivs import PivHistory
from granular_ms.providers.cells_field import (
    CellPIVField, ElementSetMap, GridMap, NearestCentreMap, grid_shape)
from granular_ms.providers.base import PointQuery

BOUNDS = np.array([[0.0, 0.0, 0.0], [2.0, 4.0, 6.0]])  # the FE box


def query(centres, gamma=None, global_gamma=0.0):
    centres = np.asarray(centres, float)
    g = np.zeros(len(centres)) if gamma is None else np.asarray(gamma, float)
    return PointQuery(centres, centres, g, global_gamma, 1, BOUNDS)


def history(k):
    """Region k: μ = 0.1 k + γ (linear), β = k/10 constant after the first stage."""
    gamma = np.array([0.0, 0.1, 0.2])
    strain = np.zeros((3, 3, 3))
    strain[:, 2, 2] = -gamma
    strain[:, 0, 0] = strain[:, 1, 1] = gamma / 2 + (k / 10) * gamma / 3
    h = PivHistory.from_tensors(f"cell_{k}", [0, 1, 2], strain)
    h.mu = 0.1 * k + h.gamma
    return h


def test_grid_map_numbering_is_that_of_the_unit_cells():
    rng = np.random.default_rng(0)
    # a grain-scale sample in another frame and size; its grid cells and the FE grid agree
    box = np.array([10.0, 11.0, -1.0, 1.0, 5.0, 8.0])
    x = box[0::2] + rng.uniform(0, 1, (400, 3)) * (box[1::2] - box[0::2])
    snap = Snapshot(stage=0, ids=np.arange(400), positions=x, radii=np.full(400, 0.01),
                    displacements=np.zeros((400, 3)), box=box)
    for shape in ((2, 2, 2), (1, 3, 2)):
        cells = grid_cells(snap, *shape)
        assert grid_shape(cells) == shape
        # map the particles' relative positions onto the FE box
        rel = (x - box[0::2]) / (box[1::2] - box[0::2])
        fe = BOUNDS[0] + rel * (BOUNDS[1] - BOUNDS[0])
        np.testing.assert_array_equal(GridMap(shape)(query(fe)), cells.labels)


def test_octant_of_an_element_centre():
    centres = [[0.5, 1, 1.5], [0.5, 1, 4.5], [0.5, 3, 1.5], [1.5, 3, 4.5]]
    np.testing.assert_array_equal(GridMap()(query(centres)), [0, 4, 2, 7])  # x fastest


def test_nearest_centre_scaled_from_the_sample():
    sample_box = np.array([0, 1, 0, 1, 0, 1.0])
    m = NearestCentreMap(np.array([[0.25, 0.5, 0.5], [0.75, 0.5, 0.5]]), sample_box)
    np.testing.assert_array_equal(m(query([[0.1, 2, 3], [1.9, 0, 0], [0.99, 4, 6]])), [0, 1, 0])


def test_element_sets():
    m = ElementSetMap({0: [[0.5, 1, 1.5]], 3: [[1.5, 3, 4.5]]})
    np.testing.assert_array_equal(m(query([[1.5, 3, 4.5], [0.5, 1, 1.5]])), [3, 0])
    with pytest.raises(ValueError, match=r"centred at \[0.5, 3.0, 1.5\] is in no set"):
        m(query([[0.5, 3, 1.5]]))
    np.testing.assert_array_equal(ElementSetMap({1: [[0.5, 1, 1.5]]}, default=0)(
        query([[0.5, 3, 1.5], [0.5, 1, 1.5]])), [0, 1])


@pytest.mark.parametrize("drive", ["local", "global"])
def test_cell_field_looks_up_each_region_on_its_own_curve(drive):
    hs = [history(k) for k in range(8)]
    field = CellPIVField(hs, GridMap(), drive=drive)
    centres = [[0.5, 1, 1.5], [1.5, 3, 4.5], [1.5, 3, 4.5]]
    q = query(centres, gamma=[0.05, 0.15, 0.3], global_gamma=0.12)
    mu, beta = field(q)
    g = np.array([0.05, 0.15, 0.3]) if drive == "local" else np.full(3, 0.12)
    np.testing.assert_allclose(mu, [hs[0].mu_at(g[0]), hs[7].mu_at(g[1]), hs[7].mu_at(g[2])])
    np.testing.assert_allclose(mu, np.array([0.0, 0.7, 0.7]) + np.minimum(g, hs[7].gamma[-1]))
    np.testing.assert_allclose(beta, [hs[0].beta_at(g[0]), hs[7].beta_at(g[1]), hs[7].beta_at(g[2])])
    assert beta[1] != beta[0]


def test_region_out_of_range():
    field = CellPIVField([history(0)], GridMap())
    with pytest.raises(ValueError, match=r"region 7 out of range 0..0"):
        field(query([[1.5, 3, 4.5]]))


def test_dem_provider_needs_a_run(tmp_path):
    with pytest.raises(ValueError, match="run directory .* does not exist"):
        providers.create("dem", run=str(tmp_path / "none"))
