"""The dolfinx side of the DIC experiment provider: per-stage XDMF strain fields on the DIC
brick mesh, and the ``dic`` provider driving a real continuum triaxial run on a gmsh cylinder.

Runs serially and again under ``mpirun -n 2``.
"""

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

import dolfinx

from granular_ms import providers
from granular_ms.dic import output
from granular_ms.dic.band import fit_plane
from granular_ms.dic.analysis import analyse_dataset
from granular_ms.dic.dataset import open_dataset
from granular_ms.dic.synthesize import Spec, synthesize

pytestmark = pytest.mark.mpi
COMM = MPI.COMM_WORLD


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    """A manufactured data set and its analysis files, in a directory every rank sees."""
    root = Path(COMM.bcast(str(tmp_path_factory.mktemp("dicfe")) if COMM.rank == 0 else None))
    if COMM.rank == 0:
        synthesize(root / "data", Spec(seed=6))
    COMM.Barrier()
    a = analyse_dataset(open_dataset(root / "data"))
    if COMM.rank == 0:
        output.write_all(root / "out", a)
    COMM.Barrier()
    return root, a


def test_xdmf_strain_fields_on_the_dic_brick_mesh(experiment):
    from granular_ms.continuum import compat, meshes
    from granular_ms.dic.xdmf import FIELDS, element_numbers, write_strain_fields

    root, a = experiment
    path = write_strain_fields(root / "strain_fields.xdmf", a, COMM)
    # cells are matched to DIC elements by original index, on any number of ranks
    mesh = meshes.grid(COMM, a.grid.x, a.grid.y, a.grid.z).mesh
    owned = compat.num_owned_cells(mesh)
    mid = dolfinx.mesh.compute_midpoints(mesh, 3, np.arange(owned, dtype=np.int32))
    assert np.allclose(mid, a.grid.element_centres()[element_numbers(mesh)], atol=1e-12)
    if COMM.rank == 0:
        assert path.exists() and path.with_suffix(".h5").exists()
        assert not [p for p in root.iterdir() if p.name.startswith(".xdmf.")]  # no temporary left
        tree = ET.parse(path)
        collections = [g for g in tree.iter("Grid") if g.get("GridType") == "Collection"]
        assert sorted(g.get("Name") for g in collections) == sorted(FIELDS)
        for g in collections:
            times = [float(t.get("Value")) for t in g.iter("Time")]
            assert times == [float(k) for k in range(1, a.num_stages + 1)]
            sizes = {d.get("Dimensions") for d in g.iter("DataItem")}
            assert sizes == {f"{a.grid.num_elements} 1"}


class Recorder:
    """Wraps a PIV field and keeps every query and answer."""

    def __init__(self, field):
        self.field, self.drive, self.calls = field, field.drive, []

    def __call__(self, query):
        mu, beta = self.field(query)
        self.calls.append((query, mu.copy(), beta.copy()))
        return mu, beta


def test_dic_provider_drives_a_triaxial_run_on_a_gmsh_cylinder(experiment):
    from granular_ms.continuum import meshes
    from granular_ms.continuum.triaxial import TriaxialSolver
    from granular_ms.settings import Loading, Material

    root, a = experiment
    out = root / "out"
    cal = json.loads((out / "calibration.json").read_text())
    band = output.read_csv_columns(out / "band_beta.csv")
    elements = output.read_csv_columns(out / f"elements_stage_{cal['last_stage']}.csv")
    s = cal["specimen"]
    centres = np.column_stack([elements["x"] - s["centre_x"], elements["y"] - s["centre_y"],
                               elements["z"] - s["z_bottom"]])
    in_band = elements["in_band"] > 0.5

    field = Recorder(providers.from_config({"name": "dic", "analysis": str(out)}))
    tagged = meshes.cylinder(COMM, s["diameter"], s["height"], size=0.004)
    solver = TriaxialSolver(tagged, Material(cal["shear_modulus"], cal["poisson"]),
                            Loading(100e3, 0.07, 7), field)
    try:
        records = solver.run()
    finally:
        solver.close()
    assert len(records) == 8 and records[-1].q > 0

    mu_cv, split, last_el = cal["mu_cv"], cal["split_stage"], cal["last_elastic_stage"]
    g_st = band["eps_s_global"]

    def curve(name):
        # the provider's curves, rebuilt from the files: zero through the elastic stages,
        # homogeneous before the localisation stage, linear between the stage values; the
        # band at its localisation increment's value from that increment's start
        values = np.where(np.arange(len(g_st)) < split, band["beta_all"], band[name])
        values[: last_el + 1] = 0.0
        if name != "beta_band":
            return lambda g: np.interp(g, g_st, values)
        x = np.concatenate([[g_st[split - 1]], g_st[split:]])
        y = np.concatenate([[values[split]], values[split:]])
        return lambda g: np.interp(g, x, y) if g > g_st[split - 1] else np.interp(g, g_st, values)

    nn = np.sqrt(((centres[:, None, :] - centres[None, :, :]) ** 2).sum(axis=2)
                 + np.diag(np.full(len(centres), np.inf)))
    spacing = float(np.median(nn.min(axis=1)))
    point, normal, half = fit_plane(centres, in_band, spacing)
    split_calls = 0
    for query, mu, beta in field.calls:
        assert np.allclose(mu, beta + mu_cv, rtol=0, atol=1e-14)
        g = query.global_gamma
        d2 = ((query.points[:, None, :] - centres[None, :, :]) ** 2).sum(axis=2)
        near_band = in_band[np.argmin(d2, axis=1)]
        # beyond the measured region (farther than half an element diagonal from every
        # centre) the band goes on along its fitted plane
        beyond = np.sqrt(d2.min(axis=1)) > 0.5 * np.sqrt(3.0) * spacing
        near_band = np.where(beyond, np.abs((query.points - point) @ normal) <= half, near_band)
        expected = np.where(near_band, curve("beta_band")(g), curve("beta_outside")(g))
        assert np.allclose(beta, expected, rtol=0, atol=1e-12)
        if g > g_st[split - 1]:
            split_calls += 1
            assert COMM.allreduce(int(near_band.sum())) > 0 and COMM.allreduce(int((~near_band).sum())) > 0
    assert COMM.allreduce(split_calls) >= 1, \
        f"the run never reached the localisation stage (gamma {solver.global_gamma:.4f})"
    # the solver holds the split values of the last step at its quadrature points
    assert np.array_equal(solver.beta, field.calls[-1][2])


def test_fig9_brick_mesh_on_the_dic_element_centroids(experiment):
    from granular_ms.continuum import meshes

    root, a = experiment
    centres = a.specimen.to_local(a.centres)
    tagged = meshes.dic_bricks(COMM, centres)
    assert tagged.kind == "grid" and tagged.cell == "hexahedron"
    x = tagged.mesh.geometry.x
    # every FE node is a point of the DIC element lattice inside the cropped region: a kept
    # centroid, or a hole left by elements dropped on a bad node, between kept centroids of
    # its column
    from scipy.spatial import cKDTree

    d, _ = cKDTree(centres).query(x)
    spacing = np.asarray(a.grid.spacing, float)
    lattice = (x - centres.min(axis=0)) / spacing
    assert np.abs(lattice - np.round(lattice)).max() < 1e-6
    for point in x[d > 1e-9]:
        column = centres[np.all(np.abs(centres[:, :2] - point[:2]) < 1e-9, axis=1)]
        assert column[:, 2].min() < point[2] < column[:, 2].max()
    # the bad nodes inside the specimen do not cut the box: it spans the kept region's height
    assert tagged.dimensions["lengths"][2] > 0.5 * (centres[:, 2].max() - centres[:, 2].min())
    nx, ny, nz = tagged.dimensions["nodes"]
    assert nx == ny and nx >= 3 and nz >= 5
    lo, hi = np.array(tagged.dimensions["origin"]), np.array(tagged.dimensions["origin"]) + tagged.dimensions["lengths"]
    # centred on the axis, inside the specimen
    assert abs(lo[0] + hi[0]) <= float(a.grid.spacing.max()) + 1e-12
    assert np.hypot(hi[0], hi[1]) < a.specimen.radius
    with pytest.raises(ValueError, match="element centres"):
        meshes.dic_bricks(COMM, centres[:3])


def test_the_model_strain_is_measured_over_the_dic_elements_as_the_experiment_is():
    """StageRecorder: the mean strain over the quadrature points inside the DIC elements.
    An elastic triaxial run is homogeneous, so over any set of elements it is the sample's,
    with ε_s = q/(3G)."""
    from granular_ms.continuum import meshes
    from granular_ms.continuum.triaxial import Loading, Material, TriaxialSolver
    from granular_ms.workflows.experiment_multiscale import StageRecorder

    h = 0.002
    axis = np.arange(-0.002, 0.0021, h)
    centres = np.array(np.meshgrid(axis, axis, np.arange(0.004, 0.0161, h), indexing="ij")).reshape(3, -1).T
    rec = StageRecorder(2, centres, np.full(3, h))
    tagged = meshes.cylinder(COMM, 0.01, 0.02, size=0.004)
    material = Material(3e6, 0.25)
    solver = TriaxialSolver(tagged, material, Loading(100e3, 0.002, 2), providers.create("constant", mu=2.9, beta=0.0))
    try:
        records = solver.run(rec)
    finally:
        solver.close()
    eps_s, eps_v = rec.region_curves()
    assert eps_s.shape == (3,) and eps_s[0] == 0.0
    last = records[-1]
    assert eps_s[-1] == pytest.approx(last.eps_s, rel=1e-6)
    assert eps_v[-1] == pytest.approx(last.eps_v, rel=1e-6)
    assert eps_s[-1] == pytest.approx(last.q / (3 * material.shear_modulus), rel=1e-6)
    # the region holds points of the central box only
    inside = COMM.allreduce(int(rec._inside.sum()))
    assert 0 < inside < COMM.allreduce(solver.points.n)
    assert np.all(np.abs(solver.points.points[rec._inside, :2]) <= 0.003 + 1e-12)
