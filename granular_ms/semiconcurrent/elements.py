"""Quadrature points grouped into elements, with ids independent of the mesh partition.

A grain cell belongs to an element, and its seed and its place in the farm follow from the
element's id, so the id must be the same whatever the number of ranks: it is the rank of the
element's centre in the lexicographic order (x, then y, then z) of all centres, each rounded to
a grid of :data:`KEY_RESOLUTION` × the domain's size so that the last bits of a centre computed
on another partition do not matter.

What drives an element's cell is rounded likewise (:func:`on_grid`): the continuum's solution
differs between rank counts, and between two runs on several ranks (the parallel direct
solve's order of operations), in its last bits, and a packing of grains is chaotic, so a
difference of 1e-16 in its drive grows to per cent in μ and β within a few steps. On a grid of
2^-:data:`DRIVE_BITS` of the drive's magnitude the cells get the same drive on any partition,
bar a round-off that falls on a grid point's boundary (a chance of the order of 1e-7 per value
for the parallel solve's 1e-12).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Relative size of the grid centres are rounded to before they are compared.
KEY_RESOLUTION = 1e-9

#: A cell's drive (its element's strain increment, its mean stress) is rounded to
#: 2^-DRIVE_BITS (1.5e-5) of its largest component: far below what a grain cell resolves.
DRIVE_BITS = 16


@dataclass(frozen=True)
class Elements:
    """The elements of this rank's points.

    Attributes:
        ids: global id of each local element, ``(m,)``, sorted.
        of_point: index into ``ids`` of each point's element, ``(n,)``.
        centres: centre of each local element, ``(m, 3)``, m.
        count: number of elements on all ranks.
    """

    ids: np.ndarray
    of_point: np.ndarray
    centres: np.ndarray
    count: int

    def mean(self, values: np.ndarray) -> np.ndarray:
        """Mean of per-point ``values`` (``(n, ...)``) over each local element, ``(m, ...)``."""
        values = np.asarray(values, dtype=float)
        sums = np.zeros((len(self.ids), *values.shape[1:]))
        np.add.at(sums, self.of_point, values)
        counts = np.bincount(self.of_point, minlength=len(self.ids)).reshape(-1, *([1] * (values.ndim - 1)))
        return sums / counts

    def spread(self, per_element: np.ndarray) -> np.ndarray:
        """Per-element values given to each point, ``(n, ...)``."""
        return np.asarray(per_element)[self.of_point]


def on_grid(values: np.ndarray, bits: int = DRIVE_BITS) -> np.ndarray:
    """Each row of ``values`` (``(m, k)``; ``(m,)``: a scalar per row) rounded to a multiple of
    the power of two 2^(e − ``bits``), 2^e the power of two at or above the row's largest
    magnitude (zero rows stay zero). Powers of two scale exactly, so equal inputs give equal
    outputs and inputs a few ulps apart almost always do."""
    values = np.asarray(values, dtype=float)
    rows = values.reshape(len(values), -1)
    largest = np.max(np.abs(rows), axis=1) if rows.size else np.zeros(len(values))
    _, exponent = np.frexp(largest)  # largest = f · 2^exponent, 0.5 <= f < 1
    step = np.ldexp(1.0, exponent - int(bits))[:, None]
    rounded = np.where(largest[:, None] > 0, np.rint(rows / step) * step, rows)
    return rounded.reshape(values.shape)


def keys(centres: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Integer keys of ``centres`` (``(m, 3)``, m) on the rounding grid of the domain ``bounds``."""
    bounds = np.asarray(bounds, dtype=float)
    size = float(np.max(bounds[1] - bounds[0])) or 1.0
    return np.rint((np.asarray(centres, dtype=float) - bounds[0]) / (KEY_RESOLUTION * size)).astype(np.int64)


def group(cell_centres: np.ndarray, bounds: np.ndarray, comm=None) -> Elements:
    """Group points by their element's centre and number the elements globally (collective)."""
    local_keys, first, of_point = np.unique(keys(cell_centres, bounds), axis=0, return_index=True,
                                            return_inverse=True)
    of_point = np.asarray(of_point).reshape(-1)
    all_keys = local_keys if comm is None or comm.size == 1 else np.concatenate(comm.allgather(local_keys))
    all_keys = np.unique(all_keys.reshape(-1, 3), axis=0)
    # np.unique(axis=0) sorts lexicographically: the id is the position among all elements
    ids = _positions(all_keys, local_keys)
    order = np.argsort(ids, kind="stable")
    remap = np.empty_like(order)
    remap[order] = np.arange(len(order))
    centres = np.asarray(cell_centres, dtype=float)[first]
    return Elements(ids[order], remap[of_point], centres[order], len(all_keys))


def _positions(sorted_keys: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """Row index in ``sorted_keys`` (unique rows) of each row of ``wanted``."""
    index = {tuple(k): i for i, k in enumerate(sorted_keys.tolist())}
    return np.array([index[tuple(k)] for k in wanted.reshape(-1, 3).tolist()], dtype=np.int64)
