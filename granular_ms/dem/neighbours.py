"""Neighbour pairs from a cell list with a skin (numba).

The list holds every pair ``(i, j)``, ``i < j``, whose gap is below ``skin``; it stays valid until
some particle has moved more than ``skin / 2`` since the build. Pairs are sorted by the key
``(i, j)``, so that the tangential springs of the old list are carried to the new one by a
single merge of two sorted sequences (no dictionaries).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def _cell_grid(pos, radius, skin):
    """Cell grid over the particles' bounding box: (lo, width, nx, ny, nz)."""
    n = pos.shape[0]
    lo = np.empty(3)
    hi = np.empty(3)
    for a in range(3):
        lo[a] = pos[0, a]
        hi[a] = pos[0, a]
    rmax = 0.0
    for i in range(n):
        for a in range(3):
            x = pos[i, a]
            if x < lo[a]:
                lo[a] = x
            if x > hi[a]:
                hi[a] = x
        if radius[i] > rmax:
            rmax = radius[i]
    cs = 2.0 * rmax + skin
    # Cap the number of cells (a dilute gas in a large box) at a few per particle.
    nc = np.ones(3, dtype=np.int64)
    while True:
        total = 1
        for a in range(3):
            k = int((hi[a] - lo[a]) / cs)
            nc[a] = max(1, min(k, 2048))
            total *= nc[a]
        if total <= 4 * n + 64:
            break
        cs *= 1.25
    width = np.empty(3)
    for a in range(3):
        width[a] = max((hi[a] - lo[a]) / nc[a], cs)
    return lo, width, nc[0], nc[1], nc[2]


@njit(cache=True, error_model="numpy")
def _cell_of(x, lo, width, nc):
    c = int((x - lo) / width)
    if c < 0:
        return 0
    if c >= nc:
        return nc - 1
    return c


@njit(cache=True, error_model="numpy")
def _sweep(fill, pos, radius, skin, cell, start, members, nx, ny, nz, per_i, put, pair_i, pair_j):
    """One pass over the 27 neighbour cells of every particle: count (``fill`` False) or fill."""
    n = pos.shape[0]
    for i in range(n):
        c = cell[i]
        cz = c % nz
        cy = (c // nz) % ny
        cx = c // (nz * ny)
        xi0 = pos[i, 0]
        xi1 = pos[i, 1]
        xi2 = pos[i, 2]
        ri = radius[i] + skin
        for dx in range(-1, 2):
            ax = cx + dx
            if ax < 0 or ax >= nx:
                continue
            for dy in range(-1, 2):
                ay = cy + dy
                if ay < 0 or ay >= ny:
                    continue
                for dz in range(-1, 2):
                    az = cz + dz
                    if az < 0 or az >= nz:
                        continue
                    cc = (ax * ny + ay) * nz + az
                    for m in range(start[cc], start[cc + 1]):
                        j = members[m]
                        if j <= i:
                            continue
                        d0 = pos[j, 0] - xi0
                        d1 = pos[j, 1] - xi1
                        d2 = pos[j, 2] - xi2
                        cut = ri + radius[j]
                        if d0 * d0 + d1 * d1 + d2 * d2 < cut * cut:
                            if fill:
                                pair_i[put[i]] = i
                                pair_j[put[i]] = j
                                put[i] += 1
                            else:
                                per_i[i + 1] += 1


@njit(cache=True)
def bin_members(cell, count):
    """Particles grouped by bin: ``cell`` (n,) the bin of each particle, ``count`` (nbins + 1,)
    with ``count[c + 1]`` the particles in bin ``c``. Returns ``(start, members)``: bin ``c``
    holds ``members[start[c]:start[c + 1]]``, in index order."""
    start = np.cumsum(count)
    fill = start[:-1].copy()
    members = np.empty(cell.shape[0], dtype=np.int64)
    for i in range(cell.shape[0]):
        c = cell[i]
        members[fill[c]] = i
        fill[c] += 1
    return start, members


@njit(cache=True)
def sort_segments(offs, pair_j):
    """Sort each ``i``'s segment ``pair_j[offs[i]:offs[i + 1]]`` in place (segments are
    short: insertion sort)."""
    for i in range(offs.shape[0] - 1):
        a = offs[i]
        b = offs[i + 1]
        for k in range(a + 1, b):
            v = pair_j[k]
            m = k - 1
            while m >= a and pair_j[m] > v:
                pair_j[m + 1] = pair_j[m]
                m -= 1
            pair_j[m + 1] = v


@njit(cache=True)
def carry_springs(pair_i, pair_j, old_i, old_j, old_spring):
    """Tangential springs of the new sorted pair list (q, 3): the old list's where a pair
    persists, zero for a new pair (both lists sorted by ``(i, j)``)."""
    total = pair_i.shape[0]
    spring = np.zeros((total, 3))
    o = 0
    nold = old_i.shape[0]
    for p in range(total):
        ki = pair_i[p]
        kj = pair_j[p]
        while o < nold and (old_i[o] < ki or (old_i[o] == ki and old_j[o] < kj)):
            o += 1
        if o < nold and old_i[o] == ki and old_j[o] == kj:
            spring[p, 0] = old_spring[o, 0]
            spring[p, 1] = old_spring[o, 1]
            spring[p, 2] = old_spring[o, 2]
    return spring


@njit(cache=True, error_model="numpy")
def build_pairs(pos, radius, skin, old_i, old_j, old_spring):
    """Half neighbour list and carried springs.

    Parameters: ``pos`` (n, 3), ``radius`` (n,), ``skin`` (m), and the previous list
    ``old_i``, ``old_j`` (p,) int64 sorted by ``(i, j)`` with ``old_spring`` (p, 3).

    Returns ``(pair_i, pair_j, spring, pair_force)``: the new sorted list (q,), its springs
    (q, 3) copied from the old list where the pair persists and zero otherwise, and a zeroed
    (q, 3) force buffer.
    """
    n = pos.shape[0]
    lo, width, nx, ny, nz = _cell_grid(pos, radius, skin)
    ncell = nx * ny * nz
    cell = np.empty(n, dtype=np.int64)
    count = np.zeros(ncell + 1, dtype=np.int64)
    for i in range(n):
        cx = _cell_of(pos[i, 0], lo[0], width[0], nx)
        cy = _cell_of(pos[i, 1], lo[1], width[1], ny)
        cz = _cell_of(pos[i, 2], lo[2], width[2], nz)
        c = (cx * ny + cy) * nz + cz
        cell[i] = c
        count[c + 1] += 1
    start, members = bin_members(cell, count)

    # Two passes over the same loops: count pairs per i, then fill.
    per_i = np.zeros(n + 1, dtype=np.int64)
    dummy = np.empty(0, dtype=np.int64)
    _sweep(False, pos, radius, skin, cell, start, members, nx, ny, nz, per_i, dummy, dummy, dummy)
    offs = np.cumsum(per_i)
    total = offs[n]
    pair_i = np.empty(total, dtype=np.int64)
    pair_j = np.empty(total, dtype=np.int64)
    put = offs[:-1].copy()
    _sweep(True, pos, radius, skin, cell, start, members, nx, ny, nz, per_i, put, pair_i, pair_j)
    sort_segments(offs, pair_j)
    spring = carry_springs(pair_i, pair_j, old_i, old_j, old_spring)
    pair_force = np.zeros((pair_i.shape[0], 3))
    return pair_i, pair_j, spring, pair_force


def brute_force_pairs(pos: np.ndarray, radius: np.ndarray, skin: float) -> np.ndarray:
    """All pairs ``(i, j)``, ``i < j``, with gap below ``skin`` by an O(n²) search, shape (q, 2).

    A reference for tests of :func:`build_pairs`.
    """
    d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
    cut = radius[:, None] + radius[None, :] + skin
    i, j = np.nonzero(np.triu(d < cut, k=1))
    return np.stack([i, j], axis=1).astype(np.int64)


__all__ = ["bin_members", "brute_force_pairs", "build_pairs", "carry_springs", "sort_segments"]
