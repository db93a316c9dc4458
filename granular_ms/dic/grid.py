"""The regular grid of DIC nodes, the specimen it images, and the cropping of bad parts.

Node and element numbering (the same as :func:`granular_ms.continuum.meshes.grid_cells`, so that
element ``e`` here is the cell of original index ``e`` of ``meshes.grid(comm, x, y, z)``):
node (i, j, k) at ``(x[i], y[j], z[k])`` is ``i + nx·(j + ny·k)``; element (i, j, k), the brick
between ``x[i]..x[i+1]``, ``y[j]..y[j+1]``, ``z[k]..z[k+1]``, is ``i + (nx−1)·(j + (ny−1)·k)``
and lists its 8 nodes in tensor-product order (x fastest, then y, then z).

Cropping (docs/dic-formats.md, "Cropping"): a node is *bad* if its status is bad in any stage; an element is dropped
when one of its nodes is bad, or lies outside the specimen or closer than ``margin`` to its
boundary (the platens and the membrane), where DIC windows overlap the platens or the membrane
and the measured displacements are not the sand's. :class:`Cropping` reports the counts.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from granular_ms.dic.errors import DicError, where
from granular_ms.dic.readers.base import NodeField

log = logging.getLogger(__name__)

#: Node offsets (di, dj, dk) of the 8 corners of an element, in tensor-product order.
CORNERS = np.array([(di, dj, dk) for dk in (0, 1) for dj in (0, 1) for di in (0, 1)])


def _axis_values(values: np.ndarray) -> np.ndarray:
    """Distinct coordinates along one axis: values closer than 1e-3 of the largest gap merge."""
    v = np.sort(values)
    gaps = np.diff(v)
    if gaps.size == 0 or gaps.max() == 0.0:
        return v[:1]
    split = np.flatnonzero(gaps > 1e-3 * gaps.max())
    groups = np.split(v, split + 1)
    return np.array([g.mean() for g in groups])


@dataclass(frozen=True, eq=False)
class RegularGrid:
    """Tensor-product grid of nodes on the strictly increasing axes ``x, y, z`` (m)."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray

    @property
    def shape(self) -> tuple[int, int, int]:
        return len(self.x), len(self.y), len(self.z)

    @property
    def num_nodes(self) -> int:
        nx, ny, nz = self.shape
        return nx * ny * nz

    @property
    def num_elements(self) -> int:
        nx, ny, nz = self.shape
        return (nx - 1) * (ny - 1) * (nz - 1)

    @property
    def spacing(self) -> np.ndarray:
        """Mean node spacing along x, y, z, m."""
        return np.array([np.mean(np.diff(a)) for a in (self.x, self.y, self.z)])

    def nodes(self) -> np.ndarray:
        """Node coordinates ``(num_nodes, 3)`` in node numbering."""
        nx, ny, nz = self.shape
        k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
        return np.column_stack([self.x[i.ravel()], self.y[j.ravel()], self.z[k.ravel()]])

    def element_nodes(self) -> np.ndarray:
        """Node numbers of every element ``(num_elements, 8)``, tensor-product order."""
        nx, ny, nz = self.shape
        k, j, i = (a.ravel() for a in np.meshgrid(np.arange(nz - 1), np.arange(ny - 1),
                                                  np.arange(nx - 1), indexing="ij"))
        return np.stack([(i + di) + nx * ((j + dj) + ny * (k + dk)) for di, dj, dk in CORNERS],
                        axis=1).astype(np.int64)

    def element_centres(self) -> np.ndarray:
        """Centre of every element ``(num_elements, 3)``, m."""
        nx, ny, nz = self.shape
        cx, cy, cz = (0.5 * (a[1:] + a[:-1]) for a in (self.x, self.y, self.z))
        k, j, i = np.meshgrid(np.arange(nz - 1), np.arange(ny - 1), np.arange(nx - 1), indexing="ij")
        return np.column_stack([cx[i.ravel()], cy[j.ravel()], cz[k.ravel()]])

    def element_volumes(self) -> np.ndarray:
        hx, hy, hz = (np.diff(a) for a in (self.x, self.y, self.z))
        return np.einsum("k,j,i->kji", hz, hy, hx).ravel()

    # -- mapping file rows onto the grid -------------------------------------------------
    @classmethod
    def from_field(cls, field: NodeField) -> tuple["RegularGrid", np.ndarray]:
        """The grid a field's nodes lie on, and the node number of each row."""
        axes = [_axis_values(field.positions[:, c]) for c in range(3)]
        for name, a in zip("xyz", axes):
            if a.size < 2:
                raise DicError(f"{field.source}: the nodes have a single {name} coordinate; a "
                               "3D grid needs at least 2 nodes along every axis")
        grid = cls(*axes)
        return grid, grid.locate(field)

    def locate(self, field: NodeField) -> np.ndarray:
        """Node number of each row of ``field``; every node must appear exactly once.

        A row off the grid, a node given twice, or missing nodes are errors naming the file
        and line (a field of another stage must lie on the same grid).
        """
        tol = 1e-3 * float(np.min(self.spacing))
        idx = []
        for c, axis in enumerate((self.x, self.y, self.z)):
            v = field.positions[:, c]
            i = np.clip(np.searchsorted(axis, v), 1, len(axis) - 1)
            i = np.where(np.abs(v - axis[i - 1]) <= np.abs(v - axis[i]), i - 1, i)
            off = np.abs(v - axis[i]) > tol
            if off.any():
                row = int(np.argmax(off))
                raise DicError(
                    f"{where(field.source, int(field.lines[row]))}: node at (x, y, z) = "
                    f"{_fmt_point(field.positions[row])} m is not on the grid of the other "
                    f"nodes/stages ({'xyz'[c]} axis {axis[0]:.6g}..{axis[-1]:.6g} m, "
                    f"{len(axis)} nodes)")
            idx.append(i)
        nx, ny, _ = self.shape
        node = idx[0] + nx * (idx[1] + ny * idx[2])
        order = np.argsort(node, kind="stable")
        dup = np.flatnonzero(np.diff(node[order]) == 0)
        if dup.size:
            a, b = sorted((order[dup[0]], order[dup[0] + 1]))
            raise DicError(f"{where(field.source, int(field.lines[b]))}: node at "
                           f"{_fmt_point(field.positions[b])} m already given at line "
                           f"{int(field.lines[a])}")
        if node.size != self.num_nodes:
            present = np.zeros(self.num_nodes, dtype=bool)
            present[node] = True
            missing = np.flatnonzero(~present)
            raise DicError(f"{field.source}: the grid of {nx}x{ny}x{self.shape[2]} nodes lacks "
                           f"{missing.size} node(s), e.g. at {_fmt_point(self.nodes()[missing[0]])} "
                           "m; a regular-grid file lists every node (bad ones with their status)")
        return node

    def same_as(self, other: "RegularGrid") -> bool:
        tol = 1e-3 * float(np.min(self.spacing))
        return self.shape == other.shape and all(
            np.allclose(a, b, rtol=0, atol=tol) for a, b in
            ((self.x, other.x), (self.y, other.y), (self.z, other.z)))


def _fmt_point(p) -> str:
    return "(" + ", ".join(f"{v:.6g}" for v in p) + ")"


@dataclass(frozen=True)
class Specimen:
    """A cylindrical specimen with its axis along z: the region the DIC grid images.

    ``centre`` (x, y) of the axis, ``radius``, ``z_bottom`` and ``z_top`` (the platens), m.
    ``estimated`` says whether it was found from the good nodes (see :func:`estimate_specimen`).
    """

    centre: tuple[float, float]
    radius: float
    z_bottom: float
    z_top: float
    estimated: bool = False

    def __post_init__(self):
        if not (self.radius > 0 and self.z_top > self.z_bottom):
            raise DicError(f"specimen: need radius > 0 and z_top > z_bottom, found radius "
                           f"{self.radius}, z {self.z_bottom}..{self.z_top}")

    @property
    def height(self) -> float:
        return self.z_top - self.z_bottom

    @property
    def diameter(self) -> float:
        return 2.0 * self.radius

    def radial(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, float)
        return np.hypot(p[:, 0] - self.centre[0], p[:, 1] - self.centre[1])

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Distance to the boundary (membrane or platens), positive inside, ``(n,)`` m."""
        p = np.asarray(points, float)
        return np.minimum.reduce([self.radius - self.radial(p), p[:, 2] - self.z_bottom,
                                  self.z_top - p[:, 2]])

    def to_local(self, points: np.ndarray) -> np.ndarray:
        """Coordinates with the axis at x = y = 0 and the bottom platen at z = 0 (the frame
        of :func:`granular_ms.continuum.meshes.cylinder`)."""
        p = np.array(points, float)
        p[:, 0] -= self.centre[0]
        p[:, 1] -= self.centre[1]
        p[:, 2] -= self.z_bottom
        return p

    def as_dict(self) -> dict:
        return {"centre_x": self.centre[0], "centre_y": self.centre[1], "radius": self.radius,
                "diameter": self.diameter, "z_bottom": self.z_bottom, "z_top": self.z_top,
                "height": self.height, "estimated": self.estimated}

    @classmethod
    def from_dict(cls, d: dict) -> "Specimen":
        return cls((float(d["centre_x"]), float(d["centre_y"])), float(d["radius"]),
                   float(d["z_bottom"]), float(d["z_top"]), bool(d.get("estimated", False)))


def estimate_specimen(grid: RegularGrid, good: np.ndarray) -> Specimen:
    """The cylinder the good nodes fill (nodes outside the specimen have bad status).

    Axis at the mean (x, y) of the good nodes. Radius: midway between the largest radial
    distance of a good node and the smallest radial distance of a bad node beyond it (the many
    nodes around the circumference sample the radius densely), or half a spacing beyond the
    good nodes if no bad node lies further out. Platens: midway between the lowest (highest)
    layer with good nodes and the layer below (above). Give the geometry explicitly when the
    grid does not extend beyond the specimen.
    """
    all_nodes = grid.nodes()
    nodes = all_nodes[good]
    if nodes.shape[0] < 8:
        raise DicError(f"specimen: only {nodes.shape[0]} good node(s); cannot locate the specimen")
    h = grid.spacing
    cx, cy = nodes[:, 0].mean(), nodes[:, 1].mean()
    r_all = np.hypot(all_nodes[:, 0] - cx, all_nodes[:, 1] - cy)
    r_good = r_all[good].max()
    beyond = r_all[~good & (r_all > r_good)]
    r = 0.5 * (r_good + beyond.min()) if beyond.size else r_good + 0.25 * (h[0] + h[1])
    return Specimen((float(cx), float(cy)), float(r), float(nodes[:, 2].min() - 0.5 * h[2]),
                    float(nodes[:, 2].max() + 0.5 * h[2]), estimated=True)


@dataclass(frozen=True, eq=False)
class Cropping:
    """Which nodes and elements are used; ``report`` holds the counts (JSON-ready)."""

    node_ok: np.ndarray
    element_kept: np.ndarray
    report: dict

    @property
    def kept(self) -> np.ndarray:
        """Numbers of the kept elements."""
        return np.flatnonzero(self.element_kept)


def crop(grid: RegularGrid, good_by_stage: np.ndarray, specimen: Specimen, margin: float,
         stages=None) -> Cropping:
    """Drop bad nodes and the elements next to the platens and the membrane.

    Args:
        good_by_stage: ``(num_stages, num_nodes)`` status filter of every file.
        margin: an element is dropped if one of its nodes lies closer than this to the
            specimen boundary (or outside), m.
        stages: stage numbers of the rows of ``good_by_stage`` (for the report).
    """
    good_by_stage = np.asarray(good_by_stage, dtype=bool)
    node_ok = good_by_stage.all(axis=0)
    conn = grid.element_nodes()
    dist = specimen.distance(grid.nodes())
    near = dist < margin
    boundary = near[conn].any(axis=1)
    bad = (~node_ok)[conn].any(axis=1)
    kept = ~boundary & ~bad
    if not kept.any():
        raise DicError(f"cropping leaves no element: {int(boundary.sum())} of {len(kept)} are "
                       f"within {margin:g} m of the specimen boundary and {int((bad & ~boundary).sum())} "
                       "more touch a bad node; check the voxel size, the specimen geometry and "
                       "the margin")
    stages = list(range(1, good_by_stage.shape[0] + 1)) if stages is None else list(stages)
    inside = dist > 0
    report = {
        "nodes": grid.num_nodes,
        "dropped_nodes": int((~node_ok).sum()),
        "dropped_nodes_inside_specimen": int((~node_ok & inside).sum()),
        "bad_nodes_by_stage": {str(s): int((~g).sum()) for s, g in zip(stages, good_by_stage)},
        "nodes_outside_specimen": int((~inside).sum()),
        "elements": grid.num_elements,
        "elements_kept": int(kept.sum()),
        "elements_dropped_boundary": int(boundary.sum()),
        "elements_dropped_bad_node": int((bad & ~boundary).sum()),
        "margin_m": float(margin),
    }
    log.info("cropping: %d of %d elements kept (%d near the platens/membrane or outside, %d on "
             "bad nodes); %d bad node(s), %d of them inside the specimen", report["elements_kept"],
             report["elements"], report["elements_dropped_boundary"],
             report["elements_dropped_bad_node"], report["dropped_nodes"],
             report["dropped_nodes_inside_specimen"])
    return Cropping(node_ok, kept, report)
