"""One recorded stage of a particle system, and its on-disk format.

A :class:`Snapshot` is what every grain-scale source (the built-in DEM, the LIGGGHTS reader)
produces and what the averaging of :mod:`granular_ms.micro` consumes. Units are SI.

Fields (``n`` particles, ``m`` contacts):

=================== ============ ===================================================================
``stage``           int          index of the recorded stage (sorting key of a sequence)
``time``            float | None simulated time, s
``timestep``        int | None   integration step counter
``ids``             (n,) int64   particle ids, unique (any integers; not row numbers)
``positions``       (n, 3) m     particle centres (periodic directions: wrapped into the box)
``radii``           (n,) m       > 0
``displacements``   (n, 3) m     displacement since the reference stage, unwrapped (true motion)
``contact_ids``     (m, 2) int64 ids of the first and second body; for a wall contact the second
                                 entry is the wall index 0..5 = x−, x+, y−, y+, z−, z+
``contact_is_wall`` (m,) bool    the second body is a wall
``contact_forces``  (m, 3) N     force exerted ON THE FIRST body (by the second body / the wall)
``contact_points``  (m, 3) m     contact point (any periodic image)
``branch_vectors``  (m, 3) m     particle contact: centre of second − centre of first, periodic
                                 image shifted (the short vector); wall contact: contact point −
                                 centre of the particle
``box``             (6,) m       xmin, xmax, ymin, ymax, zmin, zmax: current wall / periodic-cell
                                 positions
``periodic``        (3,) bool    periodic in x, y, z
``wall_forces``     (6, 3) N     force exerted BY THE PARTICLES ON each wall; optional (None)
``meta``            dict         JSON-serialisable extras (source, units, parameters, ...)
=================== ============ ===================================================================

Sign convention: tension positive. With ``f`` the force on the first body and ``d`` the branch
vector, the Love–Weber average ``sym[(1/V) Σ f ⊗ d]`` is negative (compressive) for repulsive
contacts; the wall-contact branch vector (contact point − centre) makes the same sum the
per-particle form ``Σ_p Σ_c f^c ⊗ (x^c − x^p)``, which accounts for the walls.

On disk a snapshot is one ``.npz`` file (``numpy.savez``, no pickles) holding every field under
its own name plus ``format = "granular-ms-snapshot"`` and ``format_version = 1``; ``time`` is
stored as NaN and ``timestep`` as −1 when unknown, ``wall_forces`` is absent when unknown and
``meta`` is a JSON string. A sequence is a directory of ``snapshot_NNNN.npz`` files (``NNNN`` the
zero-padded stage); readers sort by the stored ``stage``, not by file name.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from granular_ms.atomic import atomic_write
from granular_ms.errors import InputError
from granular_ms.npzformat import open_npz, save_npz

log = logging.getLogger(__name__)

#: Value of the ``format`` key of a snapshot file.
FORMAT = "granular-ms-snapshot"
#: Newest format version this module reads and the one it writes.
FORMAT_VERSION = 1
#: File-name pattern of the snapshots in a sequence directory.
FILE_PATTERN = "snapshot_{stage:04d}.npz"
#: Names of the six walls, in wall-index order.
WALL_NAMES = ("x-", "x+", "y-", "y+", "z-", "z+")

_ARRAY_FIELDS = (
    "ids", "positions", "radii", "displacements", "contact_ids", "contact_is_wall",
    "contact_forces", "contact_points", "branch_vectors", "box", "periodic",
)


class SnapshotError(InputError):
    """A snapshot (in memory or on disk) is malformed; the message names the source and field."""


def _empty(*shape: int, dtype: Any = float) -> Any:
    return dataclasses.field(default_factory=lambda: np.zeros(shape, dtype=dtype))


@dataclasses.dataclass(kw_only=True, eq=False)
class Snapshot:
    """One recorded stage of a particle system (see the module docstring for the fields).

    Construct with keywords; arrays are converted to the documented dtypes, empty contact
    arrays may be given in any empty shape, and ``contact_is_wall`` left out means no wall
    contacts. Call :meth:`validate` to check the content.
    """

    stage: int
    ids: np.ndarray
    positions: np.ndarray
    radii: np.ndarray
    displacements: np.ndarray
    box: np.ndarray
    contact_ids: np.ndarray = _empty(0, 2, dtype=np.int64)
    contact_is_wall: np.ndarray = _empty(0, dtype=bool)
    contact_forces: np.ndarray = _empty(0, 3)
    contact_points: np.ndarray = _empty(0, 3)
    branch_vectors: np.ndarray = _empty(0, 3)
    periodic: np.ndarray = _empty(3, dtype=bool)
    wall_forces: np.ndarray | None = None
    time: float | None = None
    timestep: int | None = None
    meta: dict = dataclasses.field(default_factory=dict)
    #: Where the snapshot came from (a file name), used in error messages; not stored.
    source: str | None = dataclasses.field(default=None, repr=False)

    def __post_init__(self) -> None:
        self.ids = _as_int(self.ids, "ids", self.where)
        self.contact_ids = _as_int(self.contact_ids, "contact_ids", self.where)
        for name in ("positions", "radii", "displacements", "contact_forces", "contact_points",
                     "branch_vectors", "box"):
            setattr(self, name, np.asarray(getattr(self, name), dtype=float))
        for name in ("contact_forces", "contact_points", "branch_vectors"):
            if getattr(self, name).size == 0:
                setattr(self, name, np.zeros((0, 3)))
        if self.contact_ids.size == 0:
            self.contact_ids = np.zeros((0, 2), dtype=np.int64)
        self.contact_is_wall = np.asarray(self.contact_is_wall, dtype=bool).reshape(-1)
        if self.contact_is_wall.size == 0 and self.contact_ids.ndim == 2:
            self.contact_is_wall = np.zeros(self.contact_ids.shape[0], dtype=bool)
        self.periodic = np.asarray(self.periodic, dtype=bool).reshape(-1)
        if self.wall_forces is not None:
            self.wall_forces = np.asarray(self.wall_forces, dtype=float)
        self.stage = int(self.stage)
        if self.timestep is not None:
            self.timestep = int(self.timestep)
        if self.time is not None:
            self.time = float(self.time)
        self.meta = dict(self.meta or {})

    # -- sizes and look-ups ---------------------------------------------------------------
    @property
    def num_particles(self) -> int:
        return int(self.ids.shape[0])

    @property
    def num_contacts(self) -> int:
        return int(self.contact_ids.shape[0])

    @property
    def lengths(self) -> np.ndarray:
        """Box edge lengths ``(3,)``, m."""
        return self.box[1::2] - self.box[0::2]

    @property
    def volume(self) -> float:
        """Box volume, m³ (the volume of the sample inside the walls / the periodic cell)."""
        return float(np.prod(self.lengths))

    def rows_of(self, ids: np.ndarray, what: str = "particle") -> np.ndarray:
        """Row numbers of particle ``ids`` (any shape); :class:`SnapshotError` names a missing id."""
        ids = np.asarray(ids, dtype=np.int64)
        if self.num_particles == 0:
            raise SnapshotError(f"{self.where}: no particles")
        order = np.argsort(self.ids, kind="stable")
        sorted_ids = self.ids[order]
        pos = np.clip(np.searchsorted(sorted_ids, ids), 0, len(sorted_ids) - 1)
        found = sorted_ids[pos] == ids
        if not np.all(found):
            bad = ids[~found].reshape(-1)
            raise SnapshotError(
                f"{self.where}: {what} id {int(bad[0])} is not among the particle ids"
                + (f" ({bad.size} unknown ids in all)" if bad.size > 1 else ""))
        return order[pos]

    # -- validation -----------------------------------------------------------------------
    @property
    def where(self) -> str:
        """How error messages name this snapshot: ``"snapshot FILE"`` or ``"snapshot of stage N"``."""
        return f"snapshot {self.source}" if self.source else f"snapshot of stage {self.stage}"

    def validate(self) -> "Snapshot":
        """Check shapes, dtypes, finiteness and references; return ``self``.

        Raises :class:`SnapshotError` naming the snapshot (its file, if loaded from one), the
        field and the offending particle id or contact number.
        """
        where = self.where
        n, m = self.ids.shape[0] if self.ids.ndim == 1 else -1, self.contact_ids.shape[0]

        def fail(msg: str) -> None:
            raise SnapshotError(f"{where}: {msg}")

        if self.ids.ndim != 1 or n == 0:
            fail(f"ids: expected a non-empty array of shape (n,), found {self.ids.shape}")
        uniq, counts = np.unique(self.ids, return_counts=True)
        if np.any(counts > 1):
            fail(f"ids: duplicate particle id {int(uniq[counts > 1][0])}")
        for name, shape, text in (
                ("positions", (n, 3), "(n, 3)"), ("radii", (n,), "(n,)"),
                ("displacements", (n, 3), "(n, 3)"), ("contact_ids", (m, 2), "(m, 2)"),
                ("contact_is_wall", (m,), "(m,)"), ("contact_forces", (m, 3), "(m, 3)"),
                ("contact_points", (m, 3), "(m, 3)"), ("branch_vectors", (m, 3), "(m, 3)"),
                ("box", (6,), "(6,)"), ("periodic", (3,), "(3,)")):
            found = getattr(self, name).shape
            if found != shape:
                fail(f"{name}: expected shape {text} with n = {n} particles, m = {m} contacts, "
                     f"found {found}")
        for name in ("positions", "radii", "displacements"):
            _check_finite(getattr(self, name), name, "particle id", self.ids, where)
        if np.any(self.radii <= 0):
            i = int(np.argmax(self.radii <= 0))
            fail(f"radii: non-positive radius {float(self.radii[i])!r} at particle id "
                 f"{self.ids[i]}")
        for name in ("contact_forces", "contact_points", "branch_vectors"):
            _check_finite(getattr(self, name), name, "contact", np.arange(m), where)
        if not np.all(np.isfinite(self.box)):
            fail(f"box contains a non-finite value: {self.box.tolist()}")
        lo, hi = self.box[0::2], self.box[1::2]
        if np.any(lo >= hi):
            k = int(np.argmax(lo >= hi))
            axis = "xyz"[k]
            fail(f"box: {axis}min {float(lo[k])!r} is not below {axis}max {float(hi[k])!r}")
        if self.wall_forces is not None:
            if self.wall_forces.shape != (6, 3):
                fail(f"wall_forces: expected shape (6, 3), found {self.wall_forces.shape}")
            _check_finite(self.wall_forces, "wall_forces", "wall", np.array(WALL_NAMES), where)
        self._validate_contacts(fail)
        if self.time is not None and not np.isfinite(self.time):
            fail(f"time is not finite: {self.time!r}")
        if self.timestep is not None and self.timestep < 0:
            fail(f"timestep is negative: {self.timestep}")
        try:
            json.dumps(self.meta)
        except (TypeError, ValueError) as exc:
            fail(f"meta is not JSON-serialisable: {exc}")
        return self

    def _validate_contacts(self, fail) -> None:
        wall = self.contact_is_wall
        first, second = self.contact_ids[:, 0], self.contact_ids[:, 1]
        for c in np.flatnonzero(~np.isin(first, self.ids)):
            fail(f"contact {c} names unknown particle id {int(first[c])} (first body)")
        inner = ~wall
        bad = np.flatnonzero(inner & ~np.isin(second, self.ids))
        if bad.size:
            c = bad[0]
            fail(f"contact {c} names unknown particle id {int(second[c])} (second body)")
        bad = np.flatnonzero(inner & (first == second))
        if bad.size:
            fail(f"contact {bad[0]} joins particle id {int(first[bad[0]])} to itself")
        bad = np.flatnonzero(wall & ((second < 0) | (second > 5)))
        if bad.size:
            c = bad[0]
            fail(f"contact {c}: wall index {int(second[c])} out of range 0..5 "
                 "(x-, x+, y-, y+, z-, z+)")
        bad = np.flatnonzero(wall & self.periodic[np.clip(second, 0, 5) // 2])
        if bad.size:
            c = bad[0]
            fail(f"contact {c} touches wall {WALL_NAMES[int(second[c])]} but that direction "
                 "is periodic")
        if self.num_contacts == 0:
            return
        # A gap wider than the larger radius is no contact: most likely an unshifted periodic
        # image or a branch vector with the wrong meaning.
        r1 = self.radii[self.rows_of(first, "contact")]
        r2 = np.where(wall, 0.0, self.radii[self.rows_of(np.where(wall, first, second))])
        length = np.linalg.norm(self.branch_vectors, axis=1)
        limit = np.where(wall, 2.0 * r1, r1 + r2 + np.maximum(r1, r2))
        bad = np.flatnonzero(length > limit)
        if bad.size:
            c = bad[0]
            kind = ("wall contact: expected contact point - particle centre" if wall[c] else
                    "periodic image not shifted?")
            fail(f"branch_vectors: contact {c} (ids {int(first[c])}, {int(second[c])}) has "
                 f"length {length[c]:.6g} m, more than {limit[c]:.6g} m ({kind})")
        arm = minimum_image(self.contact_points - self.positions[self.rows_of(first)], self)
        far = np.linalg.norm(arm, axis=1) > 2.0 * r1
        if np.any(far):
            c = int(np.argmax(far))
            fail(f"contact_points: contact {c} lies {np.linalg.norm(arm[c]):.6g} m from the "
                 f"centre of its first body id {int(first[c])} (radius {r1[c]:.6g} m)")


def _as_int(a: Any, name: str, where: str) -> np.ndarray:
    a = np.asarray(a)
    if a.size and not np.issubdtype(a.dtype, np.integer):
        if not np.issubdtype(a.dtype, np.number) or not np.all(np.isfinite(a)) \
                or np.any(a != np.round(a)):
            raise SnapshotError(f"{where}: {name} must hold integers, found dtype {a.dtype}")
    return a.astype(np.int64)


def _check_finite(a: np.ndarray, name: str, label: str, keys: np.ndarray, where: str) -> None:
    bad = ~np.isfinite(a)
    if np.any(bad):
        row = int(np.argmax(bad.reshape(a.shape[0], -1).any(axis=1)))
        value = a[row][~np.isfinite(a[row])].flat[0] if a.ndim > 1 else a[row]
        kind = "NaN" if np.isnan(value) else "inf"
        raise SnapshotError(f"{where}: {name} contain {kind} at {label} {keys[row]}")


def minimum_image(vectors: np.ndarray, snap: Snapshot) -> np.ndarray:
    """Shift ``vectors`` ``(..., 3)`` by whole box lengths to the shortest image, periodic axes only."""
    vectors = np.array(vectors, dtype=float)
    if np.any(snap.periodic):
        lengths = snap.lengths
        for k in np.flatnonzero(snap.periodic):
            vectors[..., k] -= lengths[k] * np.round(vectors[..., k] / lengths[k])
    return vectors


# -- files ---------------------------------------------------------------------------------
def save_snapshot(path: str | os.PathLike, snap: Snapshot, *, validate: bool = True) -> Path:
    """Write ``snap`` to ``path`` (``.npz``), atomically; return the path.

    The snapshot is validated first (unless ``validate=False``), so no malformed file is written.
    """
    path = Path(path)
    if validate:
        snap.validate()
    data: dict[str, np.ndarray] = {name: getattr(snap, name) for name in _ARRAY_FIELDS}
    data.update(
        format=np.array(FORMAT), format_version=np.array(FORMAT_VERSION, dtype=np.int64),
        stage=np.array(snap.stage, dtype=np.int64),
        time=np.array(np.nan if snap.time is None else snap.time),
        timestep=np.array(-1 if snap.timestep is None else snap.timestep, dtype=np.int64),
        meta=np.array(json.dumps(snap.meta)),
    )
    if snap.wall_forces is not None:
        data["wall_forces"] = snap.wall_forces
    atomic_write(path, lambda fh: save_npz(fh, data))
    return path


def load_snapshot(path: str | os.PathLike, *, validate: bool = True) -> Snapshot:
    """Read a snapshot file written by :func:`save_snapshot` (any version up to the current one).

    Raises :class:`SnapshotError` naming the file and the missing or malformed field.
    """
    path = Path(path)
    where = f"snapshot {path}"
    with open_npz(path, where, SnapshotError) as npz:
        keys = set(npz.files)
        if "format" not in keys:
            raise SnapshotError(f"{where}: not a granular-ms snapshot (no 'format' field)")
        fmt = npz.scalar("format", str)
        if fmt != FORMAT:
            raise SnapshotError(f"{where}: format is {fmt!r}, expected {FORMAT!r}")
        version = npz.scalar("format_version", int) if "format_version" in keys else None
        if version is None:
            raise SnapshotError(f"{where}: missing field 'format_version'")
        if version > FORMAT_VERSION or version < 1:
            raise SnapshotError(f"{where}: format_version {version} is not supported "
                                f"(this version reads 1..{FORMAT_VERSION})")
        required = set(_ARRAY_FIELDS) | {"stage", "time", "timestep", "meta"}
        missing = sorted(required - keys)
        if missing:
            raise SnapshotError(f"{where}: missing field {missing[0]!r}"
                                + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""))
        try:
            meta = json.loads(npz.scalar("meta", str))
        except json.JSONDecodeError as exc:
            raise SnapshotError(f"{where}: field 'meta' is not valid JSON ({exc})") from None
        time = npz.scalar("time", float)
        timestep = npz.scalar("timestep", int)
        fields = {name: npz[name] for name in _ARRAY_FIELDS}
        snap = Snapshot(
            stage=npz.scalar("stage", int), time=None if np.isnan(time) else time,
            timestep=None if timestep < 0 else timestep,
            wall_forces=npz["wall_forces"] if "wall_forces" in keys else None,
            meta=meta, source=str(path), **fields,
        )
    return snap.validate() if validate else snap


def snapshot_files(source: str | os.PathLike | Iterable[str | os.PathLike]) -> list[Path]:
    """Files of a sequence: a directory (its ``snapshot_*.npz``), a file, or a list of either."""
    items = [source] if isinstance(source, (str, os.PathLike)) else list(source)
    files: list[Path] = []
    for item in items:
        p = Path(item)
        if p.is_dir():
            found = sorted(p.glob("snapshot_*.npz"))
            if not found:
                raise SnapshotError(f"snapshot directory {p}: no snapshot_*.npz files")
            files.extend(found)
        elif p.is_file():
            files.append(p)
        else:
            raise SnapshotError(f"snapshot {p}: no such file or directory")
    if not files:
        raise SnapshotError("no snapshot files given")
    return files


def load_snapshots(source: str | os.PathLike | Iterable[str | os.PathLike]) -> list[Snapshot]:
    """Load a sequence (see :func:`snapshot_files`), sorted by stage; duplicate stages are errors."""
    snaps = sorted((load_snapshot(f) for f in snapshot_files(source)), key=lambda s: s.stage)
    for a, b in zip(snaps, snaps[1:]):
        if a.stage == b.stage:
            raise SnapshotError(f"stage {a.stage} appears twice: {a.source} and {b.source}")
    log.debug("loaded %d snapshots, stages %d..%d", len(snaps), snaps[0].stage, snaps[-1].stage)
    return snaps


def save_snapshots(directory: str | os.PathLike, snaps: Sequence[Snapshot]) -> list[Path]:
    """Write a sequence as ``directory/snapshot_NNNN.npz``; all are validated before any is written."""
    directory = Path(directory)
    stages = [s.stage for s in snaps]
    if len(set(stages)) != len(stages):
        raise SnapshotError(f"save_snapshots: duplicate stages in {sorted(stages)}")
    for s in snaps:
        s.validate()
    return [save_snapshot(directory / FILE_PATTERN.format(stage=s.stage), s, validate=False)
            for s in snaps]
