"""The built-in and the LAMMPS grain cell on the same packing (granular_ms.semiconcurrent.crosscheck),
reduced: the packing handed to LAMMPS is the same packing (stress, contacts, time step), and over
the first increments of an axisymmetric path at constant p, while the two runs still follow the
same grain trajectories, μ and β agree. The whole path, to ε_s = 0.15 on 1000 spheres and
several seeds, is benchmarks/cell_engines.py (docs/lammps-cell.md)."""

import math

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
    settings = LammpsCellSettings(mean_stress=P, pair_damping="pair")
    with LammpsCell.from_periodic_cell(packing, settings) as lammps:
        # the same grains, contacts and forces: the stress agrees to round-off
        assert lammps.dt == packing.dt
        assert np.abs(lammps.stress() - packing.stress()).max() <= 1e-9 * abs(P)
        assert lammps.coordination_number() == pytest.approx(packing.coordination_number(), abs=1e-12)
        assert lammps.solid_fraction() == pytest.approx(packing.solid_fraction(), rel=1e-12)
        builtin = DemGrainCell(packing.copy(), CellSettings(d50=1e-3, local_damping=0.0))
        rows_b = drive_path(builtin, P, 0.005, 0.01)
        rows_l = drive_path(lammps, P, 0.005, 0.01)
    diff = compare(rows_b, rows_l)
    assert diff["mu_rel_max"] <= 0.03  # 1.1 % measured (seed 2)
    assert max(abs(a["beta"] - b["beta"]) for a, b in zip(rows_b, rows_l)) <= 0.05  # 0.002 measured
    assert rows_b[-1]["mu"] > 0.6 and rows_l[-1]["mu"] > 0.6  # sheared: well above the isotropic start


@pytest.mark.skipif(not AVAILABLE, reason=WHY)
@pytest.mark.parametrize("d1, d2", [(1e-3, 1e-3), (0.7e-3, 1.2e-3)])
def test_pair_damping_damps_every_pair_at_the_contact_laws_fraction(d1, d2):
    """``pair_damping = "pair"``: two spheres meeting head-on rebound with
    e = exp(−π ζ / sqrt(1 − ζ²)) at the contact law's ζ_n whatever their masses, as in the
    built-in engine (with "reference", unequal masses get ζ_n sqrt(m*/m*_ref))."""
    from granular_ms.semiconcurrent.lammps_cell import LammpsCell, LammpsCellSettings, tsuji_restitution

    settings = LammpsCellSettings(dt_factor=0.01, pair_damping="pair")
    pos = np.array([[2e-3, 3e-3, 3e-3], [2e-3 + 0.5 * (d1 + d2), 3e-3, 3e-3]])
    with LammpsCell.from_arrays(pos, np.array([d1, d2]), np.diag([6e-3] * 3), settings) as c:
        m = c.settings.density * np.pi / 6 * np.array([d1, d2]) ** 3
        m_eff, zeta = m[0] * m[1] / m.sum(), c.contact.zeta_n
        duration = math.pi / math.sqrt(c.contact.kn / m_eff * (1 - zeta**2))
        c.lmp.commands_list(["set atom 1 vx 0.01", "set atom 2 vx -0.01",
                             f"run {math.ceil(1.5 * duration / c.dt)} post no"])
        ids = c.lmp.numpy.extract_atom("id")
        v = c.lmp.numpy.extract_atom("v")[np.argsort(ids), 0]
    e = (v[1] - v[0]) / 0.02
    assert e == pytest.approx(math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), rel=5e-4)  # 2.4e-4 measured
    with pytest.raises(ValueError, match="outside"):
        tsuji_restitution(2.0)
