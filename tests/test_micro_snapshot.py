"""Snapshot data model, file format and validation."""

import json

import numpy as np
import pytest

from granular_ms.micro.snapshot import (
    FORMAT,
    FORMAT_VERSION,
    Snapshot,
    SnapshotError,
    load_snapshot,
    load_snapshots,
    minimum_image,
    save_snapshot,
    save_snapshots,
)

from synthetic_snapshots import cubic_lattice


def lattice(**kw):
    return cubic_lattice((3, 3, 3), 1e-3, stress=(-1e5, -1e5, -2e5), **kw)


def test_round_trip_keeps_every_field(tmp_path):
    snap = lattice(stage=7)
    snap.time, snap.timestep, snap.meta = 0.25, 1200, {"source": "test", "k_n": [1.0, 2.0]}
    path = save_snapshot(tmp_path / "s.npz", snap)
    back = load_snapshot(path)
    for name in ("ids", "positions", "radii", "displacements", "contact_ids", "contact_is_wall",
                 "contact_forces", "contact_points", "branch_vectors", "box", "periodic",
                 "wall_forces"):
        a, b = getattr(snap, name), getattr(back, name)
        assert a.dtype == b.dtype and a.shape == b.shape, name
        np.testing.assert_array_equal(a, b, err_msg=name)
    assert (back.stage, back.time, back.timestep) == (7, 0.25, 1200)
    assert back.meta == snap.meta
    assert back.source == str(path)
    with np.load(path) as npz:
        assert str(npz["format"]) == FORMAT and int(npz["format_version"]) == FORMAT_VERSION


def test_optional_fields_come_back_as_none(tmp_path):
    snap = lattice()
    snap.wall_forces = None
    back = load_snapshot(save_snapshot(tmp_path / "s.npz", snap))
    assert back.time is None and back.timestep is None and back.wall_forces is None


def test_dtypes_are_coerced_and_empty_contacts_accepted():
    snap = Snapshot(stage=np.int32(3), ids=[4, 5, 6, 7], positions=np.eye(4, 3).tolist(),
                    radii=[0.1] * 4, displacements=np.zeros((4, 3)), box=[-1, 2, -1, 2, -1, 2],
                    contact_ids=[], contact_forces=[])
    snap.validate()
    assert snap.ids.dtype == np.int64 and snap.contact_ids.shape == (0, 2)
    assert snap.contact_forces.shape == (0, 3) and snap.periodic.tolist() == [False] * 3
    assert snap.stage == 3 and isinstance(snap.stage, int)


def test_sequence_is_sorted_by_stored_stage(tmp_path):
    snaps = [lattice(stage=s) for s in (10, 2, 5)]
    save_snapshots(tmp_path, snaps)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "snapshot_0002.npz", "snapshot_0005.npz", "snapshot_0010.npz"]
    (tmp_path / "snapshot_0010.npz").rename(tmp_path / "snapshot_0000.npz")  # name lies
    assert [s.stage for s in load_snapshots(tmp_path)] == [2, 5, 10]


def test_duplicate_stage_in_a_sequence_names_both_files(tmp_path):
    save_snapshot(tmp_path / "snapshot_0001.npz", lattice(stage=1))
    save_snapshot(tmp_path / "snapshot_0002.npz", lattice(stage=1))
    with pytest.raises(SnapshotError, match=r"stage 1 appears twice: .*snapshot_0001.*snapshot_0002"):
        load_snapshots(tmp_path)
    with pytest.raises(SnapshotError, match="duplicate stages"):
        save_snapshots(tmp_path / "x", [lattice(stage=1), lattice(stage=1)])


def test_empty_directory_and_missing_path(tmp_path):
    with pytest.raises(SnapshotError, match=r"no snapshot_\*\.npz files"):
        load_snapshots(tmp_path)
    with pytest.raises(SnapshotError, match="no such file or directory"):
        load_snapshots(tmp_path / "nope")


def test_nan_position_names_the_file_and_the_particle(tmp_path):
    snap = lattice()
    snap.positions[16, 1] = np.nan  # ids start at 1
    path = save_snapshot(tmp_path / "bad.npz", snap, validate=False)
    with pytest.raises(SnapshotError, match=rf"snapshot {path}: positions contain NaN at "
                                            r"particle id 17$"):
        load_snapshot(path)
    with pytest.raises(SnapshotError, match="positions contain NaN at particle id 17"):
        snap.validate()


def test_save_refuses_an_invalid_snapshot_and_writes_nothing(tmp_path):
    snap = lattice()
    snap.radii[2] = -1.0
    with pytest.raises(SnapshotError, match="non-positive radius -1.0 at particle id 3"):
        save_snapshot(tmp_path / "s.npz", snap)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.contact_ids.__setitem__((5, 0), 999),
     r"contact 5 names unknown particle id 999 \(first body\)"),
    (lambda s: s.contact_ids.__setitem__((0, 1), 998),
     r"contact 0 names unknown particle id 998 \(second body\)"),
    (lambda s: s.contact_ids.__setitem__((0, 1), s.contact_ids[0, 0]),
     "contact 0 joins particle id 1 to itself"),
    (lambda s: s.ids.__setitem__(1, 1), "ids: duplicate particle id 1"),
    (lambda s: setattr(s, "box", np.array([0, 1, 0, 1, 2, 1.0])), "box: zmin 2.0 is not below"),
    (lambda s: setattr(s, "displacements", np.zeros((4, 3))),
     r"displacements: expected shape \(n, 3\) with n = 27"),
    (lambda s: s.contact_forces.__setitem__((3, 2), np.inf), "contact_forces contain inf at "
                                                             "contact 3"),
    (lambda s: setattr(s, "meta", {"bad": object()}), "meta is not JSON-serialisable"),
])
def test_validate_names_what_is_wrong(edit, message):
    snap = lattice()
    edit(snap)
    with pytest.raises(SnapshotError, match=message):
        snap.validate()


def test_wall_index_out_of_range_and_walls_in_periodic_directions():
    snap = lattice()
    c = int(np.flatnonzero(snap.contact_is_wall)[0])
    snap.contact_ids[c, 1] = 7
    with pytest.raises(SnapshotError, match=rf"contact {c}: wall index 7 out of range 0..5"):
        snap.validate()
    snap = lattice()
    snap.periodic[:] = [True, False, False]
    with pytest.raises(SnapshotError, match="touches wall x- but that direction is periodic"):
        snap.validate()


def test_unshifted_periodic_branch_vector_is_caught():
    # Two spheres touching across the periodic x boundary.
    snap = Snapshot(stage=0, ids=[1, 2], positions=[[0.05, 0.5, 0.5], [0.95, 0.5, 0.5]],
                    radii=[0.05, 0.05], displacements=np.zeros((2, 3)), box=[0, 1, 0, 1, 0, 1],
                    periodic=[True, False, False], contact_ids=[[1, 2]],
                    contact_forces=[[1.0, 0, 0]], contact_points=[[0.0, 0.5, 0.5]],
                    branch_vectors=[[0.9, 0, 0]])
    with pytest.raises(SnapshotError, match="periodic image not shifted"):
        snap.validate()
    snap.branch_vectors[0] = [-0.1, 0, 0]
    snap.validate()
    np.testing.assert_allclose(minimum_image(np.array([0.9, 0.2, 0.0]), snap), [-0.1, 0.2, 0.0])


def test_contact_point_far_from_its_particle():
    snap = lattice()
    snap.contact_points[4] += [0.0, 0.0, 0.01]
    with pytest.raises(SnapshotError, match="contact_points: contact 4 lies"):
        snap.validate()


def test_rows_of_names_a_missing_id():
    snap = lattice()
    np.testing.assert_array_equal(snap.rows_of([3, 1]), [2, 0])
    with pytest.raises(SnapshotError, match="particle id 55 is not among the particle ids"):
        snap.rows_of([1, 55])


def _rewrite(path, out, drop=(), **changes):
    with np.load(path) as npz:
        data = {k: npz[k] for k in npz.files if k not in drop}
    data.update(changes)
    np.savez(out, **data)
    return out


def test_file_errors_name_the_file_and_the_field(tmp_path):
    good = save_snapshot(tmp_path / "good.npz", lattice())
    bad = _rewrite(good, tmp_path / "a.npz", drop=("radii",))
    with pytest.raises(SnapshotError, match=rf"snapshot {bad}: missing field 'radii'"):
        load_snapshot(bad)
    bad = _rewrite(good, tmp_path / "b.npz", format_version=np.array(FORMAT_VERSION + 1))
    with pytest.raises(SnapshotError, match=rf"{bad}: format_version 2 is not supported"):
        load_snapshot(bad)
    bad = _rewrite(good, tmp_path / "c.npz", format=np.array("something-else"))
    with pytest.raises(SnapshotError, match="format is 'something-else'"):
        load_snapshot(bad)
    bad = _rewrite(good, tmp_path / "d.npz", drop=("format",))
    with pytest.raises(SnapshotError, match="not a granular-ms snapshot"):
        load_snapshot(bad)
    bad = _rewrite(good, tmp_path / "e.npz", meta=np.array("{not json"))
    with pytest.raises(SnapshotError, match="field 'meta' is not valid JSON"):
        load_snapshot(bad)
    text = tmp_path / "f.npz"
    text.write_text("hello")
    with pytest.raises(SnapshotError, match=rf"snapshot {text}: is not a valid .npz file \(not a zip archive\)"):
        load_snapshot(text)
    bad = _rewrite(good, tmp_path / "g.npz", ids=np.array([1.5] * 27))
    with pytest.raises(SnapshotError, match=r"snapshot .*g.npz: ids must hold integers"):
        load_snapshot(bad)


def test_files_hold_no_pickles(tmp_path):
    path = save_snapshot(tmp_path / "s.npz", lattice())
    with np.load(path, allow_pickle=False) as npz:
        assert json.loads(str(npz["meta"]))["source"].endswith("cubic_lattice")
