"""What the global load curve gives: elastic constants, onset of plasticity, μ_cv, peak stage.

- **Linear part** (DESIGN §4): a least-squares line q = a + E·(−ε_a) through the first records
  with q ≤ ``fit_fraction``·q_max (before q first exceeds that). In a triaxial test at constant
  confining pressure the initial slope is Young's modulus E; with an assumed Poisson's ratio ν
  (0.3 for sand), G = E / (2(1 + ν)) and K = 2G(1 + ν)/(3(1 − 2ν)).
- **Onset of plasticity**: the last record before the curve first falls below the line by more
  than ``onset_tolerance`` (relative); stages whose record lies at or before it are *elastic*
  (β = 0 there, the PIVs being plastic variables).
- **μ_cv** = −q/p at the onset (the paper's 1.5 for Hostun sand at 100 kPa), p from the
  ``mean_stress`` column or p = −σ_c − q/3 for a triaxial test at confining pressure σ_c.
- **Peak stage**: the DIC stage with the largest q.

Sign convention: tension positive, so ε_a < 0 and p < 0 in compression; q ≥ 0; Pa.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass

import numpy as np

from granular_ms.dic.errors import DicError
from granular_ms.dic.readers.loadcurve import LoadCurve
from granular_ms.pivs import ElasticConstants

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CurveCalibration:
    """Results of :func:`calibrate` (SI units, tension positive)."""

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
    peak_stage: int
    peak_q: float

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


def calibrate(curve: LoadCurve, stages, *, confining: float | None = None, poisson: float = 0.3,
              fit_fraction: float = 0.3, onset_tolerance: float = 0.02,
              mu_cv: float | None = None, elastic_stages: int | None = None) -> CurveCalibration:
    """Calibrate from the load curve; ``stages`` are the DIC stages 0..N it must cover.

    ``mu_cv`` or ``elastic_stages`` (the number of elastic stages after stage 0) override the
    values found on the curve.
    """
    stages = [int(s) for s in stages]
    missing = [s for s in stages if s not in set(curve.stages.tolist())]
    if missing:
        raise DicError(f"{curve.source}: no record for DIC stage(s) {missing} (column 'stage')")
    if not 0 < fit_fraction < 1:
        raise DicError(f"calibration: fit_fraction must lie in (0, 1), found {fit_fraction}")
    ea, q = curve.axial_strain, curve.q
    q_max = float(q.max())
    if q_max <= 0:
        raise DicError(f"{curve.source}: the deviator stress is zero throughout")
    above = np.flatnonzero(q > fit_fraction * q_max)
    end = int(above[0]) if above.size else len(q)
    if end < 2 or np.ptp(ea[:end]) == 0:
        raise DicError(f"{curve.source}: fewer than 2 records with q <= {fit_fraction:g} q_max "
                       f"= {fit_fraction * q_max:.4g} Pa before q first exceeds it; the linear "
                       "part cannot be fitted (raise fit_fraction or log the curve more densely)")
    slope, intercept = np.polyfit(-ea[:end], q[:end], 1)
    if not slope > 0:
        raise DicError(f"{curve.source}: the initial slope of q against -axial_strain is "
                       f"{slope:.4g} Pa <= 0; axial_strain must be tension positive (negative "
                       "in compression) and q >= 0")
    young = float(slope)
    elastic = ElasticConstants.from_shear(young / (2.0 * (1.0 + poisson)), poisson)
    q_lin = intercept + young * (-ea)
    with np.errstate(divide="ignore", invalid="ignore"):
        deviation = np.where(q_lin > 0, (q_lin - q) / q_lin, 0.0)
    after = np.flatnonzero((np.arange(len(q)) >= end) & (deviation > onset_tolerance))
    if after.size == 0:
        raise DicError(f"{curve.source}: the curve never leaves its linear part by more than "
                       f"{onset_tolerance:.0%}; no onset of plasticity found")
    onset = int(after[0]) - 1
    onset_p = _p_of(curve, onset, confining)
    found_mu_cv = -float(q[onset]) / onset_p
    rows = {s: curve.row_of(s) for s in stages}
    if elastic_stages is None:
        elastic_list = [s for s in stages if s > 0 and rows[s] <= onset]
        last_elastic = max(elastic_list) if elastic_list else 0
    else:
        if not 0 <= int(elastic_stages) <= max(stages):
            raise DicError(f"calibration: elastic_stages must lie in 0..{max(stages)}, found "
                           f"{elastic_stages}")
        last_elastic = int(elastic_stages)
    peak_stage = max(stages, key=lambda s: (q[rows[s]], -s))
    result = CurveCalibration(
        young_modulus=young, shear_modulus=elastic.shear, bulk_modulus=elastic.bulk,
        poisson=float(poisson), fit_records=end, onset_record=int(curve.lines[onset]),
        onset_axial_strain=float(ea[onset]), onset_q=float(q[onset]), onset_p=onset_p,
        mu_cv=float(mu_cv) if mu_cv is not None else found_mu_cv,
        mu_cv_source="given" if mu_cv is not None else "-q/p at the onset of plasticity",
        last_elastic_stage=last_elastic, peak_stage=int(peak_stage),
        peak_q=float(q[rows[peak_stage]]))
    log.info("load curve: E = %.4g Pa from %d records, G = %.4g Pa (nu = %g); onset at line %d "
             "(eps_a = %.4g, q = %.4g Pa), mu_cv = %.4f; elastic stages 1..%d; peak stage %d",
             young, end, elastic.shear, poisson, result.onset_record, result.onset_axial_strain,
             result.onset_q, result.mu_cv, last_elastic, peak_stage)
    return result
