"""The built-in and the LAMMPS grain cell on the same packing (granular_ms.semiconcurrent.crosscheck),
reduced: the packing handed to LAMMPS is the same packing (stress, contacts, time step), and over
the first increments of an axisymmetric path at constant p, while the two runs still follow the
same grain trajectories, μ and β agree. The whole path, to ε_s = 0.15 on 1000 spheres and
several seeds, is benchmarks/cell_engines.py (docs/lammps-cell.md)."""

import numpy as np
import pytest

from granular_ms.dem.periodic_loading import CellSettings
from granular_ms.semiconcurrent.crosscheck import compare, drive_path, prepared_packing
from granular_ms.semiconcurrent.dem_cell import DemGrainCell
from granular_ms.semiconcurrent.lammps_cell import lammps_available

AVAILABLE, WHY = lammps_available()
P = -100e3


@pytest.mark.skipif(not AVAILABLE, reason=WHY)
def test_both_engines_on_the_same_packing_and_path():
    from granular_ms.semiconcurrent.lammps_cell import LammpsCell, LammpsCellSettings

    packing = prepared_packing(100, P, seed=2)
    with LammpsCell.from_periodic_cell(packing, LammpsCellSettings(mean_stress=P)) as lammps:
        # the same grains, contacts and forces: the stress agrees to round-off
        assert lammps.dt == packing.dt
        assert np.abs(lammps.stress() - packing.stress()).max() <= 1e-9 * abs(P)
        assert lammps.coordination_number() == pytest.approx(packing.coordination_number(), abs=1e-12)
        assert lammps.solid_fraction() == pytest.approx(packing.solid_fraction(), rel=1e-12)
        builtin = DemGrainCell(packing.copy(), CellSettings(d50=1e-3, local_damping=0.0))
        rows_b = drive_path(builtin, P, 0.005, 0.01)
        rows_l = drive_path(lammps, P, 0.005, 0.01)
    diff = compare(rows_b, rows_l)
    assert diff["mu_rel_max"] <= 0.03  # 0.9 % measured (seed 2)
    assert max(abs(a["beta"] - b["beta"]) for a, b in zip(rows_b, rows_l)) <= 0.05  # 0.005 measured
    assert rows_b[-1]["mu"] > 0.6 and rows_l[-1]["mu"] > 0.6  # sheared: well above the isotropic start
