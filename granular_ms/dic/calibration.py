"""What the global load curve gives: elastic constants, the elastic stages, μ_cv, the peak stage.

The rules (docs/dic-calibration.md has the reasoning and the numbers):

- **Young's modulus** E: least-squares slope of q against −ε_a over the records from stage 0 up
  to stage 1 (the first DIC increment is taken as elastic). A curve known only at the scans
  gives the secant of stage 1. With an assumed Poisson's ratio ν (0.3 for sand),
  G = E / (2(1 + ν)) and K = 2G(1 + ν)/(3(1 − 2ν)).
- **Elastic stages**: per increment k (stage k−1 → k) the *plastic fraction*
  f_k = 1 − (Δq_k / E) / |Δε_a,k|, the share of the axial strain increment the elastic line does
  not explain (0 for an elastic increment, ~1 for plastic flow on a flat curve, > 1 when q
  falls). Stages 1..n are elastic when f_k < ``plastic_fraction`` (0.5) for every k ≤ n and
  f_{n+1} ≥ it. Sand's hardening modulus is a small fraction of E, so f jumps from a few
  per cent to well above one half at the onset: a smooth pre-peak bending of a few per cent,
  or a sample that moves a little, does not move the decision. The margin, min |f_k − 0.5|
  over the stages it rests on, is reported, with a warning when it is below 0.15.
- **μ_cv** = −q/p at the end of the elastic stages (the paper's rule, 1.5 for Hostun sand at
  100 kPa), p from the ``mean_stress`` column or p = −σ_c − q/3 at confining pressure σ_c.
- **Peak stage**: the DIC stage with the largest q.
- **Plausibility**: a warning when μ_cv is below ``MU_CV_PEAK_RATIO`` of the peak's −q/p (sand's
  peak friction exceeds its critical-state friction by tens of per cent, not by a factor of two).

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
#: A decision closer than this to the threshold is reported as uncertain.
MARGIN_WARNING = 0.15
#: μ_cv below this fraction of the peak's −q/p is implausible for sand.
MU_CV_PEAK_RATIO = 0.6


@dataclass(frozen=True)
class CurveCalibration:
    """Results of :func:`calibrate` (SI units, tension positive).

    ``plastic_fraction`` holds f_k for the stages 1..N (index k − 1); ``reason`` says in words
    which stage ended the elastic range and why; ``warnings`` lists implausible outcomes.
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
    threshold: float
    margin: float | None
    reason: str
    warnings: tuple = field(default_factory=tuple)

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


def calibrate(curve: LoadCurve, stages, *, confining: float | None = None, poisson: float = 0.3,
              plastic_fraction: float = PLASTIC_FRACTION, mu_cv: float | None = None,
              elastic_stages: int | None = None) -> CurveCalibration:
    """Calibrate from the load curve; ``stages`` are the DIC stages 0..N it must cover.

    ``mu_cv`` or ``elastic_stages`` (the number of elastic stages after stage 0) override the
    values found on the curve.
    """
    stages = [int(s) for s in stages]
    missing = [s for s in stages if s not in set(curve.stages.tolist())]
    if missing:
        raise DicError(f"{curve.source}: no record for DIC stage(s) {missing} (column 'stage')")
    if len(stages) < 2:
        raise DicError(f"{curve.source}: need stages 0 and at least 1")
    if not 0 < plastic_fraction < 1:
        raise DicError(f"calibration: plastic_fraction must lie in (0, 1), found {plastic_fraction}")
    if float(curve.q.max()) <= 0:
        raise DicError(f"{curve.source}: the deviator stress is zero throughout")
    rows = [curve.row_of(s) for s in stages]
    ea_s, q_s = curve.axial_strain[rows], curve.q[rows]
    young, fit_records = young_modulus(curve, rows[1])
    elastic = ElasticConstants.from_shear(young / (2.0 * (1.0 + poisson)), poisson)
    f = plastic_fractions(ea_s, q_s, young)
    n = len(stages) - 1
    peak_stage = max(stages, key=lambda s: (q_s[s], -s))
    plastic = [k for k in range(1, n + 1) if not f[k - 1] < plastic_fraction]
    if elastic_stages is not None:
        if not 0 <= int(elastic_stages) <= n:
            raise DicError(f"calibration: elastic_stages must lie in 0..{n}, found {elastic_stages}")
        last_elastic = int(elastic_stages)
        source = "given"
        reason = f"stages 1..{last_elastic} elastic as given"
        margin = None
    else:
        if not plastic:
            raise DicError(f"{curve.source}: every stage increment stays on the elastic line "
                           f"(plastic fraction < {plastic_fraction:g}); no onset of plasticity "
                           "found (give elastic_stages / --elastic-stages)")
        last_elastic = plastic[0] - 1
        source = "plastic fraction of the load curve"
        used = f[:last_elastic + 1]
        margin = float(np.min(np.abs(used - plastic_fraction)))
        reason = (f"stage {last_elastic} is the last elastic stage: the increments to stages "
                  f"1..{last_elastic} have plastic fractions "
                  f"{', '.join(f'{v:.3f}' for v in f[:last_elastic]) or '-'} < {plastic_fraction:g} "
                  f"and the increment to stage {last_elastic + 1} has {f[last_elastic]:.3f} "
                  f"(f = 1 - (dq/E)/|d eps_a|, E = {young:.4g} Pa from stage 1)")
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
        warnings.append(f"the elastic stages are uncertain: a plastic fraction lies within "
                        f"{margin:.3f} of the threshold {plastic_fraction:g} ({reason})")
    if result_mu < MU_CV_PEAK_RATIO * peak_mu:
        warnings.append(f"implausible mu_cv = {result_mu:.3f}: below {MU_CV_PEAK_RATIO:g} of the "
                        f"peak's -q/p = {peak_mu:.3f} (stage {peak_stage}); check the elastic "
                        "stages or give mu_cv")
    if last_elastic >= peak_stage:
        warnings.append(f"the elastic stages reach the peak stage {peak_stage}: no hardening "
                        "stage is left")
    result = CurveCalibration(
        young_modulus=young, shear_modulus=elastic.shear, bulk_modulus=elastic.bulk,
        poisson=float(poisson), fit_records=fit_records, onset_record=int(curve.lines[row]),
        onset_axial_strain=float(ea_s[last_elastic]), onset_q=float(q_s[last_elastic]),
        onset_p=onset_p, mu_cv=result_mu,
        mu_cv_source="given" if mu_cv is not None else "-q/p at the end of the elastic stages",
        last_elastic_stage=last_elastic, elastic_source=source, peak_stage=int(peak_stage),
        peak_q=float(q_s[peak_stage]), peak_mu=peak_mu,
        plastic_fraction=tuple(float(v) for v in f), threshold=float(plastic_fraction),
        margin=margin, reason=reason, warnings=tuple(warnings))
    log.info("load curve: E = %.4g Pa from %d records, G = %.4g Pa (nu = %g); %s; mu_cv = %.4f "
             "(%s); peak stage %d (-q/p = %.4f)", young, fit_records, elastic.shear, poisson,
             reason, result.mu_cv, result.mu_cv_source, peak_stage, peak_mu)
    for w in warnings:
        log.warning("CALIBRATION WARNING: %s", w)
    return result
