"""From DIC displacement fields and the load curve to element strains, the band and its β curve.

:func:`analyse` runs, in order:

1. the fields of stages 1..N on one regular grid (:class:`~granular_ms.dic.grid.RegularGrid`;
   another grid in a later file is an error naming the file and line);
2. the specimen (given or estimated) and the cropping (:func:`~granular_ms.dic.grid.crop`);
3. the load curve (:func:`~granular_ms.dic.calibration.calibrate`): E, G (assumed ν), the
   elastic stages, μ_cv = −q/p at their end, the peak stage;
4. per increment k (stage k−1 → k) and kept element: Δε from Eq. 3.1
   (:func:`~granular_ms.dic.strain.element_strains`; the increment of total fields is
   u_k − u_{k−1}), Δε_v, Δε_s and γ = Σ Δε_s (Fig. 10); the plastic part
   Δε^p = Δε − Δε^e with the elastic part of the load curve's stress increment
   (:mod:`granular_ms.dic.plastic`) and the element's plastic β = Δε_v^p/Δε_s^p;
5. the band (:func:`~granular_ms.dic.band.identify_band`): every kept element of the whole
   specimen whose γ at the last stage exceeds ``threshold``; ``central`` only restricts the
   elements whose β is averaged into the band curve;
6. the localisation stage (:func:`~granular_ms.dic.plastic.localisation_stage`): the first
   plastic stage whose plastic increment concentrates in the band; before it the response is
   homogeneous, from it on band and outside part;
7. the β of each region per increment: by default the **median of its elements' plastic β**,
   insensitive to noisy elements; ``average="volume"`` takes the ratio of the volume-average
   plastic increments instead. The band's is taken over its **core** at each increment: the
   band elements whose plastic Δε_s is at least the band's median. An element that straddles
   the band's edge holds part of the slip, and the trilinear interpolation of a displacement
   that kinks inside it gives it a spurious volume change (on the manufactured sets +0.01 to
   +0.07 of β in the second quartile of the band's shear, and a bias of +0.006 to +0.02 in
   the median over all band elements); the core's median recovers the manufactured band β to
   0.001 (default set) and 0.006 (second family, stages 6–7);
8. μ_cv: by default (``mu_cv_rule="stress-dilatancy"``) Eq. 2.16 on the homogeneous plastic
   stages, μ_cv = Σ w_k (−q_k/p_k − β_k)/Σ w_k with w_k their global plastic Δε_s (the stress
   measured at a scan is on the cone of the increment that ends there); it is the paper's
   −q/p at the end of the elastic stages when the first plastic stage starts at β = 0, and
   differs when it is contractive (β < 0: the material yields at μ_cv + β < μ_cv). The
   paper's value is always reported (``mu_cv_elastic_end``), used with
   ``mu_cv_rule="elastic-end"`` or when no homogeneous plastic stage exists, and a warning
   is raised when the two differ by more than 0.02;
9. the PIV curves: β = 0 in the elastic stages and from the critical-state stage on (default:
   the last stage); before the localisation stage band and outside follow the homogeneous β
   of all kept elements; from it on the band follows its own curve and the outside (the
   elements not in the band and not sharing a face with a band element, which may straddle
   its edge) its own while it flows (median plastic Δε_s at least ``outside_flow`` (0.1) of its median Δε_s and above
   three times the DIC noise, the median plastic Δε_s of the elastic stages); when it stops
   flowing it keeps the friction it had, the measured −q/p at the end of its last plastic
   stage, i.e. β = −q/p − μ_cv there (an elastically unloading block must not yield below the
   stress it carried); μ = β + μ_cv (2.16).

Element β in the per-stage fields is the measured ratio Δε_v/Δε_s of the total increment (no
rule applied; NaN where Δε_s < ``min_shear``); ``beta_plastic`` that of the plastic part.
Tension positive, SI units.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from granular_ms.dic import band as band_mod
from granular_ms.dic import strain
from granular_ms.dic import plastic as plastic_mod
from granular_ms.dic.calibration import (DILATANCY_TOLERANCE, PLASTIC_FRACTION, CurveCalibration,
                                         calibrate)
from granular_ms.dic.calibration import _p_of as cal_p
from granular_ms.dic.dataset import Dataset
from granular_ms.dic.errors import DicError
from granular_ms.dic.grid import Cropping, RegularGrid, Specimen, crop, estimate_specimen
from granular_ms.dic.readers import read_field
from granular_ms.dic.readers.base import NodeField
from granular_ms.dic.readers.loadcurve import LoadCurve
from granular_ms.dic.readers.loadcurve import read as read_load_curve
from granular_ms import tensors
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
        central: average the band's β over its elements in the central region of this fraction
            of radius and height (None: the whole band); the band itself is always found in the
            whole kept specimen; see :mod:`granular_ms.dic.band`.
        confining: confining pressure σ_c (magnitude) for p = −σ_c − q/3.
        poisson: assumed Poisson's ratio for G from the load curve; None (default) measures
            G and K on the elastic stages with the DIC (:mod:`granular_ms.dic.calibration`).
        dilatancy_tolerance, plastic_fraction: thresholds of the elastic-stage rules
            (:mod:`granular_ms.dic.calibration`).
        mu_cv: impose μ_cv instead of −q/p at the end of the elastic stages.
        elastic_stages: impose the number of elastic stages (stages 1..n).
        critical_stage: first stage at critical state (β = 0 there and after); default the last
            stage; 0 means none.
        min_shear: below this Δε_s an element's β is undefined (NaN).
        average: how a region's β is formed from its elements: ``"median"`` (default), the
            median of the elements' plastic β, or ``"volume"``, Δε̄_v^p/Δε̄_s^p of the
            volume-average plastic increment (see the module docstring).
        localisation_ratio: see :mod:`granular_ms.dic.plastic`.
        mu_cv_rule: ``"stress-dilatancy"`` (default) or ``"elastic-end"`` (module docstring).
        outside_flow: the outside flows when its median plastic Δε_s is at least this
            fraction of its median Δε_s.
    """

    kind: str = "incremental"
    margin: float | None = None
    specimen: Specimen | None = None
    threshold: float = band_mod.THRESHOLD
    central: float | None = None
    confining: float | None = None
    poisson: float | None = None
    plastic_fraction: float = PLASTIC_FRACTION
    dilatancy_tolerance: float = DILATANCY_TOLERANCE
    mu_cv: float | None = None
    elastic_stages: int | None = None
    critical_stage: int | None = None
    min_shear: float = 1e-9
    average: str = "median"
    localisation_ratio: float = plastic_mod.LOCALISATION_RATIO
    mu_cv_rule: str = "stress-dilatancy"
    outside_flow: float = 0.1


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
        beta_plastic: ``(N, E)`` Δε_v^p/Δε_s^p of the plastic part of the increment.
        in_band: ``(E,)`` band mask (whole specimen); ``band_averaged`` the band elements
            whose β forms the band curve (those in the central region, if one is set).
        histories: ``{"global", "band", "outside"}`` volume-average histories (raw β).
        curve: the load curve; ``calibration`` what it gave.
        beta_band, beta_outside, beta_all: ``(N + 1,)`` β after the rules (module docstring);
            ``mu_cv`` and μ = β + μ_cv.
        critical_stage: first critical-state stage (0: none).
        split_stage: the localisation stage (band and outside part from it on; N + 1: never).
        localisation: ``(N,)`` band/outside ratio of median Δε_s per increment.
        outside_flowing: ``(N + 1,)`` whether the outside flows at each stage.
        warnings: implausible outcomes, in words (also logged).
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
    beta_plastic: np.ndarray
    in_band: np.ndarray
    band_averaged: np.ndarray
    histories: dict
    curve: LoadCurve
    calibration: CurveCalibration
    beta_band: np.ndarray
    beta_outside: np.ndarray
    beta_all: np.ndarray
    beta_measured: dict
    beta_total: dict
    critical_stage: int
    split_stage: int
    localisation: np.ndarray
    outside_flowing: np.ndarray
    options: Options
    sources: list = field(default_factory=list)
    formats: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)

    @property
    def num_stages(self) -> int:
        return int(self.stages[-1])

    @property
    def mu_cv(self) -> float:
        return self.calibration.mu_cv

    @property
    def peak_stage(self) -> int:
        return self.calibration.peak_stage

    def split_reason(self) -> str:
        """Why band and outside part at :attr:`split_stage`, in words."""
        r = self.options.localisation_ratio
        if self.split_stage > self.num_stages:
            return f"no increment concentrates in the band (median eps_s ratio < {r:g})"
        k = self.split_stage
        return (f"stage {k} is the first plastic stage whose increment concentrates in the band: "
                f"median eps_s of the band / of the rest = {self.localisation[k - 1]:.3g} >= {r:g}"
                + (f" (stage {k - 1}: {self.localisation[k - 2]:.3g})" if k >= 2 else ""))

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
            "outside_flowing": self.outside_flowing.astype(float),
            "beta_band_total": self.beta_total["band"],
            "beta_outside_total": self.beta_total["outside"],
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
            "mu_cv_elastic_end": c.mu_cv_elastic_end,
            "mu_cv_stress_dilatancy": c.mu_cv_stress_dilatancy,
            "homogeneous_stages": list(c.homogeneous_stages),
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
            "elastic_stages": {"last": c.last_elastic_stage, "rule": c.elastic_rule,
                               "reason": c.reason, "dilatancy": list(c.dilatancy),
                               "plastic_fraction": list(c.plastic_fraction),
                               "threshold": c.threshold, "margin": c.margin},
            "elastic_constants": c.elastic_constants_source,
            "split_stage": self.split_stage,
            "localisation": {"ratio": [_finite(v) for v in self.localisation],
                             "threshold": self.options.localisation_ratio,
                             "reason": self.split_reason()},
            "outside_flowing": [bool(v) for v in self.outside_flowing],
            "peak_mu": c.peak_mu,
            "beta": "plastic: dilatancy of the DIC increment less the elastic strain of the "
                    "load curve's stress increment (K, G above)",
            "beta_outside_frozen": float(self.beta_outside[-1]),
            "warnings": list(self.warnings),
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




MU_CV_RULES = ("stress-dilatancy", "elastic-end")


def _mu_cv(cal, curve, rows, beta, plastic_shear, split, options):
    """μ_cv by the rule ``options.mu_cv_rule`` (see the module docstring); the calibration
    with μ_cv, its source and both estimates set."""
    import dataclasses

    elastic_end = cal.mu_cv if options.mu_cv is None else -cal.onset_q / cal.onset_p
    homogeneous = [k for k in range(cal.last_elastic_stage + 1, split)
                   if np.isfinite(beta[k]) and plastic_shear[k - 1] > 0]
    fit = None
    if homogeneous:
        mu = np.array([-curve.q[rows[k]] / cal_p(curve, rows[k], options.confining) for k in homogeneous])
        w = np.array([plastic_shear[k - 1] for k in homogeneous])
        fit = float(np.sum(w * (mu - beta[homogeneous])) / np.sum(w))
    extra = {"mu_cv_elastic_end": elastic_end, "mu_cv_stress_dilatancy": fit,
             "homogeneous_stages": tuple(homogeneous)}
    if options.mu_cv is not None:
        return dataclasses.replace(cal, **extra)
    warnings = list(cal.warnings)
    if options.mu_cv_rule == "stress-dilatancy" and fit is not None:
        source = (f"-q/p - beta of the homogeneous plastic stages {homogeneous}, weighted by "
                  f"their plastic shear (Eq. 2.16; -q/p at the end of the elastic stages is "
                  f"{elastic_end:.4f})")
        value = fit
    else:
        source = "-q/p at the end of the elastic stages"
        value = elastic_end
        if options.mu_cv_rule == "stress-dilatancy":
            source += " (no homogeneous plastic stage for Eq. 2.16)"
    if fit is not None and abs(fit - elastic_end) > 0.02:
        why = ("the first plastic stages are contractive" if fit > elastic_end
               else "the material yields before beta reaches 0")
        warnings.append(f"mu_cv: -q/p at the end of the elastic stages is {elastic_end:.4f}, "
                        f"-q/p - beta of the homogeneous plastic stages {fit:.4f}; "
                        f"{why}; "
                        f"using {value:.4f} ({options.mu_cv_rule})")
        log.warning("CALIBRATION WARNING: %s", warnings[-1])
    log.info("mu_cv = %.4f: %s", value, source)
    return dataclasses.replace(cal, mu_cv=value, mu_cv_source=source, warnings=tuple(warnings), **extra)


def _finite(v):
    v = float(v)
    return v if np.isfinite(v) else None


def _region_beta(beta_p, d_plastic, volumes, mask, average, core_shear=None):
    """``(N + 1,)`` measured plastic β of a region per stage (NaN at stage 0 / when undefined).

    ``core_shear`` (``(N, E)`` plastic Δε_s per increment and element): per increment, only the
    region's elements whose plastic Δε_s is at least the region's median count (the band's core,
    module docstring)."""
    out = np.full(beta_p.shape[0] + 1, np.nan)
    if not mask.any():
        return out

    def members(k: int) -> np.ndarray:
        if core_shear is None:
            return mask
        with np.errstate(all="ignore"):
            shear = core_shear[k]
            median = np.nanmedian(shear[mask])
        return mask & (shear >= median) if np.isfinite(median) else mask

    if average == "median":
        with np.errstate(all="ignore"):
            for k in range(beta_p.shape[0]):
                b = beta_p[k, members(k)]
                if np.isfinite(b).any():
                    out[k + 1] = np.nanmedian(b)
        return out
    for k in range(beta_p.shape[0]):
        m = members(k)
        w = volumes[m] / volumes[m].sum()
        avg = np.einsum("e,eij->ij", w, d_plastic(k)[m])
        ev, es, b = strain.increment_invariants(avg[None])
        out[k + 1] = b[0]
    return out


def analyse(fields: list[NodeField], curve: LoadCurve, options: Options = Options()) -> DicAnalysis:
    """Analyse the displacement fields of stages 1..N (``fields[k-1]`` = stage k)."""
    if options.kind not in ("incremental", "total"):
        raise DicError(f"analysis: kind must be 'incremental' or 'total', found {options.kind!r}")
    if options.average not in AVERAGES:
        raise DicError(f"analysis: average must be one of {AVERAGES}, found {options.average!r}")
    if options.mu_cv_rule not in MU_CV_RULES:
        raise DicError(f"analysis: mu_cv_rule must be one of {MU_CV_RULES}, found {options.mu_cv_rule!r}")
    if not options.localisation_ratio > 1:
        raise DicError(f"analysis: localisation_ratio must be > 1, found {options.localisation_ratio}")
    if not 0 < options.outside_flow < 1:
        raise DicError(f"analysis: outside_flow must lie in (0, 1), found {options.outside_flow}")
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

    stages = np.arange(n_st + 1)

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
    eps_s_p = np.empty((n_st, ne))
    beta_p = np.empty((n_st, ne))

    def increment(k: int) -> np.ndarray:
        """Element strain increments ``(E, 3, 3)`` of stage k → k+1 (row k of ``disp``)."""
        du = disp[k] - disp[k - 1] if options.kind == "total" and k > 0 else disp[k]
        return strain.element_strains(coords, du[conn])

    def plastic_increment(k: int) -> np.ndarray:
        return plastic_mod.plastic_part(increment(k), dq[k], dp[k], cal.shear_modulus,
                                        cal.bulk_modulus)

    w_all = volumes / volumes.sum()
    global_strain = np.zeros((n_st + 1, 3, 3))
    for k in range(n_st):
        d_eps = increment(k)
        eps_v[k], eps_s[k], beta[k] = strain.increment_invariants(d_eps, options.min_shear)
        global_strain[k + 1] = global_strain[k] + np.einsum("e,eij->ij", w_all, d_eps)

    cal = calibrate(curve, stages, confining=options.confining, poisson=options.poisson,
                    global_strain=global_strain, dilatancy_tolerance=options.dilatancy_tolerance,
                    plastic_fraction=options.plastic_fraction, mu_cv=options.mu_cv,
                    elastic_stages=options.elastic_stages)
    rows = [curve.row_of(int(s)) for s in stages]
    dq, dp = plastic_mod.stage_stress_increments(curve, stages)
    for k in range(n_st):
        d_p = plastic_increment(k)
        _, eps_s_p[k], beta_p[k] = strain.increment_invariants(d_p, options.min_shear)
    gamma = np.cumsum(eps_s, axis=0)
    eps_v_total = np.cumsum(eps_v, axis=0)
    timings["strain"] = time.perf_counter() - t

    t = time.perf_counter()
    in_band = band_mod.identify_band(centres, gamma[-1], specimen, options.threshold, None)
    averaged = band_mod.identify_band(centres, gamma[-1], specimen, options.threshold,
                                      options.central)
    # the outside is measured away from the band's edge (band_mod.outside_of)
    outside = band_mod.outside_of(centres, in_band, grid.spacing)
    regions = {"global": np.ones(ne, dtype=bool), "band": averaged, "outside": outside}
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

    raw = {name: _region_beta(beta_p, plastic_increment, volumes, mask, options.average,
                              eps_s_p if name == "band" else None)
           for name, mask in regions.items()}
    total = {name: _region_beta(beta, increment, volumes, mask, options.average)
             for name, mask in regions.items()}

    critical = n_st if options.critical_stage is None else int(options.critical_stage)
    if not 0 <= critical <= n_st:
        raise DicError(f"analysis: critical_stage must lie in 0..{n_st} (0 = none), found {critical}")
    last_el = cal.last_elastic_stage
    ratios = plastic_mod.localisation_ratios(eps_s_p, in_band)
    split = plastic_mod.localisation_stage(ratios, last_el, options.localisation_ratio)
    warnings = list(cal.warnings)
    if split is None:
        split = n_st + 1
        warnings.append(f"no stage after the elastic ones localises in the band (ratios "
                        f"{', '.join(f'{v:.2f}' for v in ratios)}); the PIVs stay homogeneous")
    with np.errstate(all="ignore"):
        out_med_p = np.nanmedian(eps_s_p[:, outside], axis=1) if outside.any() else np.zeros(n_st)
        out_med = np.nanmedian(eps_s[:, outside], axis=1) if outside.any() else np.ones(n_st)
    # the DIC noise in a plastic shear increment: what the elastic stages show (no plastic
    # strain there), so that a stiff block unloading by less than the noise is not "flowing"
    noise = float(np.nanmedian(eps_s_p[:last_el])) if last_el > 0 else 0.0
    flowing = np.zeros(n_st + 1, dtype=bool)
    flowing[1:] = (out_med_p >= options.outside_flow * out_med) & (out_med_p > 3.0 * noise)

    with np.errstate(all="ignore"):
        w_shear = np.array([float(tensors.deviatoric_strain(
            np.einsum("e,eij->ij", w_all, plastic_increment(k)))) for k in range(n_st)])
    cal = _mu_cv(cal, curve, rows, raw["global"], w_shear, split, options)
    warnings += [w for w in cal.warnings if w not in warnings]
    b_all = np.array(raw["global"], float)
    b_all[stages <= last_el] = 0.0
    if critical > 0:
        b_all[stages >= critical] = 0.0
    b_all[0] = 0.0
    b_band, b_out = b_all.copy(), b_all.copy()
    flowing[:split] = True
    flowing[: last_el + 1] = False
    p_stage_or_conf = [cal_p(curve, r, options.confining) for r in rows]
    for k in range(split, n_st + 1):
        b_band[k] = 0.0 if (critical > 0 and k >= critical) else raw["band"][k]
        if flowing[k] and np.isfinite(raw["outside"][k]):
            b_out[k] = raw["outside"][k]
        elif flowing[k - 1]:
            # a block that stops flowing keeps the friction it had: the measured −q/p at the
            # end of its last plastic stage (2.16 with the stress it was flowing at)
            b_out[k] = -curve.q[rows[k - 1]] / p_stage_or_conf[k - 1] - cal.mu_cv
        else:
            b_out[k] = b_out[k - 1]
    for name, b in (("band", b_band), ("outside", b_out), ("all", b_all)):
        undefined = [int(s) for s in stages[1:] if not np.isfinite(b[s])]
        if undefined:
            log.warning("beta_%s undefined (no plastic shearing) at stage(s) %s", name, undefined)
    low = [int(k) for k in stages if np.isfinite(b_out[k]) and b_out[k] + cal.mu_cv < 0]
    if low:
        warnings.append(f"mu outside the band is negative at stage(s) {low}")
    a = DicAnalysis(
        grid=grid, specimen=specimen, cropping=cropping, stages=stages, elements=kept,
        centres=centres, volumes=volumes, eps_v=eps_v, eps_s=eps_s, beta=beta, gamma=gamma,
        eps_v_total=eps_v_total, beta_plastic=beta_p, in_band=in_band, band_averaged=averaged,
        histories=histories, curve=curve, calibration=cal, beta_band=b_band,
        beta_outside=b_out, beta_all=b_all, beta_measured=raw, beta_total=total,
        critical_stage=critical, split_stage=int(split), localisation=ratios,
        outside_flowing=flowing, options=options, sources=[f.source for f in fields],
        formats=[f.format for f in fields], timings=timings, warnings=warnings)
    log.info("band: %d of %d elements (threshold %g; beta averaged over %d%s); %s; beta outside "
             "ends at %.4f; mu_cv = %.4f", int(in_band.sum()), ne, options.threshold,
             int(averaged.sum()), f", central {options.central}" if options.central is not None
             else "", a.split_reason(), b_out[-1], cal.mu_cv)
    for w in [w for w in warnings if w not in cal.warnings]:
        log.warning("DIC ANALYSIS WARNING: %s", w)
    return a
