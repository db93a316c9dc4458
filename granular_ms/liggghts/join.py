"""Atom frames + contact frames of the same timesteps → grain-scale snapshots.

For every dumped timestep (sorted; stage ``k`` is the ``k``-th of them, ``timestep`` the
LIGGGHTS step; particle rows sorted by id) the particles of the atom dumps and the contacts of the local dumps are joined
by particle id:

- ``positions`` wrapped into the box on periodic axes; ``displacements`` are unwrapped motion
  since the first timestep (from ``xu`` or image flags; without them, periodic axes are unwrapped
  by the minimum image from one dumped timestep to the next, which assumes less than half a box
  length of motion in between);
- ``branch_vectors`` centre of the second − centre of the first particle, minimum image;
- ``contact_points`` from ``contactPoint`` if dumped; otherwise on the line of centres at
  ``r1 − δ/2`` from the first centre (δ the overlap, dumped or ``r1 + r2 − |d|``);
- a pair listed twice at a timestep (in either order) is kept once, when both agree.

**Wall contacts.** ``compute pair/gran/local`` reports particle–particle contacts only, so the
snapshots have no wall contacts and no wall forces. In a periodic cell nothing is lost. Where an
axis has walls, the average stresses are those of the particle contacts: the sample stress
misses the wall-contact term ``(1/V) Σ f ⊗ (x_c − x_p)`` of the particles touching the walls
(of relative order d50 / L, and exactly the difference from the wall force / area), and unit
cells next to a wall miss their wall forces. The reader says so in a warning and in each
snapshot's ``meta["wall_contacts"]``.

Units: LIGGGHTS' ``units si`` (default) or ``units cgs`` (cm, dyne), converted to SI.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterable

import numpy as np

from granular_ms.liggghts.atoms import AtomFrame, atom_frame
from granular_ms.liggghts.errors import (
    CountMismatchError, DumpFormatError, TimestepMismatchError, UnknownIdError)
from granular_ms.liggghts.files import expand, grouped_frames
from granular_ms.liggghts.frames import Rows
from granular_ms.liggghts.local import ColumnMap, ContactFrame, contact_frame, parse_columns
from granular_ms.micro.snapshot import Snapshot

log = logging.getLogger(__name__)

#: LIGGGHTS unit styles read: length and force factors to SI.
UNITS = {"si": (1.0, 1.0), "cgs": (1e-2, 1e-5)}

Patterns = str | os.PathLike | Iterable[str | os.PathLike]


def read_atoms(patterns: Patterns) -> dict[int, AtomFrame]:
    """Timestep → :class:`AtomFrame` of every timestep in the atom dumps."""
    groups = grouped_frames(expand(patterns, "atom dump"), "atoms")
    return {ts: atom_frame([f for f, _ in pieces]) for ts, pieces in groups.items()}


def read_contacts(patterns: Patterns, columns: ColumnMap | str | None = None
                  ) -> dict[int, ContactFrame]:
    """Timestep → :class:`ContactFrame` of every timestep in the local dumps."""
    cmap = parse_columns(columns) if not isinstance(columns, ColumnMap) else columns
    groups = grouped_frames(expand(patterns, "local dump"), "entries")
    out = {}
    for ts, pieces in groups.items():
        header = pieces[0][0]
        blocks = []
        for frame, source in pieces:
            if frame.columns != header.columns:
                raise CountMismatchError(
                    f"the columns of {header.path} line {header.columns_line} "
                    f"({' '.join(header.columns)})", " ".join(frame.columns), frame.path,
                    frame.columns_line, hint=f"both are timestep {ts}")
            if isinstance(source, Rows):
                data = source.parse(frame.columns, f"ITEM: ENTRIES of {frame.path} line "
                                                   f"{frame.columns_line}")
                blocks.append((data, source.path, source.first_line))
            else:
                blocks.append((source.data, source.path, source.columns_line + 1))
        out[ts] = contact_frame(ts, blocks, header.columns, header.columns_line, header.path,
                                cmap)
    return out


def _check_timesteps(atoms: dict[int, AtomFrame], contacts: dict[int, ContactFrame]) -> None:
    only_atoms = sorted(set(atoms) - set(contacts))
    only_contacts = sorted(set(contacts) - set(atoms))
    if only_atoms:
        ts = only_atoms[0]
        f = atoms[ts].frames[0]
        raise TimestepMismatchError(
            f"timestep {ts} of the atom dump {f.path} line {f.line} in the contact dumps",
            f"none (the contact dumps hold {_steps(contacts)})", f.path, f.line)
    if only_contacts:
        ts = only_contacts[0]
        path, line = contacts[ts].pieces[0][0], contacts[ts].pieces[0][1]
        raise TimestepMismatchError(
            f"timestep {ts} of the contact dump {path} in the atom dumps",
            f"none (the atom dumps hold {_steps(atoms)})", path, line)


def _steps(d: dict) -> str:
    keys = sorted(d)
    text = ", ".join(map(str, keys[:8]))
    return f"timesteps {text}" + (f", ... ({len(keys)} in all)" if len(keys) > 8 else "")


def _sorted_rows(frame: AtomFrame) -> tuple[np.ndarray, np.ndarray]:
    order = np.argsort(frame.ids, kind="stable")
    return order, frame.ids[order]


def _minimum_image(v: np.ndarray, lengths: np.ndarray, periodic: np.ndarray) -> np.ndarray:
    v = np.array(v, dtype=float)
    for a in np.flatnonzero(periodic):
        v[..., a] -= lengths[a] * np.round(v[..., a] / lengths[a])
    return v


def _dedupe(c: ContactFrame) -> np.ndarray:
    """Row indices to keep: each unordered pair once (duplicates must agree)."""
    if c.count == 0:
        return np.arange(0)
    lo, hi = np.minimum(c.ids[:, 0], c.ids[:, 1]), np.maximum(c.ids[:, 0], c.ids[:, 1])
    _, first, inverse, counts = np.unique(np.stack([lo, hi], 1), axis=0, return_index=True,
                                          return_inverse=True, return_counts=True)
    if np.all(counts == 1):
        return np.arange(c.count)
    inverse = inverse.reshape(-1)
    sign = np.where(c.ids[:, 0] == lo, 1.0, -1.0)[:, None]
    oriented = c.forces * sign
    scale = float(np.max(np.abs(c.forces))) or 1.0
    for k in np.flatnonzero(counts > 1):
        rows = np.flatnonzero(inverse == k)
        if np.max(np.abs(oriented[rows] - oriented[rows[0]])) > 1e-3 * scale + 1e-6 * np.max(
                np.abs(oriented[rows[0]])):
            path, line = c.locate(int(rows[1]))
            p0, l0 = c.locate(int(rows[0]))
            raise CountMismatchError(
                f"pair {int(lo[rows[0]])}-{int(hi[rows[0]])} once, or twice with the same force",
                f"it again with force {c.forces[rows[1]].tolist()} (also at {p0} line {l0}: "
                f"{c.forces[rows[0]].tolist()})", path, line)
    log.debug("timestep %d: %d duplicated pairs kept once", c.timestep, int(np.sum(counts > 1)))
    return np.sort(first)


def to_snapshots(atoms: dict[int, AtomFrame], contacts: dict[int, ContactFrame], *,
                 units: str = "si", timestep_size: float | None = None,
                 meta: dict | None = None) -> list[Snapshot]:
    """Join atom and contact frames of the same timesteps into validated snapshots."""
    if units not in UNITS:
        raise DumpFormatError(f"units among {', '.join(UNITS)}", repr(units))
    length, force = UNITS[units]
    if not atoms:
        raise DumpFormatError("at least one dumped timestep", "none")
    _check_timesteps(atoms, contacts)
    steps = sorted(atoms)
    ref = atoms[steps[0]]
    _, ref_sorted = _sorted_rows(ref)
    periodic = ref.periodic
    walls = not np.all(periodic)
    if walls:
        log.warning("the local dumps hold particle-particle contacts only and the box has "
                    "walls (boundary %s): the stresses are those of the particle contacts, "
                    "without the wall-contact term, and cells next to a wall miss their wall "
                    "forces", " ".join(ref.frames[0].flags))
    info = {"source": "liggghts", "units": f"converted to SI from LIGGGHTS units {units}",
            "wall_contacts": ("none dumped: stresses from particle contacts only" if walls
                              else "none (periodic cell)")}
    info.update(meta or {})
    snaps = []
    unwrapped_prev = None
    for stage, ts in enumerate(steps):
        a = atoms[ts]
        if len(a.ids) != len(ref.ids):
            f = a.frames[0]
            raise CountMismatchError(
                f"{len(ref.ids)} atoms at every timestep (as at timestep {ref.timestep}, "
                f"{ref.where()})", f"{len(a.ids)} at timestep {ts} (from {len(a.frames)} "
                f"file(s))", f.path, f.line,
                hint="a processor's file may be missing, or particles were inserted or deleted")
        order, sorted_ids = _sorted_rows(a)
        if not np.array_equal(sorted_ids, ref_sorted):
            missing = np.setdiff1d(ref_sorted, sorted_ids)
            f = a.frames[0]
            raise CountMismatchError(f"the particle ids of timestep {ref.timestep}",
                                     f"id {int(missing[0])} missing at timestep {ts}",
                                     f.path, f.line)
        rows = order  # snapshot rows are sorted by particle id
        pos = a.positions[rows] * length
        radii = a.radii[rows] * length
        box = a.box * length
        lengths = box[:, 1] - box[:, 0]
        if a.unwrapped is not None:
            unwrapped = a.unwrapped[rows] * length
        elif unwrapped_prev is None:
            unwrapped = pos.copy()
        else:
            step = _minimum_image(pos - _wrap(unwrapped_prev, box, periodic), lengths, periodic)
            unwrapped = unwrapped_prev + step
        if stage == 0:
            unwrapped_ref = unwrapped
        unwrapped_prev = unwrapped
        c = contacts[ts]
        keep = _dedupe(c)
        cid = c.ids[keep]
        flat = cid.reshape(-1)
        pos_in_sorted = np.clip(np.searchsorted(ref_sorted, flat), 0, len(ref_sorted) - 1)
        found = ref_sorted[pos_in_sorted] == flat
        if not np.all(found):
            bad = int(np.flatnonzero(~found)[0])
            path, line = c.locate(int(keep[bad // 2]))
            raise UnknownIdError(
                f"particle ids of the atom dumps at timestep {ts}",
                f"id {int(flat[bad])} in a contact", path, line)
        crow = pos_in_sorted.reshape(-1, 2)  # snapshot rows of the two particles
        x1, x2 = pos[crow[:, 0]], pos[crow[:, 1]]
        branch = _minimum_image(x2 - x1, lengths, periodic)
        r1, r2 = radii[crow[:, 0]], radii[crow[:, 1]]
        if c.points is not None:
            points = c.points[keep] * length
        else:
            dist = np.linalg.norm(branch, axis=1)
            delta = c.delta[keep] * length if c.delta is not None else r1 + r2 - dist
            with np.errstate(invalid="ignore", divide="ignore"):
                unit = branch / np.where(dist > 0, dist, 1.0)[:, None]
            points = x1 + unit * (r1 - 0.5 * delta)[:, None]
        snap = Snapshot(
            stage=stage, timestep=ts, time=None if timestep_size is None else ts * timestep_size,
            ids=ref_sorted,
            positions=pos, radii=radii, displacements=unwrapped - unwrapped_ref,
            box=box.reshape(-1), periodic=periodic,
            contact_ids=cid, contact_is_wall=np.zeros(len(cid), bool),
            contact_forces=c.forces[keep] * force, contact_points=points,
            branch_vectors=branch, meta={**info, "timestep": ts},
            source=f"LIGGGHTS timestep {ts} ({a.where()}; {c.where() or 'no contacts'})")
        snap.validate()
        snaps.append(snap)
    log.info("LIGGGHTS dumps: %d timesteps (%d..%d), %d particles, %d..%d contacts",
             len(snaps), steps[0], steps[-1], len(ref.ids),
             min(s.num_contacts for s in snaps), max(s.num_contacts for s in snaps))
    return snaps


def _wrap(x: np.ndarray, box: np.ndarray, periodic: np.ndarray) -> np.ndarray:
    out = np.array(x, dtype=float)
    for a in np.flatnonzero(periodic):
        lo, L = box[a, 0], box[a, 1] - box[a, 0]
        out[:, a] = lo + np.mod(out[:, a] - lo, L)
    return out


def read_snapshots(atoms: Patterns, contacts: Patterns, columns: ColumnMap | str | None = None,
                   *, units: str = "si", timestep_size: float | None = None) -> list[Snapshot]:
    """Read LIGGGHTS atom and local dumps and return one snapshot per dumped timestep.

    Args:
        atoms: pattern(s) of the atom dumps (``*``, ``%`` and shell globs; ``.gz`` too).
        contacts: pattern(s) of the local dumps of ``compute pair/gran/local``.
        columns: the local dumps' column map (:func:`~granular_ms.liggghts.local.parse_columns`);
            None to infer it from the column count.
        units: the LIGGGHTS unit style of the run, ``"si"`` or ``"cgs"``.
        timestep_size: the run's time step, s, to fill ``time``; None leaves it unknown.

    Raises a :class:`~granular_ms.liggghts.errors.DumpError` naming the file and line.
    """
    atom_files = expand(atoms, "atom dump")
    contact_files = expand(contacts, "local dump")
    a = read_atoms(atom_files)
    c = read_contacts(contact_files, columns)
    cmap = parse_columns(columns) if isinstance(columns, str) else columns
    meta = {"atom_files": [str(p) for p in atom_files[:50]],
            "contact_files": [str(p) for p in contact_files[:50]],
            "columns": cmap.text if cmap is not None else "inferred from the column count"}
    return to_snapshots(a, c, units=units, timestep_size=timestep_size, meta=meta)


__all__ = ["UNITS", "read_atoms", "read_contacts", "read_snapshots", "to_snapshots"]
