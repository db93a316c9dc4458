"""Unit cells: a partition of the particles into regions, fixed at the reference stage.

Three ways to build one (all from the reference :class:`~granular_ms.micro.snapshot.Snapshot`):

- :func:`octants` — the sample's eight octants (Andrade et al. 2011), split at the box centre;
- :func:`grid_cells` — an ``nx × ny × nz`` grid over the box;
- :func:`label_cells` — user labels per particle id (e.g. "band" / "outside").

A particle belongs to the cell that holds its centre at the reference stage and stays there.
Cell ``k`` of a grid is ``ix + nx * (iy + ny * iz)`` (x fastest, then y, then z), the order of
:func:`granular_ms.continuum.meshes.grid_cells`. Each cell has a volume *fraction* of the
sample: the average stress of a cell at a stage uses the volume ``fraction × box volume`` of that
stage (grid cells: their share of the box; labelled cells: their share of the solid volume,
i.e. uniform porosity), so that the volume-weighted cell stresses add up to the sample stress.
"""

from __future__ import annotations

import dataclasses
import logging
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from granular_ms.errors import InputError
from granular_ms.micro.snapshot import Snapshot

log = logging.getLogger(__name__)


class CellError(InputError):
    """A unit cell is empty, degenerate or badly specified; the message names the cell."""


@dataclasses.dataclass(frozen=True, eq=False)
class UnitCells:
    """Particles grouped into ``k`` cells.

    Attributes:
        names: ``(k,)`` cell names (``"x-y+z-"`` for octants, ``"grid 0,1,0"``, or the label).
        ids: ``(n,)`` int64 particle ids that belong to some cell.
        labels: ``(n,)`` int64 cell index of each of ``ids``.
        fractions: ``(k,)`` volume fraction of each cell in the sample (sum 1 when every
            particle is assigned).
        reference_stage: stage at which membership was fixed.
        kind: ``"octants"``, ``"grid"`` or ``"labels"``.
        bounds: ``(k, 6)`` reference box of each grid cell (xmin, xmax, ...), m; None for labels.
    """

    names: tuple[str, ...]
    ids: np.ndarray
    labels: np.ndarray
    fractions: np.ndarray
    reference_stage: int
    kind: str
    bounds: np.ndarray | None = None

    def __post_init__(self) -> None:
        counts = self.counts
        for k, c in enumerate(counts):
            if c == 0:
                raise CellError(f"{self.describe(k)} is empty: no particle centre lies in it at "
                                f"the reference stage {self.reference_stage}")

    def __len__(self) -> int:
        return len(self.names)

    @property
    def counts(self) -> np.ndarray:
        """Particle count of each cell, ``(k,)``."""
        return np.bincount(self.labels, minlength=len(self.names))

    def members(self, k: int) -> np.ndarray:
        """Particle ids of cell ``k``."""
        return self.ids[self.labels == k]

    def describe(self, k: int) -> str:
        """Human-readable name, e.g. ``"cell 3 (x+y+z-)"``, with its bounds for grid cells."""
        text = f"cell {k} ({self.names[k]})"
        if self.bounds is not None:
            b = self.bounds[k]
            text += (f" [x {b[0]:.4g}..{b[1]:.4g}, y {b[2]:.4g}..{b[3]:.4g}, "
                     f"z {b[4]:.4g}..{b[5]:.4g} m]")
        return text

    def info(self, k: int) -> dict:
        """JSON-serialisable description of cell ``k``."""
        out = {"index": k, "name": self.names[k], "kind": self.kind,
               "particles": int(self.counts[k]), "volume_fraction": float(self.fractions[k]),
               "reference_stage": self.reference_stage}
        if self.bounds is not None:
            out["reference_bounds"] = [float(v) for v in self.bounds[k]]
        return out


def grid_cells(reference: Snapshot, nx: int, ny: int, nz: int, *,
               kind: str = "grid") -> UnitCells:
    """An ``nx × ny × nz`` grid of equal boxes over the reference ``box``, x fastest.

    Particles whose centres lie outside the box (they should not) go to the nearest cell and are
    counted in a warning.
    """
    shape = np.array([nx, ny, nz])
    if shape.dtype.kind not in "iu" or np.any(shape < 1):
        raise CellError(f"grid of cells: expected three positive integers, found {nx, ny, nz}")
    lo, lengths = reference.box[0::2], reference.lengths
    rel = (reference.positions - lo) / lengths
    outside = np.any((rel < 0) | (rel > 1), axis=1)
    if np.any(outside):
        log.warning("%s: %d particle centres lie outside the box %s; assigned to the nearest cell",
                    reference.where, int(outside.sum()), reference.box.tolist())
    idx = np.clip(np.floor(rel * shape).astype(np.int64), 0, shape - 1)
    labels = idx[:, 0] + nx * (idx[:, 1] + ny * idx[:, 2])
    names, bounds = [], []
    for iz in range(nz):
        for iy in range(ny):
            for ix in range(nx):
                i = np.array([ix, iy, iz])
                a, b = lo + lengths * i / shape, lo + lengths * (i + 1) / shape
                bounds.append([a[0], b[0], a[1], b[1], a[2], b[2]])
                names.append("".join(f"{'xyz'[d]}{'-+'[i[d]]}" for d in range(3))
                             if kind == "octants" else f"grid {ix},{iy},{iz}")
    n_cells = nx * ny * nz
    return UnitCells(
        names=tuple(names), ids=reference.ids.copy(), labels=labels,
        fractions=np.full(n_cells, 1.0 / n_cells), reference_stage=reference.stage, kind=kind,
        bounds=np.array(bounds),
    )


def octants(reference: Snapshot) -> UnitCells:
    """The sample's eight octants, split at the centre of the reference box."""
    return grid_cells(reference, 2, 2, 2, kind="octants")


def label_cells(reference: Snapshot, labels: Mapping[int, object] | tuple[np.ndarray, np.ndarray],
                *, fractions: np.ndarray | None = None) -> UnitCells:
    """Cells from user labels: a mapping ``id → label`` or a pair of arrays ``(ids, labels)``.

    Particles without a label belong to no cell. Cells are ordered by label (numerically when all
    labels are integers). ``fractions`` defaults to each cell's share of the solid volume
    ``Σ r³`` of the reference particles.
    """
    if isinstance(labels, Mapping):
        ids = np.fromiter((int(i) for i in labels.keys()), dtype=np.int64, count=len(labels))
        values = list(labels.values())
    else:
        ids = np.asarray(labels[0], dtype=np.int64)
        values = list(labels[1])
    if len(values) != len(ids):
        raise CellError(f"labels: {len(ids)} ids but {len(values)} labels")
    uniq_ids, counts = np.unique(ids, return_counts=True)
    if np.any(counts > 1):
        raise CellError(f"labels: particle id {int(uniq_ids[counts > 1][0])} is labelled twice")
    known = np.isin(ids, reference.ids)
    if not np.all(known):
        raise CellError(f"labels: particle id {int(ids[~known][0])} is not in the reference "
                        f"snapshot (stage {reference.stage})")
    text = [str(v) for v in values]
    try:
        names = sorted(set(text), key=lambda s: int(s))
    except ValueError:
        names = sorted(set(text))
    index = {name: k for k, name in enumerate(names)}
    cell_of = np.array([index[t] for t in text], dtype=np.int64)
    unassigned = reference.num_particles - len(ids)
    if unassigned:
        log.info("labels: %d of %d particles belong to no cell", unassigned,
                 reference.num_particles)
    if fractions is None:
        solid = reference.radii ** 3
        cell_solid = np.bincount(cell_of, weights=solid[reference.rows_of(ids)],
                                 minlength=len(names))
        fractions = cell_solid / solid.sum()
    else:
        fractions = np.asarray(fractions, dtype=float)
        if fractions.shape != (len(names),):
            raise CellError(f"labels: fractions must have shape ({len(names)},), "
                            f"found {fractions.shape}")
    return UnitCells(names=tuple(names), ids=ids, labels=cell_of, fractions=fractions,
                     reference_stage=reference.stage, kind="labels")


def read_labels(path: str | os.PathLike) -> dict[int, str]:
    """Read ``id label`` pairs (comma or whitespace separated, ``#`` comments, optional header)."""
    path = Path(path)
    out: dict[int, str] = {}
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise CellError(f"labels file {path}: {exc.strerror}") from None
    for lineno, line in enumerate(lines, start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.replace(",", " ").split()
        if len(parts) != 2:
            raise CellError(f"labels file {path} line {lineno}: expected 'id label', "
                            f"found {line!r}")
        try:
            pid = int(parts[0])
        except ValueError:
            if not out:  # a header line
                continue
            raise CellError(f"labels file {path} line {lineno}: particle id {parts[0]!r} is "
                            "not an integer") from None
        if pid in out:
            raise CellError(f"labels file {path} line {lineno}: particle id {pid} labelled twice")
        out[pid] = parts[1]
    if not out:
        raise CellError(f"labels file {path}: no labels")
    return out


def cells_from_spec(spec: str, reference: Snapshot) -> UnitCells:
    """Build cells from a command-line spec: ``octants``, ``grid:NX,NY,NZ`` or ``labels:FILE``."""
    kind, _, arg = spec.partition(":")
    if kind == "octants" and not arg:
        return octants(reference)
    if kind == "grid":
        try:
            nx, ny, nz = (int(v) for v in arg.split(","))
        except ValueError:
            raise CellError(f"cells spec {spec!r}: expected grid:NX,NY,NZ with three positive "
                            "integers, e.g. grid:2,2,4") from None
        return grid_cells(reference, nx, ny, nz)
    if kind == "labels" and arg:
        return label_cells(reference, read_labels(arg))
    raise CellError(f"cells spec {spec!r}: expected 'octants', 'grid:NX,NY,NZ' or "
                    "'labels:FILE'")
