"""The live cells' strain measure and β window (semiconcurrent/measure.py), on a scripted cell."""

import numpy as np
import pytest

from granular_ms import tensors
from granular_ms.semiconcurrent.cell import CellAnswer
from granular_ms.semiconcurrent.farm import Farm
from granular_ms.semiconcurrent.measure import SmallStrainCell, WindowedCell


class Scripted:
    """A cell that dilates by ``dilation`` × ε_s of its (logarithmic) drive, or answers the
    next of ``volumes``; keeps the drives it got."""

    cost = 1.0

    def __init__(self, dilation=0.0, volumes=None, fail_first=0):
        self.dilation, self.volumes, self.fail = dilation, list(volumes or []), fail_first
        self.drives, self.accepted = [], 0

    def advance(self, increment, p):
        e = tensors.from_mandel(np.asarray(increment))
        es = float(tensors.deviatoric_strain(e))
        if self.fail:
            self.fail -= 1
            return CellAnswer(0.5, 0.0, es, converged=False)
        self.drives.append(e)
        ev = self.volumes.pop(0) if self.volumes else self.dilation * es
        return CellAnswer(0.5 + 0.01 * len(self.drives), ev, es)

    def accept(self):
        self.accepted += 1

    def revert(self):
        pass


def triaxial(d):
    return tensors.to_mandel(np.diag([0.5, 0.5, -1.0]) * d)


def test_at_small_strain_the_measures_agree():
    cell = SmallStrainCell(Scripted(dilation=0.3))
    a = cell.advance(triaxial(1e-6), -1e5)
    assert a.eps_s == pytest.approx(1e-6, rel=1e-9) and a.eps_v == pytest.approx(0.3e-6, rel=1e-9)


def test_an_isochoric_cell_dilates_in_the_continuums_measure_at_large_strain():
    """A cell at constant volume (ln V constant) under triaxial compression: in the
    continuum's measure tr ε grows by ≈ Σ ε_i²/2, as the DNS's convex-hull strain does."""
    inner = Scripted(dilation=0.0)
    cell = SmallStrainCell(inner)
    steps, d = 200, 1e-3
    for _ in range(steps):
        cell.advance(triaxial(d), -1e5)
        cell.accept()
    eps = np.diag(cell.strain)
    # the continuum's deviatoric drive is what the cell's strain follows
    assert eps[2] < -0.15 and eps[0] == pytest.approx(eps[1], rel=1e-9)
    stretch = np.prod(1.0 + eps)
    assert stretch == pytest.approx(1.0, abs=2e-3)  # the volume is the cell's: unchanged
    assert np.trace(cell.strain) == pytest.approx(0.5 * np.sum(eps**2), rel=0.1)
    assert np.trace(cell.strain) > 0.02
    # the drives the cell got are traceless (its volume is its own) and, per unit of the
    # continuum's increment, larger as the cell gets shorter along the axis
    last = inner.drives[-1]
    assert abs(np.trace(last)) < 1e-15 and float(tensors.deviatoric_strain(last)) > 1.1 * d


def test_the_window_averages_beta_and_counts_a_cut_increment_once():
    volumes = [0.003, -0.001, 0.002, 0.0005, 0.0005, 0.0005]  # per part
    farm = Farm(lambda i, p: WindowedCell(SmallStrainCell(Scripted(volumes=volumes, fail_first=0)), 3))
    betas = []
    for _ in range(4):
        betas.append(farm.drive({0: (triaxial(1e-3), -1e5)})[0][1])
    # small strain: ε_s ≈ 1e-3 per increment, so β ≈ the window's mean volume change / 1e-3
    assert betas[0] == pytest.approx(3.0, rel=0.02)
    assert betas[1] == pytest.approx(1.0, rel=0.02)
    assert betas[2] == pytest.approx(4 / 3, rel=0.02)
    assert betas[3] == pytest.approx(1.5 / 3, rel=0.02)
    # a cut increment (two halves): the window's earlier increments are added once
    cell = WindowedCell(Scripted(volumes=[0.001, 0.002, 0.0, 0.0]), 2)
    farm = Farm(lambda i, p: cell)
    farm.drive({0: (triaxial(1e-3), -1e5)})
    cell.cell.fail = 1
    beta = farm.drive({0: (triaxial(1e-3), -1e5)})[0][1]
    assert beta == pytest.approx((0.001 + 0.002 + 0.0) / 2e-3, rel=1e-9)  # earlier + both halves
    assert cell.accepted[-1] == pytest.approx((0.002, 1e-3))
