"""A PIV field made of regions: each quadrature point takes μ, β from its region's history.

:class:`CellPIVField` holds one :class:`~granular_ms.pivs.PivHistory` per region (a unit cell
of a DEM sample, a DIC cell, a shear band) and a *region map*, a callable
``region_of(query) -> (n,) int`` that says which region each point belongs to. μ(γ) and β(γ)
are looked up on each region's own γ axis (:meth:`PivHistory.mu_at`, :meth:`PivHistory.beta_at`)
with the local γ of the point or the global γ, as ``drive`` says.

Region maps (plain callables; these are the built-in ones):

- :class:`GridMap` — "the unit cell containing the point": the FE box (``query.bounds``) is cut
  into the same ``nx × ny × nz`` grid as the grain-scale sample, and a point belongs to the grid
  cell that holds its element's centre (``by="cell_centre"``, the default, so that an element
  never straddles two regions) or the point itself (``by="point"``). Cell ``k`` is
  ``ix + nx * (iy + ny * iz)``, the numbering of :func:`granular_ms.micro.cells.grid_cells`;
  octants are the ``2 × 2 × 2`` grid.
- :class:`NearestCentreMap` — the region whose centre is nearest, the centres given in the
  grain-scale sample's frame and scaled onto the FE box (or taken as they are).
- :class:`ElementSetMap` — element sets: lists of element centres per region (elements are keyed
  by coordinates, not by a local numbering, so the map works on any number of ranks).

No dolfinx here: the continuum calls the field with a :class:`~granular_ms.providers.base.PointQuery`.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from granular_ms.pivs import PivHistory
from granular_ms.providers.base import Drive, PointQuery, driving_gamma

log = logging.getLogger(__name__)

RegionMap = Callable[[PointQuery], np.ndarray]
MAPPINGS = ("cell", "nearest", "sets")


def _fe_box(query: PointQuery) -> tuple[np.ndarray, np.ndarray]:
    b = np.asarray(query.bounds, dtype=float)
    lo, hi = b[0], b[1]
    if np.any(hi <= lo):
        raise ValueError(f"PIV field: the FE bounding box {b.tolist()} is degenerate")
    return lo, hi


@dataclasses.dataclass(frozen=True)
class GridMap:
    """Region = the cell of an ``nx × ny × nz`` grid over the FE box that holds the point."""

    shape: tuple[int, int, int] = (2, 2, 2)
    by: str = "cell_centre"

    def __post_init__(self):
        if len(self.shape) != 3 or any(int(s) < 1 for s in self.shape):
            raise ValueError(f"grid map: shape must be three positive integers, found {self.shape}")
        if self.by not in ("cell_centre", "point"):
            raise ValueError(f"grid map: by must be 'cell_centre' or 'point', found {self.by!r}")

    def __call__(self, query: PointQuery) -> np.ndarray:
        lo, hi = _fe_box(query)
        x = np.asarray(query.cell_centres if self.by == "cell_centre" else query.points, float)
        shape = np.array(self.shape, dtype=np.int64)
        idx = np.clip(np.floor((x - lo) / (hi - lo) * shape).astype(np.int64), 0, shape - 1)
        return idx[:, 0] + shape[0] * (idx[:, 1] + shape[1] * idx[:, 2])


@dataclasses.dataclass(frozen=True)
class NearestCentreMap:
    """Region = the one whose centre is nearest to the element centre.

    ``centres`` ``(k, 3)``; with ``sample_box`` (xmin, xmax, ymin, ymax, zmin, zmax of the
    grain-scale sample) they are scaled onto the FE box first, otherwise taken in FE coordinates.
    """

    centres: np.ndarray
    sample_box: np.ndarray | None = None

    def __call__(self, query: PointQuery) -> np.ndarray:
        c = np.asarray(self.centres, dtype=float).reshape(-1, 3)
        if self.sample_box is not None:
            s = np.asarray(self.sample_box, dtype=float).reshape(3, 2)
            lo, hi = _fe_box(query)
            c = lo + (c - s[:, 0]) / (s[:, 1] - s[:, 0]) * (hi - lo)
        x = np.asarray(query.cell_centres, dtype=float)
        d2 = ((x[:, None, :] - c[None, :, :]) ** 2).sum(axis=2)
        return np.argmin(d2, axis=1).astype(np.int64)


@dataclasses.dataclass(frozen=True)
class ElementSetMap:
    """Region = the element set that lists the element's centre (within ``tolerance``, m).

    ``sets`` maps a region index to the ``(m, 3)`` centres of its elements. Elements in no set
    get ``default`` (an error when None).
    """

    sets: Mapping[int, np.ndarray]
    tolerance: float = 1e-9
    default: int | None = None

    def __call__(self, query: PointQuery) -> np.ndarray:
        x = np.asarray(query.cell_centres, dtype=float)
        out = np.full(len(x), -1, dtype=np.int64)
        for region, centres in self.sets.items():
            c = np.asarray(centres, dtype=float).reshape(-1, 3)
            if not len(c):
                continue
            d = np.sqrt(((x[:, None, :] - c[None, :, :]) ** 2).sum(axis=2)).min(axis=1)
            hit = d <= self.tolerance
            clash = hit & (out >= 0) & (out != int(region))
            if np.any(clash):
                raise ValueError(f"element sets: the element centred at {x[clash][0].tolist()} is "
                                 f"in set {int(out[clash][0])} and in set {int(region)}")
            out[hit] = int(region)
        missing = out < 0
        if np.any(missing):
            if self.default is None:
                raise ValueError(f"element sets: the element centred at {x[missing][0].tolist()} "
                                 f"is in no set ({int(missing.sum())} points without a set); "
                                 "give a default region")
            out[missing] = self.default
        return out


@dataclasses.dataclass(eq=False)
class CellPIVField:
    """μ, β per point from the history of the point's region.

    Args:
        histories: one history per region, in region order (region ``k`` ↔ ``histories[k]``).
        region_of: the region map, ``(query) -> (n,)`` region indices.
        drive: ``"local"`` (γ of the point) or ``"global"`` (γ of the sample).
        names: region names for messages (default: the histories' regions).
    """

    histories: Sequence[PivHistory]
    region_of: RegionMap
    drive: Drive = "local"
    names: Sequence[str] | None = None
    meta: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        self.histories = list(self.histories)
        if not self.histories:
            raise ValueError("cell PIV field: no region histories")
        if self.drive not in ("local", "global"):
            raise ValueError(f"cell PIV field: drive must be 'local' or 'global', found {self.drive!r}")
        if self.names is None:
            self.names = [h.region for h in self.histories]

    @property
    def num_regions(self) -> int:
        return len(self.histories)

    def regions(self, query: PointQuery) -> np.ndarray:
        """Region index of every point ``(n,)``, checked against the number of regions."""
        region = np.asarray(self.region_of(query), dtype=np.int64).reshape(-1)
        if region.shape != (len(query.points),):
            raise ValueError(f"cell PIV field: the region map returned shape {region.shape}, "
                             f"expected ({len(query.points)},)")
        bad = (region < 0) | (region >= self.num_regions)
        if np.any(bad):
            raise ValueError(f"cell PIV field: region {int(region[bad][0])} out of range "
                             f"0..{self.num_regions - 1}")
        return region

    def __call__(self, query: PointQuery) -> tuple[np.ndarray, np.ndarray]:
        gamma = driving_gamma(self, query)
        region = self.regions(query)
        mu = np.empty(len(gamma))
        beta = np.empty(len(gamma))
        for k in np.unique(region):
            sel = region == k
            h = self.histories[k]
            mu[sel] = h.mu_at(gamma[sel])
            beta[sel] = h.beta_at(gamma[sel])
        return mu, beta


def grid_shape(cells) -> tuple[int, int, int]:
    """``(nx, ny, nz)`` of grid/octant :class:`~granular_ms.micro.cells.UnitCells` (from bounds)."""
    if cells.bounds is None:
        raise ValueError(f"unit cells of kind {cells.kind!r} are no grid: use mapping 'nearest' "
                         "or 'sets'")
    b = np.asarray(cells.bounds)
    shape = tuple(len(np.unique(np.round(b[:, 2 * a] / (b[:, 2 * a + 1] - b[:, 2 * a]).max(), 9)))
                  for a in range(3))
    if int(np.prod(shape)) != len(cells):
        raise ValueError(f"unit cells: {len(cells)} cells do not form a grid {shape}")
    return shape  # type: ignore[return-value]


def field_from_histories(up, *, mapping: str = "cell", drive: Drive = "local",
                         by: str = "cell_centre", sets: Mapping | None = None,
                         source: str = "") -> CellPIVField:
    """The :class:`CellPIVField` of the unit-cell histories ``up`` (a
    :class:`~granular_ms.micro.upscale.CellHistories`), with the region map ``mapping``:
    ``"cell"`` (:class:`GridMap` of the cells' grid), ``"nearest"`` (:class:`NearestCentreMap`
    on the reference centres of the cells' particles, scaled from the sample's box onto the FE
    box) or ``"sets"`` (:class:`ElementSetMap`; ``sets`` maps a cell index or name to a list of
    element centres).
    """
    if mapping not in MAPPINGS:
        raise ValueError(f"provider {source!r}: mapping must be one of {MAPPINGS}, found {mapping!r}")
    unit_cells, ref = up.cells, up.reference
    if mapping == "cell":
        region_of: RegionMap = GridMap(grid_shape(unit_cells), by=by)
    elif mapping == "nearest":
        rows = [ref.rows_of(unit_cells.members(k)) for k in range(len(unit_cells))]
        centres = np.array([ref.positions[r].mean(axis=0) for r in rows])
        region_of = NearestCentreMap(centres, ref.box)
    else:
        if not sets:
            raise ValueError(f"provider {source!r}: mapping 'sets' needs 'sets', a table of "
                             "element centres per cell")
        index = {name: k for k, name in enumerate(unit_cells.names)}
        parsed = {}
        for key, centres in sets.items():
            k = int(key) if str(key).lstrip("-").isdigit() else index.get(str(key))
            if k is None or not 0 <= k < len(unit_cells):
                raise ValueError(f"provider {source!r}: element set {key!r} names no cell "
                                 f"(cells 0..{len(unit_cells) - 1}: {', '.join(unit_cells.names)})")
            parsed[k] = np.asarray(centres, dtype=float).reshape(-1, 3)
        region_of = ElementSetMap(parsed)
    regions = up.regions
    for k, h in enumerate(regions):
        log.info("%s %s: %d stages, gamma %.4g..%.4g, mu %.4g..%.4g", source, unit_cells.describe(k),
                 h.num_stages, h.gamma[0], h.gamma[-1], np.nanmin(h.mu), np.nanmax(h.mu))
    return CellPIVField(regions, region_of, drive=drive, names=list(unit_cells.names),
                        meta={"source": source, "cells": up.options.cells, "mapping": mapping,
                              "global": up.global_history})


def field_from_snapshots(snapshots, *, mapping: str = "cell", drive: Drive = "local",
                         by: str = "cell_centre", sets: Mapping | None = None, source: str = "",
                         **options) -> CellPIVField:
    """The grain-scale pipeline of the ``dem`` and ``liggghts`` providers: snapshots → unit-cell
    histories (:func:`granular_ms.micro.upscale.cell_histories`, ``options`` are the fields of
    its :class:`~granular_ms.micro.upscale.UpscaleOptions`) → :func:`field_from_histories`."""
    from granular_ms.micro.upscale import UpscaleOptions, cell_histories

    up = cell_histories(snapshots, UpscaleOptions(**options))
    return field_from_histories(up, mapping=mapping, drive=drive,
                                by=by, sets=sets, source=source)


__all__ = ["CellPIVField", "ElementSetMap", "GridMap", "MAPPINGS", "NearestCentreMap",
           "RegionMap", "field_from_histories", "field_from_snapshots", "grid_shape"]
