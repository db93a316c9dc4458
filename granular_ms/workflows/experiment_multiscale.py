"""The paper's second multiscale computation: a triaxial experiment predicted from its 3D-DIC.

:func:`run` goes, as §5 of Andrade et al. (2011):

1. **Data** — a DIC data set (:mod:`granular_ms.dic.dataset` layout). By default a manufactured
   Hostun-like one (:func:`hostun_spec`: an 11 mm × 22 mm cylinder at 100 kPa, 8 stages,
   elastic to about 0.044 axial strain, peak near 0.094, a planar dilatant band after the peak
   whose load is its slab limit, :mod:`granular_ms.dic.slab`; :mod:`granular_ms.dic.synthesize`)
   written into ``OUT/data`` on rank 0; it is kept when ``OUT/data/truth.json`` says it was
   made with the same settings.
2. **Analysis and calibration** (:func:`granular_ms.dic.analysis.analyse_dataset`, rank 0,
   broadcast; the options of a real data set in :class:`ExperimentConfig`): element strains,
   accumulated ε_s per stage (Fig. 10), the elastic stages, G and K, μ_cv, the plastic β of the
   band and outside versus the global ε_s (Fig. 11), the localisation stage; μ = β + μ_cv
   (docs/dic-calibration.md). Written to ``OUT/analysis`` as ``granular-ms dic analyse``
   writes it.
3. **Continuum** — the gmsh cylinder (:func:`granular_ms.continuum.meshes.cylinder`) of the
   specimen's size, tetrahedra (trilinear bricks of the O-grid, not aligned with an inclined
   band, lock and smear it), or ``mesh="dic-bricks"``, bricks on the DIC element centroids
   (:func:`granular_ms.continuum.meshes.dic_bricks`, the paper's Fig. 9); under the confining
   pressure, ``steps_per_stage`` load steps between the axial strains of consecutive DIC
   stages (the load curve's), PIVs from the ``dic`` provider
   (:class:`granular_ms.providers.dic.DicField`: continuous in the global γ, homogeneous before
   the localisation stage, band / outside by location from it on), looked up by default at
   the γ the DIC measured at each step's platen travel (:class:`TravelDrive`; ``drive``), on
   all ranks. By default (``band_law="slip"``) the band's points have, from the localisation
   stage on, plasticity on a slip plane of the DIC band's fitted orientation
   (:class:`granular_ms.continuum.plane_slip.BandSlip`; docs/dic-calibration.md §8), on linear
   tetrahedra; ``"cone-slip"`` keeps their Drucker–Prager cone beside the plane,
   ``"drucker-prager"`` gives them Drucker–Prager alone (quadratic tetrahedra).
4. **Comparison**: q versus ε_s of the experiment (load-curve q at the stages, ε_s of the
   DIC's average strain over its kept elements) and of the model (volume-average q; ε_s and
   ε_v of its average strain over the same elements, :class:`StageRecorder`), relative L2
   difference on the common ε_s range (also q versus axial strain against the full load
   curve, and versus the whole sample's ε_s), peak and final
   q of both and q at every stage; the band: the model's accumulated ε_s at the DIC element
   centres (nearest quadrature point) against the experiment's at stage ``map_stage``, the
   overlap (intersection over union) of the regions where it exceeds ``threshold`` and the
   mean ε_s of both over the measured band. Warnings (the analysis's, and a model q below half
   the measured at a stage) go to the log and to ``summary.json`` (``warnings``, ``flags``).

Files in ``OUT`` (rank 0 writes; SI units, tension positive): ``data/``, ``analysis/``,
``model/curves.csv`` and ``model/summary.json``, ``experiment.csv`` (stage curves),
``comparison.csv``, ``band_stage_K.csv`` (per DIC element: accumulated ε_s measured and
modelled), ``fig10_eps_s_stages.png``, ``fig11_beta.png``, ``fig12_response.png``,
``fig13_eps_s_stage_K.png`` and ``summary.json``.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granular_ms.workflows.compare import relative_l2
from granular_ms.workflows.parallel import on_root

log = logging.getLogger(__name__)


#: The FE meshes: the gmsh cylinder, or bricks on the DIC element centroids (the paper's Fig. 9).
MESHES = ("cylinder", "dic-bricks")
#: What drives the PIV look-up: the γ of the DIC's measured region, or of the whole sample, or
#: the γ the DIC measured at the platen's travel (:class:`TravelDrive`).
DRIVES = ("measured-region", "sample", "travel")
#: A model q below this fraction of the measured one at a stage is flagged.
LOW_Q_FRACTION = 0.5
#: The law of the band's points once the band forms: a slip plane on the DIC's band plane
#: (:class:`granular_ms.continuum.plane_slip.BandSlip`), that plane beside the Drucker–Prager
#: cone of the same μ, β (:mod:`granular_ms.continuum.cone_plane`), or Drucker–Prager like the rest.
BAND_LAWS = ("slip", "cone-slip", "drucker-prager")
#: The band laws with a slip plane.
SLIP_LAWS = ("slip", "cone-slip")
#: The slip plane's overstress modulus over G (docs/dic-calibration.md §8): with every band
#: point slipping, the share of the slip across the band's thickness is otherwise free, and
#: Newton fails where the band forms; at 0.1 G the overstress of a load step (Δλ ≈ 0.01–0.05)
#: is 0.1–0.5 % of G, up to a tenth of the band's shear traction.
SLIP_VISCOSITY = 0.1
#: Factors of that viscosity each converged step of the slip band is solved again with, down to
#: the rate-independent plane (docs/dic-calibration.md §8): the state kept is that of the
#: smallest that converges, so the overstress only remains where Newton needs it.
SLIP_RELAXATION = (0.3, 0.1, 0.03, 0.0)


@dataclass(frozen=True)
class ExperimentConfig:
    """Settings of the experiment multiscale demo (SI units).

    ``data`` is a DIC data set directory, or None for the manufactured one (``spacing`` voxels
    between DIC nodes, ``seed``); the rest set the analysis (None: found on the data or read
    from its dic.json), the mesh (``mesh_size`` in m, default the specimen's diameter over
    ``mesh_divisions``) and the comparison (see the module docstring).
    """

    data: str | None = None
    spacing: int = 50
    seed: int = 0
    threshold: float = 0.15
    poisson: float | None = None
    central: float | None = None
    elastic_stages: int | None = None
    mu_cv: float | None = None
    mu_cv_rule: str = "stress-dilatancy"
    voxel_size: float | None = None
    displacements: str | None = None
    confining: float | None = None
    drive: str = "travel"
    mesh: str = "cylinder"
    mesh_size: float | None = None
    mesh_divisions: float = 5.5
    cell: str = "tetrahedron"
    steps_per_stage: int = 4
    map_stage: int = 7
    linear_solver: str = "mumps"
    size_check: bool = True
    band_law: str = "slip"
    band_hardening: bool = True
    displacement_degree: int | None = None

    def __post_init__(self):
        if self.drive not in DRIVES:
            raise ValueError(f"experiment multiscale: drive must be one of {DRIVES}, found {self.drive!r}")
        if self.band_law not in BAND_LAWS:
            raise ValueError(f"experiment multiscale: band_law must be one of {BAND_LAWS}, found {self.band_law!r}")
        if self.mesh not in MESHES:
            raise ValueError(f"experiment multiscale: mesh must be one of {MESHES}, found {self.mesh!r}")
        if int(self.steps_per_stage) < 1:
            raise ValueError(f"experiment multiscale: steps_per_stage must be >= 1, found {self.steps_per_stage}")
        if not self.threshold > 0:
            raise ValueError(f"experiment multiscale: threshold must be > 0, found {self.threshold}")
        if self.displacement_degree not in (None, 1, 2):
            raise ValueError("experiment multiscale: displacement_degree must be 1 or 2, found "
                             f"{self.displacement_degree!r}")
        if int(self.map_stage) < 1:
            raise ValueError(f"experiment multiscale: map_stage must be >= 1, found {self.map_stage}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def hostun_spec(spacing: int = 50, seed: int = 0):
    """A manufactured Hostun-like test (:class:`granular_ms.dic.synthesize.Spec`).

    11 mm × 22 mm at 100 kPa; G = 2.6 MPa (E = 6.76 MPa, ν = 0.3) and μ_cv = 1.5, so the
    response is elastic up to q = 300 kPa at an axial strain of 0.044 (2 stages); 2 homogeneous
    plastic stages of 0.025 axial strain (β = 0.11, 0.32) bring the peak (μ ≈ 1.82,
    q ≈ 463 kPa) near 0.094; then 4 stages of a 3 mm band dipping 65°, the last at critical
    state (β = 0). The load after the peak is the band's slab limit
    (:mod:`granular_ms.dic.slab`), 406 kPa down to 379 kPa at critical state: a Drucker–Prager
    band with μ_cv = 1.5 cannot carry less at any dip (the homogeneous flow stress of μ_cv,
    300 kPa, is out of its reach), and 65° is the dip where it softens most. Its β falls from
    0.32 to 0.03 as the band forms, then to 0.015, 0.007 and 0 at critical state: the cylinder
    with these PIVs carries 7–13 % less than the slab limit of a more dilatant band, since its
    outside, at the peak's friction, yields where the band meets the boundary
    (docs/dic-calibration.md §7, ``benchmarks/band_capacity.py``).
    """
    from granular_ms.dic.synthesize import Spec

    return Spec(diameter=0.011, height=0.022, confining=100e3, young=6.76e6, poisson=0.3,
                mu_cv=1.5, elastic_stages=2, hardening_stages=2, hardening_increment=-0.025,
                band_stages=4, band_increment=0.05, band_dip=65.0, band_thickness=0.003,
                beta_gamma=(0.0, 0.036, 0.05, 0.073, 0.12, 0.17, 0.25),
                beta_values=(0.0, 0.33, 0.1, 0.03, 0.015, 0.007, 0.0),
                band_load="slab", spacing=int(spacing), seed=int(seed))


def ensure_data(directory: Path, spec) -> bool:
    """Write the manufactured data set of ``spec`` into ``directory`` unless it is there.

    Returns True when an existing one was kept."""
    from granular_ms.dic.synthesize import TRUTH, synthesize

    truth = directory / TRUTH
    wanted = json.loads(json.dumps({k: (list(v) if isinstance(v, tuple) else v)
                                    for k, v in dataclasses.asdict(spec).items()}))
    if truth.exists() and json.loads(truth.read_text()).get("spec") == wanted:
        log.info("DIC data: keeping the manufactured data set in %s", directory)
        return True
    synthesize(directory, spec, overwrite=True)
    return False


def analyse(data: Path, cfg: ExperimentConfig):
    from granular_ms.dic.analysis import analyse_dataset
    from granular_ms.dic.dataset import open_dataset

    dataset = open_dataset(data, displacements=cfg.displacements, voxel_size=cfg.voxel_size,
                           confining=cfg.confining)
    return analyse_dataset(dataset, threshold=cfg.threshold, poisson=cfg.poisson,
                           central=cfg.central, elastic_stages=cfg.elastic_stages,
                           mu_cv=cfg.mu_cv, mu_cv_rule=cfg.mu_cv_rule, confining=cfg.confining)


def stage_axial_strains(a) -> np.ndarray:
    """Axial strain magnitude of DIC stages 0..N (from the load curve) ``(N + 1,)``."""
    rows = [a.curve.row_of(int(k)) for k in a.stages]
    return np.abs(a.curve.axial_strain[rows] - a.curve.axial_strain[rows[0]])


def schedule(stage_strains: np.ndarray, steps_per_stage: int) -> np.ndarray:
    """End-of-step axial strains: ``steps_per_stage`` equal steps between consecutive stages."""
    n = int(steps_per_stage)
    parts = [stage_strains[k - 1] + (stage_strains[k] - stage_strains[k - 1]) * np.arange(1, n + 1) / n
             for k in range(1, len(stage_strains))]
    out = np.concatenate(parts)
    out[n - 1::n] = stage_strains[1:]
    return out


class MeasuredRegionDrive:
    """The PIV field driven by the accumulated γ of the region the DIC measures.

    The DIC's global ε_s is the average over its cropped elements, where a band fills a larger
    share than in the whole specimen (default set: 41 % of the cropped elements against about a
    third of the cylinder); the model's whole-sample γ then runs behind the curves' γ once the
    band forms. This wrapper hands the field, as the global γ, the mean accumulated γ of the
    quadrature points within half an element diagonal of a DIC element centre (summed over all
    ranks, so the result does not depend on their number).
    """

    def __init__(self, field, centres, reach: float, comm):
        from scipy.spatial import cKDTree

        self.field, self.comm, self.reach = field, comm, float(reach)
        self.drive = field.drive
        self._tree = cKDTree(np.asarray(centres, float))
        self._inside = None

    def __call__(self, query):
        import dataclasses as dc

        if self._inside is None or self._inside.size != len(query.gamma):
            d, _ = self._tree.query(np.asarray(query.points, float))
            self._inside = d <= self.reach
        sums = np.array([float(np.sum(query.gamma[self._inside])), float(self._inside.sum())])
        sums = self.comm.allreduce(sums)
        g = sums[0] / sums[1] if sums[1] > 0 else float(query.global_gamma)
        return self.field(dc.replace(query, global_gamma=g))


class TravelDrive:
    """The PIV field driven by the platen's travel: at each load step, the global γ the DIC
    measured at the step's end axial strain (linear in the axial strain between the stages).

    The model's own γ follows its band only once the band slips, and a band whose friction
    is looked up by that γ holds the peak's friction while it does not: the sample then hardens
    on through the softening stages. Looked up by the travel, the band's friction at a step is
    the experiment's at the same shortening, as in the paper, where each load increment takes
    the PIVs of its DIC increment. Wraps a :class:`DicField` without ``predict`` (the step's end
    is known, not predicted).

    ``step_strains`` are the axial strains at the start of the run and at the end of every
    step ``(steps + 1,)``, ``stage_strains`` those of the DIC stages ``(N + 1,)``, ``gamma`` the
    DIC's global γ at its stages ``(N + 1,)``.
    """

    def __init__(self, field, step_strains, stage_strains, gamma):
        if getattr(field, "predict", False):
            raise ValueError("experiment multiscale: the travel drive gives the step's end γ; "
                             "its DIC field must not predict it (predict=False)")
        self.field, self.drive = field, field.drive
        self.step_strains = np.asarray(step_strains, float)
        self.stage_strains = np.asarray(stage_strains, float)
        self.gamma = np.asarray(gamma, float)

    def __call__(self, query):
        import dataclasses as dc

        g = float(np.interp(self.step_strains[int(query.stage)], self.stage_strains, self.gamma))
        return self.field(dc.replace(query, global_gamma=g))


class StageRecorder:
    """Solver writer: after every step the global γ and the mean strain of the region the DIC
    measures; the point γ at one step (rank-local).

    The experiment's ε_s and ε_v are those of the DIC's average strain over its kept elements,
    a cropped part of the specimen where a band fills a larger share than in the whole of it
    (default set: 41 % of the elements). The model is measured the same way: the volume
    average of its strain over the quadrature points inside those elements (boxes of one node
    spacing around the element centres), summed over all ranks.
    """

    def __init__(self, map_step: int, centres: np.ndarray | None = None, spacing=None):
        self.map_step = int(map_step)
        self.global_gamma: list[float] = []
        self.region_strain: list[np.ndarray] = []
        self.points = self.gamma = None
        self._centres = None if centres is None else np.asarray(centres, float)
        self._spacing = None if spacing is None else np.asarray(spacing, float)
        self._inside = None

    def _region(self, solver) -> np.ndarray:
        from scipy.spatial import cKDTree

        if self._inside is None:
            tree = cKDTree(self._centres / self._spacing)
            d, _ = tree.query(solver.points.points / self._spacing, p=np.inf)
            self._inside = d <= 0.5
        return self._inside

    def write(self, solver, step: int) -> None:
        self.global_gamma.append(float(solver.global_gamma))
        if self._centres is not None:
            inside = self._region(solver)
            w = solver.points.volumes[inside]
            local = np.concatenate([np.tensordot(w, solver.eps[inside], axes=(0, 0)), [w.sum()]])
            total = solver.comm.allreduce(local)
            self.region_strain.append(total[:-1] / total[-1] if total[-1] > 0 else np.full(6, np.nan))
        if step == self.map_step:
            self.points = solver.points.points.copy()
            self.gamma = solver.gamma.copy()

    def region_curves(self) -> tuple[np.ndarray, np.ndarray] | None:
        """ε_s and ε_v of the measured region after steps 0..N, or None without a region."""
        from granular_ms import tensors

        if not self.region_strain:
            return None
        eps = np.array(self.region_strain)
        return tensors.deviatoric_strain(eps), tensors.volumetric_strain(eps)


class SlipOnceFormed:
    """The PIV field that switches a band law's slip plane on with the band: after each query
    of ``field`` (which may wrap ``dic``), ``law.active`` is whether ``dic`` (the
    :class:`~granular_ms.providers.dic.DicField`) answered for a step of the localisation
    stage or later. A step that is cut keeps its answer, so the switch holds over its halves.

    With ``hardening`` (:class:`~granular_ms.dic.band_hardening.HardeningBand`: a band that
    forms before the peak) and ``steps_per_stage`` (the equal load steps of each DIC stage,
    :func:`schedule`), the load steps of its stages give the band's plane its friction at each band
    point's own γ at the step's end: ``law.friction`` from the γ predicted there (the accepted
    γ plus the last step's Δε_s at the point), and ``law.hardening``, the friction at the γ of
    the step's own increment, which the law's fixed-point passes then converge to. Over the
    stage after the peak the friction goes, linearly in the stage's steps, from each point's
    last hardening value to the slip friction μ_p(μ, β) of the band's PIVs at the stage's end
    (``dic``'s band curve there): the band softens from where it stands at the peak, not from the slip
    friction of the peak's PIVs, which lies above the friction it flows at in the mixed mode
    it formed in. Other steps: the law's own μ_p(μ, β).
    """

    def __init__(self, field, dic, law, hardening=None, steps_per_stage: int = 1):
        self.field, self.dic, self.law = field, dic, law
        self.drive = getattr(field, "drive", "global")
        self.hardening = hardening
        self.steps_per_stage = int(steps_per_stage)
        self._last: np.ndarray | None = None  # each band point's friction at the last hardening step

    def __call__(self, query):
        answer = self.field(query)
        self.law.active = bool(self.dic.formed)
        if self.law.hardening is not None and self.law.friction is not None:
            self._last = self.law.friction  # where the last step's passes left it
        self.law.hardening = None
        self.law.friction = self._friction(query) if self.law.active else None
        return answer

    def _stage_of(self, step: int) -> tuple[int, float]:
        """The DIC stage of load step ``step`` (from 1) and how far the step takes it (0, 1]."""
        n = self.steps_per_stage
        stage = -(-step // n)
        return stage, (step - (stage - 1) * n) / n

    def _friction(self, query) -> np.ndarray | None:
        from granular_ms import tensors
        from granular_ms.continuum.plane_slip import slip_friction

        h = self.hardening
        if h is None or self.law.mask is None:
            return None
        stage, s = self._stage_of(int(query.stage))
        band = self.law.mask
        m = int(band.sum())
        if h.first_stage <= stage <= h.last_stage:
            start = np.asarray(query.gamma, float)[band]
            predicted = start
            if query.strain_increment is not None:
                predicted = start + tensors.deviatoric_strain(np.asarray(query.strain_increment, float)[band])
            self.law.hardening = lambda deps: h.friction_at(start + tensors.deviatoric_strain(deps))
            return h.friction_at(predicted)
        if stage == h.last_stage + 1:
            start = self._last if self._last is not None and self._last.shape == (m,) \
                else np.full(m, h.friction[-1])
            beta = float(self.dic.curve("beta_band", np.array([self.dic.gamma[stage]]))[0])
            return (1.0 - s) * start + s * float(slip_friction(beta + self.dic.mu_cv, beta))
        return None


def band_slip_law(dic, material, options, cone: bool = False):
    """The :class:`~granular_ms.continuum.plane_slip.BandSlip` law of a DIC field: its band
    points and the normal of the band's fitted plane (``cone``: the cone beside the plane)."""
    from granular_ms.continuum.plane_slip import BandSlip

    if dic.plane is None:
        raise ValueError("experiment multiscale: a slip band law needs the band's fitted plane, and "
                         "fewer than 3 columns of DIC elements cross the band")
    return BandSlip(material.bulk_modulus, material.shear_modulus, dic.band_of, dic.plane[1],
                    options.tangent, active=False, viscosity=SLIP_VISCOSITY * material.shear_modulus,
                    relax=SLIP_RELAXATION, cone=cone)


def band_hardening(a, dic, cfg: ExperimentConfig, rank: int = 0):
    """The :class:`~granular_ms.dic.band_hardening.HardeningBand` of a band that forms before
    the peak on the DIC field's fitted plane, or None (after the peak, or
    ``cfg.band_hardening`` false); logged."""
    from granular_ms.dic.band_hardening import hardening_band

    if not cfg.band_hardening or dic.plane is None:
        return None
    h = hardening_band(a, dic.plane[1])
    if h is not None and rank == 0:
        log.info("band hardening: the band forms before the peak; over stages %d..%d its plane's "
                 "friction follows its own gamma: %s at gamma %s", h.first_stage, h.last_stage,
                 np.round(h.friction, 4).tolist(), np.round(h.gamma, 4).tolist())
    return h


def displacement_degree(cfg: ExperimentConfig) -> int | None:
    """The displacement degree of the model: ``cfg.displacement_degree``, or by default linear
    on tetrahedra with the slip band (docs/dic-calibration.md §8: on quadratic tetrahedra the
    plane's normal traction oscillates between an element's points and the cohesionless plane
    opens wherever it turns tensile), else the solver's default (None)."""
    if cfg.displacement_degree is not None:
        return int(cfg.displacement_degree)
    if cfg.band_law in SLIP_LAWS and cfg.cell == "tetrahedron" and cfg.mesh == "cylinder":
        return 1
    return None


def _check_size(a, cfg: ExperimentConfig, size: float, steps: int, comm) -> None:
    """Refuse a cylinder too large for the machine before meshing it (the specimen's size is
    known only once the data set is read); the same estimate on every rank."""
    from granular_ms import estimate

    mesh = {"kind": "cylinder", "diameter": a.specimen.diameter, "height": a.specimen.height,
            "size": size, "cell": cfg.cell}
    size_of = estimate.continuum_size(mesh, displacement_degree(cfg))
    need = estimate.continuum_resources(size_of, steps, cfg.linear_solver, comm.size)
    available = comm.bcast(estimate.available_memory_mb() if comm.rank == 0 else None, root=0)
    estimate.check_resources(need, f"--mesh-size {size:g}", available)


def solve_model(a, cfg: ExperimentConfig, comm, out_dir: Path | None = None, field=None,
                recorder: StageRecorder | None = None):
    """The gmsh cylinder driven by the DIC PIV field; all ranks. Returns (records, summary, recorder).

    ``field`` replaces the PIV field of the analysis (:class:`DicField` with ``predict=True``,
    wrapped by the drive of ``cfg``) and ``recorder`` the :class:`StageRecorder` of the map
    stage (``benchmarks/band_kinematics.py`` passes its own to keep the model's strains)."""
    from granular_ms.config import RunConfig
    from granular_ms.continuum import meshes
    from granular_ms.multiscale import run_continuum
    from granular_ms.settings import Loading, Material, SolverOptions
    from granular_ms.providers.dic import DicField

    slip = cfg.band_law in SLIP_LAWS
    if field is None:
        # a slip band is the fitted slab, which the cylinder's elements then lie in or out of
        field = DicField.from_analysis(a, predict=cfg.drive != "travel", extend="slab" if slip else "plane")
    dic = field
    strains = stage_axial_strains(a)
    sched = schedule(strains, cfg.steps_per_stage)
    if cfg.drive == "measured-region":
        field = MeasuredRegionDrive(field, a.specimen.to_local(a.centres),
                                    0.5 * float(np.linalg.norm(a.grid.spacing)), comm)
    elif cfg.drive == "travel":
        field = TravelDrive(field, np.concatenate([[0.0], sched]), strains, dic.gamma)
    confining = a.options.confining
    if confining is None:
        raise ValueError("experiment multiscale: the data set gives no confining pressure (dic.json 'confining')")
    c = a.calibration
    loading = Loading(float(confining), float(sched[-1]), len(sched), schedule=tuple(sched))
    if cfg.mesh == "dic-bricks":
        mesh = {"kind": "dic-bricks"}
        tagged = meshes.dic_bricks(comm, a.specimen.to_local(a.centres))
    else:
        size = cfg.mesh_size if cfg.mesh_size is not None else a.specimen.diameter / cfg.mesh_divisions
        if cfg.size_check:
            _check_size(a, cfg, size, len(sched), comm)
        mesh = {"kind": "cylinder", "diameter": a.specimen.diameter, "height": a.specimen.height,
                "size": size, "cell": cfg.cell}
        band = None
        if slip and dic.plane is not None and cfg.cell == "tetrahedron":
            point, normal, half = dic.plane
            band = (point, normal, 2.0 * half)
        tagged = meshes.cylinder(comm, a.specimen.diameter, a.specimen.height, size, cfg.cell, band=band)
    material = Material(c.shear_modulus, c.poisson)
    options = SolverOptions(linear=cfg.linear_solver, displacement_degree=displacement_degree(cfg))
    law = hardening = None
    if slip:
        law = band_slip_law(dic, material, options, cone=cfg.band_law == "cone-slip")
        hardening = band_hardening(a, dic, cfg, comm.rank)
        field = SlipOnceFormed(field, dic, law, hardening, cfg.steps_per_stage)
    run_cfg = RunConfig(mesh=mesh, material=material, loading=loading, solver=options,
                        provider={"name": "dic", "drive": cfg.drive}, output_dir=out_dir,
                        write_xdmf=False, source="experiment multiscale")
    map_stage = min(int(cfg.map_stage), a.num_stages)
    if recorder is None:
        recorder = StageRecorder(map_stage * int(cfg.steps_per_stage), a.specimen.to_local(a.centres),
                                 a.grid.spacing)
    done = run_continuum(run_cfg, comm, out_dir, field=field, mesh=tagged, writer=recorder, law=law)
    summary = dict(done.summary, band_hardening=None if hardening is None else hardening.to_dict())
    return done.records, summary, recorder


def experiment_curves(a) -> dict[str, np.ndarray]:
    """The experiment at its stages: ``stage, eps_a, eps_s, eps_v, gamma, q, beta_band, beta_outside``."""
    rows = [a.curve.row_of(int(k)) for k in a.stages]
    g = a.histories["global"]
    return {"stage": a.stages.astype(float), "eps_a": a.curve.axial_strain[rows],
            "eps_s": g.eps_s, "eps_v": g.eps_v, "gamma": g.gamma, "q": a.curve.q[rows],
            "beta_band": a.beta_band, "beta_outside": a.beta_outside, "beta_all": a.beta_all}


def band_agreement(a, points: np.ndarray, gamma: np.ndarray, stage: int, threshold: float) -> dict:
    """Model γ at the DIC element centres (nearest quadrature point) against the measured one."""
    from scipy.spatial import cKDTree

    centres = a.specimen.to_local(a.centres)
    _, idx = cKDTree(points).query(centres)
    model = gamma[idx]
    measured = a.gamma[stage - 1]
    m, e = model > threshold, measured > threshold
    union = int((m | e).sum())
    inter = int((m & e).sum())
    # the magnitude of the band's shear strain: mean γ over the measured band, both sides
    mean_measured = float(measured[e].mean()) if e.any() else None
    mean_model = float(model[e].mean()) if e.any() else None
    # None (JSON null) where a ratio is undefined: no element above the threshold
    return {"stage": int(stage), "threshold": float(threshold), "overlap": inter / union if union else None,
            "found": inter / int(e.sum()) if e.any() else None,
            "precision": inter / int(m.sum()) if m.any() else None,
            "elements_measured": int(e.sum()), "elements_model": int(m.sum()),
            "mean_eps_s_measured": mean_measured, "mean_eps_s_model": mean_model,
            "mean_eps_s_ratio": mean_model / mean_measured if e.any() and mean_measured else None,
            "model_gamma": model, "measured_gamma": measured}


def run(out: str | Path, cfg: ExperimentConfig = ExperimentConfig(), comm=None) -> dict:
    """The whole demo into ``out`` (see the module docstring); returns ``summary.json``'s content.

    Collective: call on every rank of ``comm`` (default ``MPI.COMM_WORLD``).
    """
    from mpi4py import MPI

    from granular_ms import plots
    from granular_ms.continuum import output as fe_output
    from granular_ms.dic import output as dic_output
    from granular_ms.workflows import experiment_figures as figs
    from granular_ms.workflows.tables import write_table

    comm = MPI.COMM_WORLD if comm is None else comm
    out = Path(out)
    t0 = time.perf_counter()
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    data = Path(cfg.data) if cfg.data is not None else out / "data"
    kept = False
    if cfg.data is None:
        kept = on_root(comm, lambda: ensure_data(data, hostun_spec(cfg.spacing, cfg.seed)), "the manufactured data set")

    def _analyse():
        a = analyse(data, cfg)
        dic_output.write_all(out / "analysis", a)
        return a

    a = on_root(comm, _analyse, "the DIC analysis")
    t_dic = time.perf_counter() - t0
    if comm.rank == 0:
        (out / "model").mkdir(parents=True, exist_ok=True)
    comm.Barrier()
    records, model_summary, rec = solve_model(a, cfg, comm, out / "model")
    t_fe = time.perf_counter() - t0 - t_dic

    pts = comm.gather(rec.points, root=0)
    gam = comm.gather(rec.gamma, root=0)
    summary = None
    if comm.rank == 0:
        points, gamma = np.concatenate(pts), np.concatenate(gam)
        exp = experiment_curves(a)
        # the model's strains measured as the DIC measures the experiment's (StageRecorder)
        es, ev = rec.region_curves()
        es_sample = np.array([r.eps_s for r in records])
        q = np.array([r.q for r in records])
        ea = np.array([r.eps_a for r in records])
        d_q = relative_l2(exp["eps_s"], exp["q"], es, q)
        d_qs = relative_l2(exp["eps_s"], exp["q"], es_sample, q)
        d_qa = relative_l2(-a.curve.axial_strain, a.curve.q, -ea, q)
        d_v = relative_l2(exp["eps_s"], exp["eps_v"], es, ev)
        stage = min(int(cfg.map_stage), a.num_stages)
        band = band_agreement(a, points, gamma, stage, cfg.threshold)
        spp = int(cfg.steps_per_stage)
        # the model's q at the end of each DIC stage (the schedule lands on the stages)
        q_stage = np.array([np.nan] + [float(q[k * spp]) for k in range(1, a.num_stages + 1)])
        warnings = list(a.warnings)
        low = [k for k in range(1, a.num_stages + 1)
               if exp["q"][k] > 0 and q_stage[k] < LOW_Q_FRACTION * exp["q"][k]]
        if low:
            warnings.append(f"the model's q is below {LOW_Q_FRACTION:g} of the measured q at "
                            f"stage(s) {low} (e.g. stage {low[0]}: {q_stage[low[0]] / 1e3:.1f} "
                            f"kPa against {exp['q'][low[0]] / 1e3:.1f} kPa); check the "
                            "calibration (mu_cv, elastic stages)")
        for w in warnings[len(a.warnings):]:
            log.warning("EXPERIMENT MULTISCALE WARNING: %s", w)
        write_table(out / "experiment.csv", exp)
        grid = np.linspace(d_q.x_lo, d_q.x_hi, 201)
        write_table(out / "comparison.csv", {
            "eps_s": grid, "q_experiment": np.interp(grid, exp["eps_s"], exp["q"]),
            "q_model": np.interp(grid, es, q), "eps_v_experiment": np.interp(grid, exp["eps_s"], exp["eps_v"]),
            "eps_v_model": np.interp(grid, es, ev)})
        write_table(out / f"band_stage_{stage}.csv", {
            **{k: v for k, v in zip("xyz", a.centres.T)}, "element": a.elements.astype(float),
            "gamma_measured": band["measured_gamma"], "gamma_model": band["model_gamma"],
            "in_band": a.in_band.astype(float)})
        names = {"fig10": "fig10_eps_s_stages.png", "fig11": "fig11_beta.png",
                 "fig12": "fig12_response.png", "fig13": f"fig13_eps_s_stage_{stage}.png"}
        figs.plot_stages(a, out / names["fig10"])
        figs.plot_beta(a, out / names["fig11"])
        plots.plot_response(
            [("experiment (DIC stages, load curve)", exp["eps_s"], exp["q"], exp["eps_v"]),
             (f"multiscale model (L2 q {100 * d_q.relative_l2:.1f} %)", es, q, ev)],
            out / names["fig12"], markers=True,
            title=f"Triaxial experiment at {a.options.confining / 1e3:g} kPa and its multiscale prediction")
        figs.plot_band_maps(a, band, out / names["fig13"])
        c = a.calibration
        summary = {
            "demo": "experiment-multiscale",
            "config": cfg.to_dict(),
            "ranks": comm.size,
            "data": str(data), "data_kept": kept,
            "stages": a.num_stages,
            "calibration": {"shear_modulus": c.shear_modulus, "poisson": c.poisson,
                            "bulk_modulus": c.bulk_modulus, "mu_cv": c.mu_cv,
                            "peak_stage": c.peak_stage, "last_elastic_stage": c.last_elastic_stage,
                            "elastic_stages_reason": c.reason, "split_stage": a.split_stage,
                            "split_reason": a.split_reason(), "peak_mu": c.peak_mu,
                            "elements": int(len(a.elements)), "band_elements": int(a.in_band.sum()),
                            "dropped_nodes": a.cropping.report["dropped_nodes"]},
            "comparison": {"relative_l2_q": d_q.relative_l2, "eps_s_range": [d_q.x_lo, d_q.x_hi],
                           "relative_l2_q_axial": d_qa.relative_l2,
                           "relative_l2_q_sample_strain": d_qs.relative_l2,
                           "final_eps_s_experiment": float(exp["eps_s"][-1]),
                           "final_eps_s_multiscale": float(es[-1]),
                           "final_eps_s_multiscale_sample": float(es_sample[-1]),
                           "relative_l2_eps_v": d_v.relative_l2,
                           "peak_q_experiment": float(np.max(a.curve.q)), "peak_q_multiscale": float(q.max()),
                           "final_q_experiment": float(exp["q"][-1]), "final_q_multiscale": float(q[-1]),
                           "final_q_relative_difference": float(abs(q[-1] - exp["q"][-1]) / exp["q"][-1]),
                           "q_stages_experiment": exp["q"].tolist(),
                           "q_stages_multiscale": [None if not np.isfinite(v) else float(v) for v in q_stage]},
            "warnings": warnings,
            "flags": {"implausible_calibration": any("implausible" in w or "uncertain" in w for w in a.warnings),
                      "low_model_q": bool(low), "no_localisation": a.split_stage > a.num_stages},
            "band": {k: v for k, v in band.items() if not k.endswith("_gamma")},
            "band_hardening": model_summary.get("band_hardening"),
            "model": {k: model_summary[k] for k in ("steps", "dofs", "newton_iterations", "step_cuts",
                                                    "quadrature_points", "cell", "displacement_degree",
                                                    "wall_time_s")},
            "figures": names,
            "wall_time_s": {"data_and_analysis": t_dic, "continuum": t_fe, "total": time.perf_counter() - t0},
        }
        fe_output.write_json(out / "summary.json", summary, comm)
    return comm.bcast(summary, root=0)


__all__ = ["ExperimentConfig", "StageRecorder", "analyse", "band_agreement", "ensure_data",
           "experiment_curves", "hostun_spec", "run", "schedule", "solve_model", "stage_axial_strains"]
