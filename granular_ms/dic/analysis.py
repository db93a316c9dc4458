"""From DIC displacement fields and the load curve to element strains, the band and its β curve.

:func:`analyse` runs, in order:

1. the fields of stages 1..N on one regular grid (:class:`~granular_ms.dic.grid.RegularGrid`;
   another grid in a later file is an error naming the file and line);
2. the specimen (given or estimated) and the cropping (:func:`~granular_ms.dic.grid.crop`);
3. per increment k (stage k−1 → k) and kept element: Δε from Eq. 3.1
   (:func:`~granular_ms.dic.strain.element_strains`; the increment of total fields is
   u_k − u_{k−1}), then Δε_v, Δε_s and β = Δε_v/Δε_s, and γ = Σ Δε_s (Fig. 10);
4. the band (:func:`~granular_ms.dic.band.identify_band`) on γ of the last stage;
5. the volume-average strain increment of the band, of the rest and of all kept elements, as
   :class:`~granular_ms.pivs.PivHistory` objects (β = Δε̄_v/Δε̄_s of the average increment);
   the global accumulated deviatoric strain ε_s,global = Σ Δε_s(Δε̄) of all kept elements;
   the β of each region per increment: by default the **median of its elements' β**, which
   is insensitive to the elements straddling the band edge (their interpolated strain mixes
   band and block kinematics and shows a spurious volume change even for isochoric band
   shear) and to noisy elements; ``average="volume"`` takes the ratio of the volume-average
   increments instead;
6. the load curve (:func:`~granular_ms.dic.calibration.calibrate`): E, G (assumed ν), onset of
   plasticity, μ_cv, elastic stages, peak stage;
7. the PIV curves of the paper: β = 0 for the elastic stages and from the critical-state stage
   on (default: the last stage), β outside the band frozen at its peak-stage value after the
   peak stage, μ = β + μ_cv (2.16).

Element β in the per-stage fields is the measured ratio Δε_v/Δε_s of the element (no rule
applied; NaN where Δε_s < ``min_shear``). Tension positive, SI units.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from granular_ms.dic import band as band_mod
from granular_ms.dic import strain
from granular_ms.dic.calibration import CurveCalibration, calibrate
from granular_ms.dic.dataset import Dataset
from granular_ms.dic.errors import DicError
from granular_ms.dic.grid import Cropping, RegularGrid, Specimen, crop, estimate_specimen
from granular_ms.dic.readers import read_field
from granular_ms.dic.readers.base import NodeField
from granular_ms.dic.readers.loadcurve import LoadCurve
from granular_ms.dic.readers.loadcurve import read as read_load_curve
from granular_ms.pivs import PivHistory

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Options:
    """Settings of :func:`analyse` (lengths in m, stresses in Pa).

    Attributes:
        kind: ``"incremental"`` or ``"total"`` displacement fields.
        margin: crop elements with a node closer than this to the platens or the membrane;
            default one node spacing (the largest of the three).
        specimen: the specimen geometry; default estimated from the good nodes.
        threshold: band threshold on the accumulated deviatoric strain (0.15, the paper's).
        central: look for the band in the central region of this fraction of radius and height
            (None: the whole kept specimen); see :mod:`granular_ms.dic.band`.
        confining: confining pressure σ_c (magnitude) for p = −σ_c − q/3.
        poisson: assumed Poisson's ratio for G from the load curve.
        fit_fraction, onset_tolerance: see :mod:`granular_ms.dic.calibration`.
        mu_cv: impose μ_cv instead of −q/p at the onset of plasticity.
        elastic_stages: impose the number of elastic stages (stages 1..n).
        critical_stage: first stage at critical state (β = 0 there and after); default the last
            stage; 0 means none.
        min_shear: below this Δε_s an element's β is undefined (NaN).
        average: how a region's β is formed from its elements: ``"median"`` (default), the
            median of the elements' β, or ``"volume"``, Δε̄_v/Δε̄_s of the volume-average
            increment (see the module docstring).
    """

    kind: str = "incremental"
    margin: float | None = None
    specimen: Specimen | None = None
    threshold: float = band_mod.THRESHOLD
    central: float | None = None
    confining: float | None = None
    poisson: float = 0.3
    fit_fraction: float = 0.3
    onset_tolerance: float = 0.02
    mu_cv: float | None = None
    elastic_stages: int | None = None
    critical_stage: int | None = None
    min_shear: float = 1e-9
    average: str = "median"


AVERAGES = ("median", "volume")


@dataclass(eq=False)
class DicAnalysis:
    """Everything :func:`analyse` found. Per-element arrays are over the kept elements.

    Attributes:
        grid, specimen, cropping: the grid, the specimen geometry and what was dropped.
        stages: ``(N + 1,)`` stage numbers 0..N.
        elements: ``(E,)`` numbers of the kept elements (grid numbering).
        centres: ``(E, 3)`` element centres, m (DIC frame).
        volumes: ``(E,)`` element volumes, m³.
        eps_v, eps_s, beta: ``(N, E)`` Δε_v, Δε_s and β of the increment ending at stage k
            (row k − 1).
        gamma: ``(N, E)`` accumulated Σ Δε_s up to stage k; ``eps_v_total`` the same for Δε_v.
        in_band: ``(E,)`` band mask.
        histories: ``{"global", "band", "outside"}`` volume-average histories (raw β).
        curve: the load curve; ``calibration`` what it gave.
        beta_band, beta_outside, beta_all: ``(N + 1,)`` β after the rules (module docstring);
            ``mu_cv`` and μ = β + μ_cv.
        critical_stage: first critical-state stage (0: none).
        sources: the files read, by stage.
    """

    grid: RegularGrid
    specimen: Specimen
    cropping: Cropping
    stages: np.ndarray
    elements: np.ndarray
    centres: np.ndarray
    volumes: np.ndarray
    eps_v: np.ndarray
    eps_s: np.ndarray
    beta: np.ndarray
    gamma: np.ndarray
    eps_v_total: np.ndarray
    in_band: np.ndarray
    histories: dict
    curve: LoadCurve
    calibration: CurveCalibration
    beta_band: np.ndarray
    beta_outside: np.ndarray
    beta_all: np.ndarray
    beta_measured: dict
    critical_stage: int
    options: Options
    sources: list = field(default_factory=list)
    formats: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)

    @property
    def num_stages(self) -> int:
        return int(self.stages[-1])

    @property
    def mu_cv(self) -> float:
        return self.calibration.mu_cv

    @property
    def peak_stage(self) -> int:
        return self.calibration.peak_stage

    @property
    def eps_s_global(self) -> np.ndarray:
        """``(N + 1,)`` accumulated deviatoric strain of the whole kept specimen."""
        return self.histories["global"].gamma

    def band_table(self) -> dict[str, np.ndarray]:
        """The columns of ``band_beta.csv``, one row per stage 0..N."""
        h = self.histories
        return {
            "stage": self.stages,
            "eps_s_global": self.eps_s_global,
            "beta_band": self.beta_band,
            "beta_outside": self.beta_outside,
            "beta_all": self.beta_all,
            "mu_band": self.beta_band + self.mu_cv,
            "mu_outside": self.beta_outside + self.mu_cv,
            "beta_band_measured": self.beta_measured["band"],
            "beta_outside_measured": self.beta_measured["outside"],
            "beta_all_measured": self.beta_measured["global"],
            "beta_band_volume_average": h["band"].beta,
            "gamma_band": h["band"].gamma,
            "eps_v_global": h["global"].eps_v,
            "axial_strain": self.curve.axial_strain[[self.curve.row_of(int(s)) for s in self.stages]],
            "deviator_stress": self.curve.q[[self.curve.row_of(int(s)) for s in self.stages]],
        }

    def summary(self) -> dict:
        """The content of ``calibration.json`` (JSON-ready)."""
        c = self.calibration
        return {
            "mu_cv": c.mu_cv,
            "mu_cv_source": c.mu_cv_source,
            "shear_modulus": c.shear_modulus,
            "young_modulus": c.young_modulus,
            "bulk_modulus": c.bulk_modulus,
            "poisson": c.poisson,
            "dropped_nodes": self.cropping.report["dropped_nodes"],
            "band_elements": int(self.in_band.sum()),
            "elements": int(len(self.elements)),
            "peak_stage": c.peak_stage,
            "peak_q": c.peak_q,
            "last_elastic_stage": c.last_elastic_stage,
            "critical_stage": self.critical_stage,
            "last_stage": self.num_stages,
            "onset": {"line": c.onset_record, "axial_strain": c.onset_axial_strain,
                      "q": c.onset_q, "p": c.onset_p},
            "elastic_fit_records": c.fit_records,
            "beta_outside_frozen": float(self.beta_outside[-1]),
            "band": {"threshold": self.options.threshold, "central": self.options.central,
                     "average": self.options.average},
            "displacements": self.options.kind,
            "specimen": self.specimen.as_dict(),
            "grid": {"nodes": list(self.grid.shape), "spacing": self.grid.spacing.tolist(),
                     "x0": [float(self.grid.x[0]), float(self.grid.y[0]), float(self.grid.z[0])]},
            "cropping": self.cropping.report,
            "formats": sorted(set(self.formats)),
            "files": [str(p) for p in self.sources],
            "load_curve": str(self.curve.source),
            "units": "SI (m, Pa); tension positive; beta > 0 dilative",
            "timings_s": self.timings,
        }


def read_fields(dataset: Dataset) -> list[NodeField]:
    """Read every stage file of a data set (with its status and voxel options)."""
    return [read_field(path, dataset.format, voxel_size=dataset.voxel_size,
                       min_status=dataset.min_status, min_cc=dataset.min_cc)
            for path in dataset.files]


def analyse_dataset(dataset: Dataset, **options) -> DicAnalysis:
    """:func:`analyse` on a data set read from disk; ``options`` as :class:`Options`."""
    t0 = time.perf_counter()
    fields = read_fields(dataset)
    curve = read_load_curve(dataset.load_curve)
    t_read = time.perf_counter() - t0
    options.setdefault("kind", dataset.kind)
    if options.get("confining") is None and dataset.confining is not None:
        options["confining"] = dataset.confining
    if options.get("specimen") is None and dataset.specimen is not None:
        try:
            options["specimen"] = Specimen.from_dict({"estimated": False, **dataset.specimen})
        except (KeyError, TypeError, ValueError) as exc:
            raise DicError(f"{dataset.root}: dic.json 'specimen' needs centre_x, centre_y, "
                           f"radius, z_bottom, z_top in m ({exc})") from None
    result = analyse(fields, curve, Options(**options))
    result.timings = {"read": t_read, **result.timings}
    return result


def _rules(raw: np.ndarray, last_elastic: int, critical: int) -> np.ndarray:
    beta = np.array(raw, float)
    stages = np.arange(len(beta))
    beta[stages <= last_elastic] = 0.0
    if critical > 0:
        beta[stages >= critical] = 0.0
    return beta


def analyse(fields: list[NodeField], curve: LoadCurve, options: Options = Options()) -> DicAnalysis:
    """Analyse the displacement fields of stages 1..N (``fields[k-1]`` = stage k)."""
    if options.kind not in ("incremental", "total"):
        raise DicError(f"analysis: kind must be 'incremental' or 'total', found {options.kind!r}")
    if options.average not in AVERAGES:
        raise DicError(f"analysis: average must be one of {AVERAGES}, found {options.average!r}")
    if not fields:
        raise DicError("analysis: no displacement fields")
    timings = {}
    t = time.perf_counter()
    grid, order0 = RegularGrid.from_field(fields[0])
    nn = grid.num_nodes
    n_st = len(fields)
    disp = np.empty((n_st, nn, 3))
    good = np.empty((n_st, nn), dtype=bool)
    for k, f in enumerate(fields):
        order = order0 if k == 0 else grid.locate(f)
        disp[k, order] = f.displacements
        good[k, order] = f.good
    timings["grid"] = time.perf_counter() - t

    t = time.perf_counter()
    specimen = options.specimen or estimate_specimen(grid, good.all(axis=0))
    margin = float(np.max(grid.spacing)) if options.margin is None else float(options.margin)
    cropping = crop(grid, good, specimen, margin, stages=range(1, n_st + 1))
    kept = cropping.kept
    conn = grid.element_nodes()[kept]
    nodes = grid.nodes()
    coords = nodes[conn]
    centres = grid.element_centres()[kept]
    volumes = grid.element_volumes()[kept]
    timings["crop"] = time.perf_counter() - t

    t = time.perf_counter()
    ne = len(kept)
    eps_v = np.empty((n_st, ne))
    eps_s = np.empty((n_st, ne))
    beta = np.empty((n_st, ne))

    def increment(k: int) -> np.ndarray:
        """Element strain increments ``(E, 3, 3)`` of stage k−1 → k (row k of ``disp``)."""
        du = disp[k] - disp[k - 1] if options.kind == "total" and k > 0 else disp[k]
        return strain.element_strains(coords, du[conn])

    for k in range(n_st):
        eps_v[k], eps_s[k], beta[k] = strain.increment_invariants(increment(k), options.min_shear)
    gamma = np.cumsum(eps_s, axis=0)
    eps_v_total = np.cumsum(eps_v, axis=0)
    timings["strain"] = time.perf_counter() - t

    t = time.perf_counter()
    in_band = band_mod.identify_band(centres, gamma[-1], specimen, options.threshold,
                                     options.central)
    regions = {"global": np.ones(ne, dtype=bool), "band": in_band, "outside": ~in_band}
    stages = np.arange(n_st + 1)
    acc = {name: np.zeros((n_st + 1, 3, 3)) for name in regions}
    for k in range(n_st):  # recomputed rather than stored: the memory stays O(E)
        d_eps = increment(k)
        for name, mask in regions.items():
            if mask.any():
                w = volumes[mask] / volumes[mask].sum()
                acc[name][k + 1] = acc[name][k] + np.einsum("e,eij->ij", w, d_eps[mask])
    histories = {name: PivHistory.from_tensors(name, stages, acc[name],
                                               meta={"elements": int(mask.sum())})
                 for name, mask in regions.items()}

    timings["band"] = time.perf_counter() - t
    if options.average == "median":
        raw = {}
        for name, mask in regions.items():
            raw[name] = np.full(n_st + 1, np.nan)
            if mask.any():
                with np.errstate(all="ignore"):
                    b = beta[:, mask]
                    ok = np.isfinite(b).any(axis=1)
                    raw[name][1:][ok] = np.nanmedian(b[ok], axis=1)
    else:
        raw = {name: h.beta for name, h in histories.items()}

    cal = calibrate(curve, stages, confining=options.confining, poisson=options.poisson,
                    fit_fraction=options.fit_fraction, onset_tolerance=options.onset_tolerance,
                    mu_cv=options.mu_cv, elastic_stages=options.elastic_stages)
    critical = n_st if options.critical_stage is None else int(options.critical_stage)
    if not 0 <= critical <= n_st:
        raise DicError(f"analysis: critical_stage must lie in 0..{n_st} (0 = none), found {critical}")
    last_el = cal.last_elastic_stage
    b_band = _rules(raw["band"], last_el, critical)
    b_all = _rules(raw["global"], last_el, critical)
    b_out = _rules(raw["outside"], last_el, 0)
    peak = cal.peak_stage
    b_out[stages > peak] = b_out[peak] if peak > 0 else 0.0
    for name, b in (("band", b_band), ("outside", b_out), ("all", b_all)):
        undefined = [int(s) for s in stages[1:] if not np.isfinite(b[s])]
        if undefined:
            log.warning("beta_%s undefined (no shearing) at stage(s) %s", name, undefined)
    b_band[0] = b_out[0] = b_all[0] = 0.0
    log.info("band: %d of %d elements (threshold %g%s); peak stage %d, beta outside frozen at "
             "%.4f; mu_cv = %.4f", int(in_band.sum()), ne, options.threshold,
             f", central {options.central}" if options.central is not None else "", peak,
             b_out[-1], cal.mu_cv)
    return DicAnalysis(
        grid=grid, specimen=specimen, cropping=cropping, stages=stages, elements=kept,
        centres=centres, volumes=volumes, eps_v=eps_v, eps_s=eps_s, beta=beta, gamma=gamma,
        eps_v_total=eps_v_total, in_band=in_band, histories=histories, curve=curve,
        calibration=cal, beta_band=b_band, beta_outside=b_out, beta_all=b_all, beta_measured=raw,
        critical_stage=critical, options=options, sources=[f.source for f in fields],
        formats=[f.format for f in fields], timings=timings)
