"""Manufactured snapshots whose averages are known exactly (test data, not part of the package).

- :func:`cubic_lattice` — a simple cubic lattice of equal spheres in a box of six walls,
  stretched affinely by ``diag(1 + e)`` and loaded by contact forces that give the average
  stress ``diag(s)`` exactly (also in the wall forces);
- :func:`random_packing` — non-overlapping polydisperse spheres placed at random in a box;
- :func:`affine_snapshot` — a later stage of any snapshot under ``u = H x`` (no contacts).
"""

from __future__ import annotations

import numpy as np

from granular_ms.micro.snapshot import Snapshot


def cubic_lattice(shape: tuple[int, int, int] = (4, 4, 4), radius: float = 1e-3, *,
                  stress: tuple[float, float, float] = (0.0, 0.0, 0.0),
                  stretch: tuple[float, float, float] = (0.0, 0.0, 0.0),
                  stage: int = 0, first_id: int = 1) -> Snapshot:
    """Simple cubic lattice of ``nx × ny × nz`` spheres of ``radius`` m between six walls.

    In the reference configuration the spheres touch (spacing ``2 r``) and the box is
    ``[0, 2 r n_x] × [0, 2 r n_y] × [0, 2 r n_z]``. The snapshot is the configuration stretched
    by ``diag(1 + stretch)`` (displacements ``u = diag(stretch) X``, box and walls moved with
    it). Every lattice bond and every particle–wall pair is a contact whose force makes the
    average stress ``diag(stress)`` Pa (tension positive) in the current configuration: a bond
    along axis ``a`` carries ``stress[a] × A_a`` with ``A_a`` the current cross-section per
    column. Particles are in equilibrium, so the wall forces give the same stress.
    """
    n = np.asarray(shape, dtype=np.int64)
    if n.shape != (3,) or np.any(n < 1):
        raise ValueError(f"shape must be three positive integers, found {shape}")
    stress = np.asarray(stress, dtype=float)
    e = np.asarray(stretch, dtype=float)
    spacing0 = 2.0 * radius
    spacing = spacing0 * (1.0 + e)
    grid = np.stack(np.meshgrid(*(np.arange(k) for k in n), indexing="ij"), axis=-1).reshape(-1, 3)
    ref = (grid + 0.5) * spacing0
    pos = (grid + 0.5) * spacing
    count = grid.shape[0]
    ids = first_id + np.arange(count, dtype=np.int64)
    index = np.arange(count).reshape(tuple(n))
    area = np.prod(spacing) / spacing  # cross-section per column, normal to each axis
    box = np.zeros(6)
    box[1::2] = n * spacing

    pairs, forces, points, branches, walls = [], [], [], [], []
    for a in range(3):
        unit = np.eye(3)[a]
        lo = np.take(index, np.arange(n[a] - 1), axis=a).reshape(-1)
        hi = np.take(index, np.arange(1, n[a]), axis=a).reshape(-1)
        f = stress[a] * area[a] * unit
        pairs.append(np.stack([ids[lo], ids[hi]], axis=1))
        forces.append(np.tile(f, (lo.size, 1)))
        points.append(pos[lo] + 0.5 * spacing[a] * unit)
        branches.append(np.tile(spacing[a] * unit, (lo.size, 1)))
        walls.append(np.zeros(lo.size, bool))
        for side, layer in ((0, 0), (1, n[a] - 1)):
            rows = np.take(index, [layer], axis=a).reshape(-1)
            sign = -1.0 if side == 0 else 1.0
            arm = sign * 0.5 * spacing[a] * unit
            pairs.append(np.stack([ids[rows], np.full(rows.size, 2 * a + side)], axis=1))
            forces.append(np.tile(sign * f, (rows.size, 1)))
            points.append(pos[rows] + arm)
            branches.append(np.tile(arm, (rows.size, 1)))
            walls.append(np.ones(rows.size, bool))
    wall_forces = np.zeros((6, 3))
    face = np.prod(box[1::2]) / box[1::2]
    for a in range(3):
        wall_forces[2 * a, a] = stress[a] * face[a]
        wall_forces[2 * a + 1, a] = -stress[a] * face[a]
    return Snapshot(
        stage=stage, ids=ids, positions=pos, radii=np.full(count, radius),
        displacements=pos - ref, box=box, contact_ids=np.concatenate(pairs),
        contact_is_wall=np.concatenate(walls), contact_forces=np.concatenate(forces),
        contact_points=np.concatenate(points), branch_vectors=np.concatenate(branches),
        wall_forces=wall_forces,
        meta={"source": "tests/synthetic_snapshots.py: cubic_lattice", "stress": stress.tolist(),
              "stretch": e.tolist()},
    )


def random_packing(count: int = 200, box: tuple[float, ...] = (0, 1, 0, 1, 0, 1), *,
                   radius: tuple[float, float] = (0.02, 0.04), seed: int = 0,
                   max_tries: int = 200_000) -> Snapshot:
    """``count`` non-overlapping spheres with radii uniform in ``radius``, placed at random.

    Random sequential addition inside ``box`` (walls included: no sphere crosses them).
    Displacements are zero and there are no contacts. Deterministic for a given ``seed``.
    """
    rng = np.random.default_rng(seed)
    box = np.asarray(box, dtype=float)
    lo, hi = box[0::2], box[1::2]
    radii = np.sort(rng.uniform(*radius, size=count))[::-1]
    pos = np.empty((count, 3))
    placed = 0
    for _ in range(max_tries):
        if placed == count:
            break
        r = radii[placed]
        x = rng.uniform(lo + r, hi - r)
        if placed == 0 or np.all(np.linalg.norm(pos[:placed] - x, axis=1) >= radii[:placed] + r):
            pos[placed] = x
            placed += 1
    if placed < count:
        raise ValueError(f"random_packing: placed only {placed} of {count} spheres in "
                         f"{max_tries} tries; use a bigger box or smaller radii")
    return Snapshot(stage=0, ids=np.arange(count, dtype=np.int64), positions=pos, radii=radii,
                    displacements=np.zeros((count, 3)), box=box,
                    meta={"source": "tests/synthetic_snapshots.py: random_packing", "seed": seed})


def affine_snapshot(reference: Snapshot, gradient: np.ndarray, stage: int) -> Snapshot:
    """``reference`` displaced by ``u = H x`` (``gradient`` H ``(3, 3)``), without contacts.

    Positions become ``x + H x`` and ``displacements`` gain ``H x`` (``x`` the reference
    positions), so the displacement relative to ``reference`` is exactly affine; the box
    is the bounding box of the new positions grown by the largest radius.
    """
    h = np.asarray(gradient, dtype=float)
    x = reference.positions
    u = x @ h.T
    pos = x + u
    r = float(np.max(reference.radii))
    box = np.ravel(np.column_stack([pos.min(axis=0) - r, pos.max(axis=0) + r]))
    return Snapshot(stage=stage, ids=reference.ids.copy(), positions=pos,
                    radii=reference.radii.copy(), displacements=reference.displacements + u, box=box,
                    meta={**reference.meta, "affine_gradient": h.tolist()})
