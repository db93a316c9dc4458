"""Atom frames + contact frames of the same timesteps → grain-scale snapshots.

For every dumped timestep (sorted; stage ``k`` is the ``k``-th of them, ``timestep`` the
LIGGGHTS step; particle rows sorted by id) the particles of the atom dumps and the contacts of
the local dumps are joined by particle id:

- ``positions`` wrapped into the box on periodic axes; ``displacements`` are unwrapped motion
  since the first timestep (from ``xu`` or image flags; without them, periodic axes are unwrapped
  by the minimum image from one dumped timestep to the next, which assumes less than half a box
  length of motion in between);
- ``branch_vectors`` centre of the second − centre of the first particle, minimum image;
- ``contact_points`` from ``contactPoint`` if dumped; otherwise on the line of centres at
  ``r1 − δ/2`` from the first centre (δ the overlap, dumped or ``r1 + r2 − |d|``);
- a pair listed twice at a timestep (in either order) is kept once, when both agree.

**Wall contacts.** ``compute pair/gran/local`` reports particle–particle contacts only. Where
the local dumps of ``compute wall/gran/local`` are given (``walls``; mesh walls of
``fix wall/gran``, see :mod:`granular_ms.liggghts.walls` for the columns and the mesh id → wall
index map), their contacts are added with ``contact_is_wall`` (second id = the wall index,
force on the particle, contact point = the wall point, branch vector = contact point − centre),
``wall_forces`` is set (minus the sum of the wall-contact forces on each wall; walls without
contacts 0), and each box face touched by a contact is moved to the wall: the median coordinate
of its contact points along the wall's normal (the atom dump's box is LIGGGHTS' domain, which may
enclose the walls with a margin or not follow a moving wall). Faces without contacts keep the
domain bounds. ``meta["wall_contacts"]`` says which.

Without wall dumps in a periodic cell nothing is lost. Where an axis has walls, the average
stresses are those of the particle contacts: the sample stress misses the wall-contact term
``(1/V) Σ f ⊗ (x_c − x_p)`` of the particles touching the walls (of relative order d50 / L, and
exactly the difference from the wall force / area), and unit cells next to a wall miss their
wall forces. The reader says so in a warning and in each snapshot's ``meta["wall_contacts"]``.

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
from granular_ms.liggghts.walls import WallFrame, parse_wall_columns, parse_wall_map, wall_frame
from granular_ms.micro.snapshot import WALL_NAMES, Snapshot

log = logging.getLogger(__name__)

#: LIGGGHTS unit styles read: length and force factors to SI.
UNITS = {"si": (1.0, 1.0), "cgs": (1e-2, 1e-5)}

Patterns = str | os.PathLike | Iterable[str | os.PathLike]


def read_atoms(patterns: Patterns) -> dict[int, AtomFrame]:
    """Timestep → :class:`AtomFrame` of every timestep in the atom dumps."""
    groups = grouped_frames(expand(patterns, "atom dump"), "atoms")
    return {ts: atom_frame([f for f, _ in pieces]) for ts, pieces in groups.items()}


def _local_frames(patterns: Patterns, what: str, build, cmap) -> dict:
    groups = grouped_frames(expand(patterns, what), "entries")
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
        out[ts] = build(ts, blocks, header.columns, header.columns_line, header.path, cmap)
    return out


def read_contacts(patterns: Patterns, columns: ColumnMap | str | None = None
                  ) -> dict[int, ContactFrame]:
    """Timestep → :class:`ContactFrame` of every timestep in the local dumps."""
    cmap = parse_columns(columns) if not isinstance(columns, ColumnMap) else columns
    return _local_frames(patterns, "local dump", contact_frame, cmap)


def read_wall_contacts(patterns: Patterns, columns: ColumnMap | str | None = None
                       ) -> dict[int, WallFrame]:
    """Timestep → :class:`~granular_ms.liggghts.walls.WallFrame` of the wall/gran/local dumps."""
    cmap = parse_wall_columns(columns) if not isinstance(columns, ColumnMap) else columns
    return _local_frames(patterns, "wall contact dump", wall_frame, cmap)


def _check_timesteps(atoms: dict[int, AtomFrame], contacts: dict, what: str = "contact"
                     ) -> None:
    only_atoms = sorted(set(atoms) - set(contacts))
    only_contacts = sorted(set(contacts) - set(atoms))
    if only_atoms:
        ts = only_atoms[0]
        f = atoms[ts].frames[0]
        raise TimestepMismatchError(
            f"timestep {ts} of the atom dump {f.path} line {f.line} in the {what} dumps",
            f"none (the {what} dumps hold {_steps(contacts)})", f.path, f.line)
    if only_contacts:
        ts = only_contacts[0]
        path, line = contacts[ts].pieces[0][0], contacts[ts].pieces[0][1]
        raise TimestepMismatchError(
            f"timestep {ts} of the {what} dump {path} in the atom dumps",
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


def _wall_contacts(w: WallFrame, ref_sorted: np.ndarray, pos: np.ndarray, length: float,
                   force: float, wall_map: dict[int, int] | None, seen: dict[int, int],
                   periodic: np.ndarray):
    """Wall contacts of one timestep: (rows, wall index, forces, points, branch vectors)."""
    if w.points is None:
        path, line = w.pieces[0][:2] if w.pieces else (None, None)
        raise DumpFormatError("wall contact points: compute wall/gran/local with 'pos'",
                              "neither pos nor contactPoint columns", path, line)
    pos_in_sorted = np.clip(np.searchsorted(ref_sorted, w.particle), 0, len(ref_sorted) - 1)
    found = ref_sorted[pos_in_sorted] == w.particle
    if not np.all(found):
        bad = int(np.flatnonzero(~found)[0])
        path, line = w.locate(bad)
        raise UnknownIdError(f"particle ids of the atom dumps at timestep {w.timestep}",
                             f"id {int(w.particle[bad])} in a wall contact", path, line)
    points = w.points * length
    branch = points - pos[pos_in_sorted]
    if wall_map is not None:
        unmapped = np.flatnonzero(~np.isin(w.mesh, list(wall_map)))
        if unmapped.size:
            path, line = w.locate(int(unmapped[0]))
            raise DumpFormatError(f"a mesh id of the wall map ({sorted(wall_map)})",
                                  f"mesh id {int(w.mesh[unmapped[0]])}", path, line)
        index = np.array([wall_map[int(m)] for m in w.mesh], dtype=np.int64)
    else:
        axis = np.argmax(np.abs(branch), axis=1)
        index = 2 * axis + (branch[np.arange(len(axis)), axis] > 0)
        for m in np.unique(w.mesh):
            rows = np.flatnonzero(w.mesh == m)
            walls = np.unique(index[rows])
            if int(m) in seen:
                walls = np.union1d(walls, [seen[int(m)]])
            if len(walls) > 1:
                other = rows[np.flatnonzero(index[rows] != walls[0])[0]] if np.any(
                    index[rows] != walls[0]) else rows[0]
                path, line = w.locate(int(other))
                raise DumpFormatError(
                    f"the contacts of mesh {int(m)} on one box face",
                    f"faces {', '.join(WALL_NAMES[int(k)] for k in walls)}", path, line,
                    hint="each mesh must be one plane face of the box, or give the wall map "
                         "(e.g. '0=z-,1=z+')")
            seen[int(m)] = int(walls[0])
    bad = np.flatnonzero(periodic[index // 2])
    if bad.size:
        path, line = w.locate(int(bad[0]))
        raise DumpFormatError("wall contacts on walled axes",
                              f"a contact with wall {WALL_NAMES[int(index[bad[0]])]} of a "
                              "periodic axis", path, line)
    return pos_in_sorted, index, w.forces * force, points, branch


def to_snapshots(atoms: dict[int, AtomFrame], contacts: dict[int, ContactFrame], *,
                 walls: dict[int, WallFrame] | None = None,
                 wall_map: dict[int, int] | str | None = None,
                 units: str = "si", timestep_size: float | None = None,
                 meta: dict | None = None) -> list[Snapshot]:
    """Join atom, contact and (optionally) wall-contact frames of the same timesteps."""
    if units not in UNITS:
        raise DumpFormatError(f"units among {', '.join(UNITS)}", repr(units))
    length, force = UNITS[units]
    if not atoms:
        raise DumpFormatError("at least one dumped timestep", "none")
    _check_timesteps(atoms, contacts)
    if walls is not None:
        _check_timesteps(atoms, walls, "wall contact")
    wall_map = parse_wall_map(wall_map) if not isinstance(wall_map, dict) else wall_map
    steps = sorted(atoms)
    ref = atoms[steps[0]]
    _, ref_sorted = _sorted_rows(ref)
    periodic = ref.periodic
    walled = not np.all(periodic)
    if walls is not None:
        how = ("mesh id -> wall from the wall map" if wall_map is not None else
               "mesh id -> wall from the contact normals")
        wall_info = (f"from compute wall/gran/local ({how}); wall_forces = -sum of the "
                     "wall-contact forces; box faces with contacts moved to the walls")
    elif walled:
        log.warning("the local dumps hold particle-particle contacts only and the box has "
                    "walls (boundary %s): the stresses are those of the particle contacts, "
                    "without the wall-contact term, and cells next to a wall miss their wall "
                    "forces", " ".join(ref.frames[0].flags))
        wall_info = "none dumped: stresses from particle contacts only"
    else:
        wall_info = "none (periodic cell)"
    info = {"source": "liggghts", "units": f"converted to SI from LIGGGHTS units {units}",
            "wall_contacts": wall_info}
    info.update(meta or {})
    seen: dict[int, int] = {}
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
        forces = c.forces[keep] * force
        is_wall = np.zeros(len(cid), bool)
        wall_forces = None
        where = f"{a.where()}; {c.where() or 'no contacts'}"
        box = box.copy()
        if walls is not None:
            w = walls[ts]
            wrow, windex, wf, wpoints, wbranch = _wall_contacts(
                w, ref_sorted, pos, length, force, wall_map, seen, periodic)
            wall_forces = np.zeros((6, 3))
            np.add.at(wall_forces, windex, -wf)
            for k in np.unique(windex):
                box[k // 2, k % 2] = float(np.median(wpoints[windex == k, k // 2]))
            cid = np.concatenate([cid, np.stack([ref_sorted[wrow], windex], 1)])
            is_wall = np.concatenate([is_wall, np.ones(len(wrow), bool)])
            forces = np.concatenate([forces, wf])
            points = np.concatenate([points, wpoints])
            branch = np.concatenate([branch, wbranch])
            where += f"; {w.where() or 'no wall contacts'}"
        snap = Snapshot(
            stage=stage, timestep=ts, time=None if timestep_size is None else ts * timestep_size,
            ids=ref_sorted,
            positions=pos, radii=radii, displacements=unwrapped - unwrapped_ref,
            box=box.reshape(-1), periodic=periodic,
            contact_ids=cid, contact_is_wall=is_wall,
            contact_forces=forces, contact_points=points, branch_vectors=branch,
            wall_forces=wall_forces, meta={**info, "timestep": ts, **(
                {"wall_meshes": {str(m): WALL_NAMES[k] for m, k in sorted(
                    (wall_map or seen).items())}} if walls is not None else {})},
            source=f"LIGGGHTS timestep {ts} ({where})")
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
                   *, walls: Patterns | None = None, wall_columns: ColumnMap | str | None = None,
                   wall_map: dict[int, int] | str | None = None,
                   units: str = "si", timestep_size: float | None = None) -> list[Snapshot]:
    """Read LIGGGHTS atom and local dumps and return one snapshot per dumped timestep.

    Args:
        atoms: pattern(s) of the atom dumps (``*``, ``%`` and shell globs; ``.gz`` too).
        contacts: pattern(s) of the local dumps of ``compute pair/gran/local``.
        columns: the local dumps' column map (:func:`~granular_ms.liggghts.local.parse_columns`);
            None to infer it from the column count.
        walls: pattern(s) of the local dumps of ``compute wall/gran/local`` (mesh walls); None:
            no wall contacts (``meta["wall_contacts"]`` says what is lost).
        wall_columns: their column map (compute keywords, e.g. ``"pos id force"``); None to
            infer it from 12 or 15 columns.
        wall_map: mesh id → wall, ``"0=z-,1=z+"`` or a dict of wall indices; None: from the
            contact normals (:mod:`granular_ms.liggghts.walls`).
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
    w = None
    if walls is not None:
        wall_files = expand(walls, "wall contact dump")
        w = read_wall_contacts(wall_files, wall_columns)
        meta["wall_files"] = [str(p) for p in wall_files[:50]]
        meta["wall_columns"] = (str(wall_columns) if wall_columns is not None
                                else "inferred from the column count")
        if wall_map is not None:
            parsed = parse_wall_map(wall_map) if not isinstance(wall_map, dict) else wall_map
            meta["wall_map"] = {str(k): WALL_NAMES[v] for k, v in sorted(parsed.items())}
    return to_snapshots(a, c, walls=w, wall_map=wall_map, units=units,
                        timestep_size=timestep_size, meta=meta)


__all__ = ["UNITS", "read_atoms", "read_contacts", "read_snapshots", "read_wall_contacts",
           "to_snapshots"]
