"""What the global load curve gives: elastic constants, the elastic stages, μ_cv, the peak stage.

The rules (docs/dic-calibration.md has the reasoning and the numbers):

- **Elastic stages**, from the DIC when its global strain history is given: stage 1 is taken
  as elastic, and stages 1..n are elastic when the dilatancy ratio Δε_v/Δε_s of the global
  (volume-average) DIC increment of every stage k ≤ n stays within ``dilatancy_tolerance``
  (0.05) of stage 1's, and that of stage n + 1 does not. An elastic increment at constant
  confining pressure has the ratio −G/K whatever its size (−0.46 for ν = 0.3, −0.6 for
  ν = 0.25); plastic flow moves it by the plastic share times (β − (−G/K)), 0.1 to 0.5 in
  sand. The ratio is an average over thousands of elements, so neither DIC noise nor a load
  record that moves a little changes the decision; the load curve's stiffness is not used,
  because a short increment's secant stiffness swings with a small error in q.
  Without the DIC history the load curve decides: the *plastic fraction*
  f_k = 1 − (Δq_k/E)/|Δε_a,k| of stage k's axial strain increment must stay below
  ``plastic_fraction`` (0.5). f_k is reported in both cases.
- **Elastic constants**: with the DIC history and no ``poisson`` given, G and K are measured on
  the elastic stages: q = 3G ε_s and p − p_0 = K ε_v by least squares over stages 0..n (ε_s,
  ε_v of the global DIC strain, q and p of the load curve), so ν is measured too. Otherwise
  Young's modulus E is the least-squares slope of q against −ε_a over the records from stage 0
  up to stage 1 and an assumed ν (0.3 for sand) gives G = E/(2(1 + ν)) and
  K = 2G(1 + ν)/(3(1 − 2ν)).
- **μ_cv** = −q/p at the end of the elastic stages (the paper's rule, 1.5 for Hostun sand at
  100 kPa), p from the ``mean_stress`` column or p = −σ_c − q/3 at confining pressure σ_c.
- **Peak stage**: the DIC stage with the largest q.
- **Plausibility**: a warning when μ_cv is below ``MU_CV_PEAK_RATIO`` of the peak's −q/p (sand's
  peak friction exceeds its critical-state friction by tens of per cent, not by a factor of two),
  and when the decision on the elastic stages lies close to its threshold.

Sign convention: tension positive, so ε_a < 0 and p < 0 in compression; q ≥ 0; Pa.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass, field

import numpy as np

from granular_ms.dic.errors import DicError
from granular_ms.dic.readers.loadcurve import LoadCurve
from granular_ms.pivs import ElasticConstants

log = logging.getLogger(__name__)

#: Default threshold on the plastic fraction of a stage's axial strain increment.
PLASTIC_FRACTION = 0.5
#: Default tolerance on the change of the global DIC dilatancy ratio from stage 1's.
DILATANCY_TOLERANCE = 0.05
#: A decision closer than this fraction of its threshold to it is reported as uncertain.
MARGIN_WARNING = 0.3
#: μ_cv below this fraction of the peak's −q/p is implausible for sand.
MU_CV_PEAK_RATIO = 0.6


@dataclass(frozen=True)
class CurveCalibration:
    """Results of :func:`calibrate` (SI units, tension positive).

    ``plastic_fraction`` holds f_k for the stages 1..N (index k − 1), ``dilatancy`` the global
    DIC Δε_v/Δε_s per stage (empty without the DIC); ``reason`` says in words which stage
    ended the elastic range and why; ``warnings`` lists implausible outcomes.
    """

    young_modulus: float
    shear_modulus: float
    bulk_modulus: float
    poisson: float
    fit_records: int
    onset_record: int
    onset_axial_strain: float
    onset_q: float
    onset_p: float
    mu_cv: float
    mu_cv_source: str
    last_elastic_stage: int
    elastic_source: str
    peak_stage: int
    peak_q: float
    peak_mu: float
    plastic_fraction: tuple
    dilatancy: tuple
    elastic_rule: str
    elastic_constants_source: str
    threshold: float
    margin: float | None
    reason: str
    warnings: tuple = field(default_factory=tuple)
    mu_cv_elastic_end: float | None = None
    mu_cv_stress_dilatancy: float | None = None
    homogeneous_stages: tuple = ()

    def as_dict(self) -> dict:
        return asdict(self)


def _p_of(curve: LoadCurve, row: int, confining: float | None) -> float:
    if np.isfinite(curve.p[row]):
        return float(curve.p[row])
    if confining is None:
        raise DicError(f"{curve.source}: no mean_stress column, so p = -sigma_c - q/3 needs the "
                       "confining pressure (option confining / --confining, Pa, or 'confining' "
                       "in dic.json)")
    return -float(confining) - float(curve.q[row]) / 3.0


def young_modulus(curve: LoadCurve, first_stage_row: int) -> tuple[float, int]:
    """E (Pa) from the records up to stage 1's, and how many records it used."""
    ea, q = curve.axial_strain[:first_stage_row + 1], curve.q[:first_stage_row + 1]
    if ea.size < 2 or np.ptp(ea) == 0:
        raise DicError(f"{curve.source}: no axial strain between stage 0 and stage 1; the elastic "
                       "modulus cannot be measured")
    slope = float(np.polyfit(-ea, q, 1)[0])
    if not slope > 0:
        raise DicError(f"{curve.source}: the slope of q against -axial_strain up to stage 1 is "
                       f"{slope:.4g} Pa <= 0; axial_strain must be tension positive (negative "
                       "in compression) and q >= 0")
    return slope, int(ea.size)


def plastic_fractions(ea: np.ndarray, q: np.ndarray, young: float) -> np.ndarray:
    """f_k = 1 − (Δq_k/E)/|Δε_a,k| of the increments between consecutive stage values."""
    d_ea = np.abs(np.diff(ea))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(d_ea > 0, 1.0 - np.diff(q) / young / d_ea, np.nan)


def _elastic_constants_from_dic(curve, rows, strain, last, confining) -> tuple[float, float]:
    """G, K (Pa) by least squares over stages 0..last: q = 3G ε_s, p − p_0 = K ε_v."""
    from granular_ms import tensors

    eps = np.asarray(strain[: last + 1], float)
    es, ev = tensors.deviatoric_strain(eps), tensors.volumetric_strain(eps)
    q = curve.q[rows[: last + 1]]
    p = np.array([_p_of(curve, r, confining) for r in rows[: last + 1]])
    shear = float(np.dot(es, q - q[0]) / (3.0 * np.dot(es, es)))
    bulk = float(np.dot(ev, p - p[0]) / np.dot(ev, ev))
    if not (shear > 0 and bulk > 0):
        raise DicError(f"{curve.source}: the elastic stages 1..{last} give G = {shear:.4g} Pa, "
                       f"K = {bulk:.4g} Pa from the DIC strain and the load curve; check the "
                       "signs (tension positive) or give poisson / --poisson")
    return shear, bulk


def _dilatancy(strain: np.ndarray) -> np.ndarray:
    """Δε_v/Δε_s of the increments of a strain history ``(N + 1, 3, 3)``."""
    from granular_ms import tensors

    inc = np.diff(np.asarray(strain, float), axis=0)
    es = tensors.deviatoric_strain(inc)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(es > 0, tensors.volumetric_strain(inc) / es, np.nan)


def calibrate(curve: LoadCurve, stages, *, confining: float | None = None,
              poisson: float | None = None, global_strain: np.ndarray | None = None,
              dilatancy_tolerance: float = DILATANCY_TOLERANCE,
              plastic_fraction: float = PLASTIC_FRACTION, mu_cv: float | None = None,
              elastic_stages: int | None = None) -> CurveCalibration:
    """Calibrate from the load curve; ``stages`` are the DIC stages 0..N it must cover.

    ``global_strain`` ``(N + 1, 3, 3)`` is the accumulated volume-average DIC strain of the
    kept elements (tension positive); without it only the load curve is used. ``poisson``
    None measures ν with the DIC (0.3 without it). ``mu_cv`` or ``elastic_stages`` (the
    number of elastic stages after stage 0) override the values found.
    """
    stages = [int(s) for s in stages]
    missing = [s for s in stages if s not in set(curve.stages.tolist())]
    if missing:
        raise DicError(f"{curve.source}: no record for DIC stage(s) {missing} (column 'stage')")
    if len(stages) < 2:
        raise DicError(f"{curve.source}: need stages 0 and at least 1")
    if not 0 < plastic_fraction < 1:
        raise DicError(f"calibration: plastic_fraction must lie in (0, 1), found {plastic_fraction}")
    if not dilatancy_tolerance > 0:
        raise DicError(f"calibration: dilatancy_tolerance must be > 0, found {dilatancy_tolerance}")
    if float(curve.q.max()) <= 0:
        raise DicError(f"{curve.source}: the deviator stress is zero throughout")
    rows = [curve.row_of(s) for s in stages]
    ea_s, q_s = curve.axial_strain[rows], curve.q[rows]
    young, fit_records = young_modulus(curve, rows[1])
    f = plastic_fractions(ea_s, q_s, young)
    n = len(stages) - 1
    dil = _dilatancy(global_strain) if global_strain is not None else np.array([])
    if dil.size and dil.size != n:
        raise DicError(f"calibration: global_strain holds {dil.size + 1} stages, the data {n + 1}")
    peak_stage = max(stages, key=lambda s: (q_s[s], -s))
    margin = None
    if elastic_stages is not None:
        if not 0 <= int(elastic_stages) <= n:
            raise DicError(f"calibration: elastic_stages must lie in 0..{n}, found {elastic_stages}")
        last_elastic = int(elastic_stages)
        rule = "given"
        reason = f"stages 1..{last_elastic} elastic as given"
    elif dil.size:
        rule = "dilatancy of the global DIC increment"
        change = np.abs(dil - dil[0])
        plastic = [k for k in range(2, n + 1) if not change[k - 1] <= dilatancy_tolerance]
        if not plastic:
            raise DicError(f"{curve.source}: every stage's global DIC dilatancy stays within "
                           f"{dilatancy_tolerance:g} of stage 1's ({dil[0]:.3f}); no onset of "
                           "plasticity found (give elastic_stages / --elastic-stages)")
        last_elastic = plastic[0] - 1
        margin = float(np.min(np.abs(change[:last_elastic + 1] - dilatancy_tolerance))) / dilatancy_tolerance
        reason = (f"stage {last_elastic} is the last elastic stage: the global DIC increments of "
                  f"stages 1..{last_elastic} have dilatancy ratios "
                  f"{', '.join(f'{v:.3f}' for v in dil[:last_elastic])} (elastic: constant), "
                  f"stage {last_elastic + 1} has {dil[last_elastic]:.3f}, "
                  f"{change[last_elastic]:.3f} from stage 1's > {dilatancy_tolerance:g}")
    else:
        rule = "plastic fraction of the load curve"
        plastic = [k for k in range(1, n + 1) if not f[k - 1] < plastic_fraction]
        if not plastic:
            raise DicError(f"{curve.source}: every stage increment stays on the elastic line "
                           f"(plastic fraction < {plastic_fraction:g}); no onset of plasticity "
                           "found (give elastic_stages / --elastic-stages)")
        last_elastic = plastic[0] - 1
        margin = float(np.min(np.abs(f[:last_elastic + 1] - plastic_fraction))) / plastic_fraction
        reason = (f"stage {last_elastic} is the last elastic stage: the increments to stages "
                  f"1..{last_elastic} have plastic fractions "
                  f"{', '.join(f'{v:.3f}' for v in f[:last_elastic]) or '-'} < {plastic_fraction:g} "
                  f"and the increment to stage {last_elastic + 1} has {f[last_elastic]:.3f} "
                  f"(f = 1 - (dq/E)/|d eps_a|, E = {young:.4g} Pa from stage 1)")
    if poisson is None and global_strain is not None and last_elastic >= 1:
        shear, bulk = _elastic_constants_from_dic(curve, rows, global_strain, last_elastic, confining)
        elastic = ElasticConstants(bulk=bulk, shear=shear, method="DIC")
        constants_source = f"q = 3G eps_s, p - p0 = K eps_v over the DIC stages 0..{last_elastic}"
    else:
        nu = 0.3 if poisson is None else float(poisson)
        elastic = ElasticConstants.from_shear(young / (2.0 * (1.0 + nu)), nu)
        constants_source = f"E from the load curve up to stage 1, assumed nu = {nu:g}"
    row = rows[last_elastic]
    onset_p = _p_of(curve, row, confining)
    found_mu_cv = -float(q_s[last_elastic]) / onset_p if last_elastic > 0 else float("nan")
    if mu_cv is None and not np.isfinite(found_mu_cv):
        raise DicError(f"{curve.source}: no elastic stage, so mu_cv = -q/p at their end is "
                       "undefined; give mu_cv / --mu-cv")
    peak_mu = -float(q_s[peak_stage]) / _p_of(curve, rows[peak_stage], confining)
    result_mu = float(mu_cv) if mu_cv is not None else found_mu_cv
    warnings = []
    if margin is not None and margin < MARGIN_WARNING:
        warnings.append(f"the elastic stages are uncertain: a stage lies within "
                        f"{100 * margin:.0f} % of the threshold ({reason})")
    if result_mu < MU_CV_PEAK_RATIO * peak_mu:
        warnings.append(f"implausible mu_cv = {result_mu:.3f}: below {MU_CV_PEAK_RATIO:g} of the "
                        f"peak's -q/p = {peak_mu:.3f} (stage {peak_stage}); check the elastic "
                        "stages or give mu_cv")
    if last_elastic >= peak_stage:
        warnings.append(f"the elastic stages reach the peak stage {peak_stage}: no hardening "
                        "stage is left")
    nu_found = elastic.poisson
    result = CurveCalibration(mu_cv_elastic_end=found_mu_cv if np.isfinite(found_mu_cv) else None,
        young_modulus=elastic.young if elastic.method == "DIC" else young,
        shear_modulus=elastic.shear, bulk_modulus=elastic.bulk,
        poisson=float(nu_found), fit_records=fit_records, onset_record=int(curve.lines[row]),
        onset_axial_strain=float(ea_s[last_elastic]), onset_q=float(q_s[last_elastic]),
        onset_p=onset_p, mu_cv=result_mu,
        mu_cv_source="given" if mu_cv is not None else "-q/p at the end of the elastic stages",
        last_elastic_stage=last_elastic, elastic_source=rule, peak_stage=int(peak_stage),
        peak_q=float(q_s[peak_stage]), peak_mu=peak_mu,
        plastic_fraction=tuple(float(v) for v in f), dilatancy=tuple(float(v) for v in dil),
        elastic_rule=rule, elastic_constants_source=constants_source,
        threshold=float(dilatancy_tolerance if dil.size else plastic_fraction),
        margin=margin, reason=reason, warnings=tuple(warnings))
    log.info("load curve: G = %.4g Pa, K = %.4g Pa (nu = %.3f; %s); %s; mu_cv = %.4f (%s); "
             "peak stage %d (-q/p = %.4f)", elastic.shear, elastic.bulk, nu_found,
             constants_source, reason, result.mu_cv, result.mu_cv_source, peak_stage, peak_mu)
    for w in warnings:
        log.warning("CALIBRATION WARNING: %s", w)
    return result
