"""From snapshot sequences to PIV histories per cell and for the whole sample."""

import numpy as np
import pytest

from granular_ms.micro.cells import CellError, octants
from granular_ms.micro.history import GLOBAL, piv_histories
from granular_ms.micro.snapshot import SnapshotError

from synthetic_snapshots import affine_snapshot, cubic_lattice, random_packing


def lattice_sequence(stages=5):
    return [cubic_lattice((4, 4, 4), 1e-3, stress=(-1e5, -1e5, -1e5 - 3e4 * k),
                          stretch=(0.001 * k, 0.001 * k, -0.003 * k), stage=k)
            for k in range(stages)]


def test_keys_meta_and_known_values():
    hs = piv_histories(lattice_sequence()[::-1], "octants")  # any order
    assert list(hs) == [GLOBAL] + [f"cell_{k}" for k in range(8)]
    for h in hs.values():
        assert h.stage.tolist() == [0, 1, 2, 3, 4]
        p, q = -1e5 - 1e4 * h.stage, 3e4 * h.stage
        np.testing.assert_allclose(h.mu, q / -p, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(h.beta[1:], -0.001 / (2 / 3 * 0.004), rtol=1e-10)
    assert hs["cell_7"].meta["name"] == "x+y+z+" and hs["cell_7"].meta["particles"] == 8
    assert hs[GLOBAL].meta["particles"] == 64 and hs[GLOBAL].meta["stress_source"]


def test_updated_increments_follow_the_deformed_configuration():
    ref = random_packing(150, seed=7)
    h_of = [np.diag([0.02, 0.02, -0.06]) * k for k in range(4)]
    snaps = [affine_snapshot(ref, h, k) for k, h in enumerate(h_of)]
    small = piv_histories(snaps, "octants", mu_cv=0.5)
    large = piv_histories(snaps, "octants", increments="updated", mu_cv=0.5)
    np.testing.assert_allclose(small[GLOBAL].strain[-1], h_of[-1], atol=1e-13)
    expected = sum(np.diag(np.diag(h_of[k] - h_of[k - 1]) / (1 + np.diag(h_of[k - 1])))
                   for k in range(1, 4))
    np.testing.assert_allclose(large[GLOBAL].strain[-1], expected, atol=1e-13)
    np.testing.assert_allclose(large["cell_3"].strain, large[GLOBAL].strain, atol=1e-13)
    assert large[GLOBAL].meta["increments"] == "updated"
    assert np.all(np.isnan(small[GLOBAL].p))  # no contacts: stress unknown, not zero


def test_a_later_reference_stage_leaves_earlier_stages_out():
    hs = piv_histories(lattice_sequence(), "grid:2,2,1", reference_stage=2)
    assert hs[GLOBAL].stage.tolist() == [2, 3, 4]
    assert hs[GLOBAL].gamma[0] == 0.0 and np.all(np.diff(hs[GLOBAL].gamma) > 0)


def test_bad_sequences():
    snaps = lattice_sequence(3)
    with pytest.raises(SnapshotError, match=r"reference stage 7 is not among the snapshots "
                                            r"\(stages 0, 1, 2\)"):
        piv_histories(snaps, reference_stage=7)
    with pytest.raises(SnapshotError, match="stage 1 appears twice"):
        piv_histories(snaps + [lattice_sequence(2)[1]])
    with pytest.raises(CellError, match="unit cells were built at stage 0, but the reference "
                                        "stage is 1"):
        piv_histories(snaps, octants(snaps[0]), reference_stage=1)
    snaps[2].contact_ids[0, 1] = 12345
    with pytest.raises(SnapshotError, match="snapshot of stage 2: contact 0 names unknown "
                                            "particle id 12345"):
        piv_histories(snaps)
    with pytest.raises(ValueError, match="increments must be one of"):
        piv_histories(snaps, increments="big")
    with pytest.raises(SnapshotError, match="no snapshots given"):
        piv_histories([])
