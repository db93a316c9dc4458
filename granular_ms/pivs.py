"""PIV histories: the friction μ and dilatancy β of a region, stage by stage (Eqs. 2.14–2.16).

A :class:`PivHistory` is what grain-scale providers hand to the continuum: for one region (a
unit cell, a shear band, the whole sample) and each recorded stage ``k``

- ``gamma`` γ_k = ε_s(ε̄_0) + Σ_{j≤k} Δε_s,j, accumulated deviatoric strain (monotone),
- ``eps_v`` ε_v = tr ε̄_k and ``eps_s`` = ε_s(ε̄_k) of the accumulated strain ε̄_k = ε̄_0 + Σ Δε̄_j,
- ``p``, ``q`` of the average stress σ̄_k, Pa (NaN when no stress is known),
- ``mu`` μ_k = −q_k/p_k (2.14), or μ_k = β_k + μ_cv for data without stress (2.16),
- ``beta`` β_k = Δε_v/Δε_s over the increment ending at stage k (2.15); NaN for the first stage
  and for increments with Δε_s = 0.

Increment invariants are invariants of the incremental tensor Δε̄_k = ε̄_k − ε̄_{k−1}.
Sign convention: tension positive (p < 0 in compression, μ > 0; ε_v > 0 and β > 0 dilative).

Smoothing is never applied silently: :meth:`PivHistory.smoothed` returns a new history and
records the window in ``meta["smoothing"]``, which the files carry.

Files: :func:`save_histories` / :func:`load_histories` (one ``.npz`` for many regions) and
:func:`write_csv` / :func:`read_csv` (one region per CSV, header lines starting ``#`` with units,
sign convention, μ source, smoothing and the JSON meta; ``nan`` is an undefined value, and an
empty field, as earlier versions wrote it, reads as one too).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from granular_ms import tensors
from granular_ms.atomic import atomic_write
from granular_ms.csvformat import csv_number
from granular_ms.errors import InputError
from granular_ms.npzformat import open_npz, save_npz

log = logging.getLogger(__name__)

#: ``format`` key of a PIV ``.npz`` file and first header line of a PIV CSV.
FORMAT = "granular-ms-pivs"
FORMAT_VERSION = 1
#: CSV columns, in order. ``s_ij`` are plain tensor components (not Mandel-scaled), Pa.
CSV_COLUMNS = ("stage", "gamma", "eps_v", "eps_s", "p", "q", "mu", "beta",
               "s_xx", "s_yy", "s_zz", "s_yz", "s_xz", "s_xy")
_CURVES = ("gamma", "eps_v", "eps_s", "p", "q", "mu", "beta")


class PivError(InputError):
    """A PIV history or file is malformed or a computation on it is ill-posed."""


@dataclasses.dataclass(kw_only=True, eq=False)
class PivHistory:
    """μ and β of one region over ``s`` recorded stages (see the module docstring).

    Build with :meth:`from_tensors`; every array has ``s`` rows. ``strain`` ``(s, 3, 3)`` is the
    accumulated average strain (NaN when read from CSV, which holds only invariants), ``stress``
    ``(s, 3, 3)`` Pa (NaN when unknown), ``time`` ``(s,)`` s (NaN when unknown).
    """

    region: str
    stage: np.ndarray
    time: np.ndarray
    strain: np.ndarray
    stress: np.ndarray
    gamma: np.ndarray
    eps_v: np.ndarray
    eps_s: np.ndarray
    p: np.ndarray
    q: np.ndarray
    mu: np.ndarray
    beta: np.ndarray
    meta: dict = dataclasses.field(default_factory=dict)

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def from_tensors(cls, region: str, stage: np.ndarray, strain: np.ndarray,
                     stress: np.ndarray | None = None, *, time: np.ndarray | None = None,
                     mu_cv: float | None = None, meta: dict | None = None) -> "PivHistory":
        """History from accumulated strain tensors and (optionally) stresses.

        Args:
            region: name of the region (``"global"``, ``"cell_3"``, ...).
            stage: ``(s,)`` increasing stage numbers.
            strain: ``(s, 3, 3)`` or Mandel ``(s, 6)`` accumulated average strain.
            stress: ``(s, 3, 3)`` or ``(s, 6)`` average stress, Pa; None (or NaN) if unknown.
            time: ``(s,)`` s, optional.
            mu_cv: if given, μ = β + μ_cv (2.16) instead of −q/p.
            meta: extra JSON-serialisable description.
        """
        stage = np.asarray(stage, dtype=np.int64).reshape(-1)
        s = stage.shape[0]
        if s == 0:
            raise PivError(f"PIV history {region}: no stages")
        if np.any(np.diff(stage) <= 0):
            k = int(np.argmax(np.diff(stage) <= 0))
            raise PivError(f"PIV history {region}: stages must increase, found {stage[k]} "
                           f"then {stage[k + 1]}")
        strain = _full(strain, s, "strain", region)
        bad = ~np.isfinite(strain).reshape(s, -1).all(axis=1)
        if np.any(bad):
            raise PivError(f"PIV history {region}: strain is not finite at stage "
                           f"{stage[np.argmax(bad)]}")
        stress = np.full((s, 3, 3), np.nan) if stress is None else _full(stress, s, "stress",
                                                                          region)
        time = np.full(s, np.nan) if time is None else np.asarray(time, float).reshape(s)
        inc = np.diff(strain, axis=0)
        d_gamma = tensors.deviatoric_strain(inc)
        gamma = tensors.deviatoric_strain(strain[0]) + np.concatenate([[0.0], np.cumsum(d_gamma)])
        p, q = tensors.stress_invariants(stress)
        hist = cls(region=region, stage=stage, time=time, strain=strain, stress=stress,
                   gamma=gamma, eps_v=tensors.volumetric_strain(strain),
                   eps_s=tensors.deviatoric_strain(strain), p=p, q=q,
                   mu=np.full(s, np.nan), beta=np.full(s, np.nan),
                   meta={**(meta or {}), "mu_source": "stress", "smoothing": None})
        hist._derive()
        return hist.stress_dilatancy(mu_cv) if mu_cv is not None else hist

    # -- derived curves -------------------------------------------------------------------
    def _derive(self) -> None:
        """(Re)compute ``mu`` and ``beta`` from γ, ε_v, p, q and the settings in ``meta``."""
        smoothing = self.meta.get("smoothing") or {}
        window = int(smoothing.get("window", 1))
        self.beta = _chord_slopes(self.gamma, self.eps_v, window)
        if self.meta.get("mu_source") == "stress-dilatancy":
            self.mu = self.beta + float(self.meta["mu_cv"])
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                mu = np.where(self.p != 0, -self.q / np.where(self.p != 0, self.p, 1.0), np.nan)
            if smoothing.get("mu"):
                mu = _moving_average(mu, window)
            self.mu = mu

    def stress_dilatancy(self, mu_cv: float) -> "PivHistory":
        """A copy with μ = β + μ_cv (Eq. 2.16), the choice for data without stress."""
        mu_cv = float(mu_cv)
        if not np.isfinite(mu_cv):
            raise PivError(f"PIV history {self.region}: mu_cv must be finite, found {mu_cv}")
        out = self._copy(meta={**self.meta, "mu_source": "stress-dilatancy", "mu_cv": mu_cv})
        out._derive()
        return out

    def smoothed(self, window: int, *, mu: bool = False) -> "PivHistory":
        """A copy with β (and, if ``mu``, the stress-derived μ) smoothed over ``window`` increments.

        β_k becomes the chord slope ``(ε_v,k+h − ε_v,k−1−h) / (γ_k+h − γ_k−1−h)`` over the
        ``window = 2h + 1`` increments centred on increment k (h shrinks symmetrically near the
        ends, down to the raw value), which is exact for a linear ε_v(γ); μ from stress becomes
        the centred moving average over ``window`` stages (same end rule). ``window = 1`` is no
        smoothing. The window replaces any earlier one (smoothing always starts from raw data).
        """
        window = int(window)
        if window < 1 or window % 2 == 0:
            raise PivError(f"smoothing window must be a positive odd number, found {window}")
        smoothing = None if window == 1 else {
            "window": window, "mu": bool(mu),
            "method": "beta: chord slope over the window of increments centred on each "
                      "increment; mu: centred moving average over the window of stages"
                      if mu else "beta: chord slope over the window of increments centred on "
                      "each increment"}
        out = self._copy(meta={**self.meta, "smoothing": smoothing})
        out._derive()
        return out

    def _copy(self, **changes) -> "PivHistory":
        arrays = {f.name: np.copy(getattr(self, f.name)) for f in dataclasses.fields(self)
                  if isinstance(getattr(self, f.name), np.ndarray)}
        return dataclasses.replace(self, **{**arrays, **changes})

    # -- queries --------------------------------------------------------------------------
    @property
    def num_stages(self) -> int:
        return int(self.stage.shape[0])

    @property
    def has_stress(self) -> bool:
        return bool(np.any(np.isfinite(self.p)))

    def mu_at(self, gamma: np.ndarray) -> np.ndarray:
        """μ at accumulated deviatoric strain ``gamma`` (any shape): linear in γ, held at the ends.

        Stages where μ is undefined are skipped.
        """
        ok = np.isfinite(self.mu)
        if not np.any(ok):
            raise PivError(f"PIV history {self.region}: μ is undefined at every stage")
        return np.interp(gamma, self.gamma[ok], self.mu[ok])

    def beta_at(self, gamma: np.ndarray) -> np.ndarray:
        """β at ``gamma``: the value of the increment ``(γ_k−1, γ_k]`` containing it.

        Below the first increment the first defined value, beyond the last the last one;
        increments where β is undefined are skipped.
        """
        ok = np.flatnonzero(np.isfinite(self.beta))
        if ok.size == 0:
            raise PivError(f"PIV history {self.region}: β is undefined at every stage")
        ends = self.gamma[ok]
        idx = np.clip(np.searchsorted(ends, np.asarray(gamma, float), side="left"), 0,
                      ok.size - 1)
        return self.beta[ok][idx]

    def columns(self) -> dict[str, np.ndarray]:
        """The CSV columns (:data:`CSV_COLUMNS`) as arrays ``(s,)``."""
        out = {"stage": self.stage}
        out.update({name: getattr(self, name) for name in _CURVES})
        for name, (i, j) in zip(CSV_COLUMNS[8:], tensors.MANDEL_PAIRS):
            out[name] = self.stress[:, i, j]
        return out


def _full(t: np.ndarray, s: int, name: str, region: str) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if t.shape == (s, 6):
        return tensors.from_mandel(t)
    if t.shape == (s, 3, 3):
        return t.copy()
    raise PivError(f"PIV history {region}: {name} must have shape ({s}, 3, 3) or ({s}, 6), "
                   f"found {t.shape}")


def _chord_slopes(gamma: np.ndarray, eps_v: np.ndarray, window: int) -> np.ndarray:
    """β per stage: chord slope of ε_v(γ) over ``window`` increments centred on each increment.

    ``window = 1`` gives the raw increment ratio; see :meth:`PivHistory.smoothed`.
    """
    s = gamma.shape[0]
    beta = np.full(s, np.nan)
    h_max = (window - 1) // 2
    for k in range(1, s):
        h = min(h_max, k - 1, s - 1 - k)
        lo, hi = k - 1 - h, k + h
        d_gamma = gamma[hi] - gamma[lo]
        if d_gamma > 0:
            beta[k] = (eps_v[hi] - eps_v[lo]) / d_gamma
    return beta


def _moving_average(values: np.ndarray, window: int) -> np.ndarray:
    s = values.shape[0]
    out = values.copy()
    h_max = (window - 1) // 2
    for k in range(s):
        h = min(h_max, k, s - 1 - k)
        chunk = values[k - h:k + h + 1]
        out[k] = np.mean(chunk) if np.all(np.isfinite(chunk)) else np.nan
    return out


# -- elastic calibration --------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class ElasticConstants:
    """Isotropic elastic constants, Pa: ``bulk`` K and ``shear`` G."""

    bulk: float
    shear: float
    stages_used: int = 0
    q_max: float | None = None
    #: How they were obtained: ``"tensor"`` or ``"invariants"`` fit, or ``"assumed poisson"``.
    method: str = ""

    @property
    def poisson(self) -> float:
        """ν = (3K − 2G) / (2(3K + G))."""
        return (3 * self.bulk - 2 * self.shear) / (2 * (3 * self.bulk + self.shear))

    @property
    def young(self) -> float:
        """E = 9KG / (3K + G), Pa."""
        return 9 * self.bulk * self.shear / (3 * self.bulk + self.shear)

    @classmethod
    def from_shear(cls, shear: float, poisson: float = 0.3) -> "ElasticConstants":
        """K from G and an assumed ν (0.3 for sand): K = 2G(1 + ν) / (3(1 − 2ν))."""
        if not -1.0 < poisson < 0.5:
            raise PivError(f"Poisson's ratio must lie in (-1, 0.5), found {poisson}")
        return cls(bulk=2 * shear * (1 + poisson) / (3 * (1 - 2 * poisson)), shear=shear,
                   method=f"assumed poisson {poisson:g}")


def elastic_constants(history: PivHistory, q_max: float) -> ElasticConstants:
    """K and G from the linear part of a history: the stages before q first exceeds ``q_max``.

    Least-squares fits through the origin, relative to the first stage (index 0) of
    ``dev(σ − σ_0) = 2G dev(ε − ε_0)`` and ``p − p_0 = K tr(ε − ε_0)`` when the stress and
    strain tensors are known (so an initial state with some shear stress is handled exactly);
    otherwise (a history read from CSV) of the invariant forms ``q − q_0 = 3G ε_s`` and
    ``p − p_0 = K ε_v``, which agree for an isotropic initial state and a proportional path.
    ``q_max`` in Pa. Needs stress and at least two stages after the first inside the limit.
    """
    if not history.has_stress:
        raise PivError(f"PIV history {history.region}: no stress, so no elastic calibration "
                       "(use ElasticConstants.from_shear with G from a load curve)")
    above = np.flatnonzero(~(history.q <= q_max))
    end = int(above[0]) if above.size else history.num_stages
    if end < 3:
        raise PivError(f"PIV history {history.region}: only {max(end - 1, 0)} stage(s) after the "
                       f"first have q <= {q_max:g} Pa; need at least 2 for the elastic fit")
    sig, eps = history.stress[:end], history.strain[:end]
    if np.all(np.isfinite(sig)) and np.all(np.isfinite(eps)):
        d_sig, d_eps = sig - sig[0], eps - eps[0]
        dev_s, dev_e = tensors.deviator(d_sig), tensors.deviator(d_eps)
        ev = np.trace(d_eps, axis1=1, axis2=2)
        dp = np.trace(d_sig, axis1=1, axis2=2) / 3.0
        gg, gn = np.sum(dev_s * dev_e), 2.0 * np.sum(dev_e * dev_e)
        method = "tensor"
    else:
        ev, dp = history.eps_v[:end], history.p[:end] - history.p[0]
        es, dq = history.eps_s[:end], history.q[:end] - history.q[0]
        gg, gn = np.dot(dq, 3 * es), np.dot(3 * es, 3 * es)
        method = "invariants"
    kn = np.dot(ev, ev)
    if gn == 0 or kn == 0:
        raise PivError(f"PIV history {history.region}: the deviatoric or volumetric strain is "
                       "zero in the elastic range")
    shear, bulk = float(gg / gn), float(np.dot(dp, ev) / kn)
    log.debug("%s: elastic fit (%s) over %d stages: K = %.6g Pa, G = %.6g Pa", history.region,
              method, end, bulk, shear)
    return ElasticConstants(bulk=bulk, shear=shear, stages_used=end, q_max=float(q_max),
                            method=method)


# -- files ----------------------------------------------------------------------------------
def save_histories(path: str | os.PathLike, histories: Mapping[str, PivHistory]) -> Path:
    """Write histories (keyed by region) into one ``.npz`` (atomically)."""
    data: dict[str, np.ndarray] = {
        "format": np.array(FORMAT), "format_version": np.array(FORMAT_VERSION),
        "regions": np.array(list(histories), dtype=str),
    }
    for i, (name, h) in enumerate(histories.items()):
        if h.region != name:
            raise PivError(f"save_histories: key {name!r} holds the history of {h.region!r}")
        for f in dataclasses.fields(h):
            value = getattr(h, f.name)
            if f.name == "region":
                continue
            data[f"r{i}_{f.name}"] = np.array(json.dumps(value)) if f.name == "meta" else value
    return atomic_write(path, lambda fh: save_npz(fh, data))


def load_histories(path: str | os.PathLike) -> dict[str, PivHistory]:
    """Read a file written by :func:`save_histories`; errors name the file and the field."""
    path = Path(path)
    with open_npz(path, f"PIV file {path}", PivError) as npz:
        if "format" not in npz.files or npz.scalar("format", str) != FORMAT:
            raise PivError(f"PIV file {path}: not a granular-ms PIV file (format {FORMAT!r})")
        version = npz.scalar("format_version", int)
        if not 1 <= version <= FORMAT_VERSION:
            raise PivError(f"PIV file {path}: format_version {version} is not supported")
        out = {}
        for i, region in enumerate(str(r) for r in npz["regions"]):
            fields = {}
            for f in dataclasses.fields(PivHistory):
                if f.name == "region":
                    continue
                key = f"r{i}_{f.name}"
                if key not in npz.files:
                    raise PivError(f"PIV file {path}: region {region!r} lacks field {f.name!r}")
                if f.name == "meta":
                    try:
                        fields[f.name] = json.loads(npz.scalar(key, str))
                    except json.JSONDecodeError as exc:
                        raise PivError(f"PIV file {path}: field {key!r} is not valid JSON ({exc})") from None
                else:
                    fields[f.name] = npz[key]
            try:
                out[region] = PivHistory(region=region, **fields)
            except PivError as exc:
                raise PivError(f"PIV file {path}: region {region!r}: {exc}") from None
            except (TypeError, ValueError) as exc:
                raise PivError(f"PIV file {path}: region {region!r} is malformed: {exc}") from None
    return out


def csv_text(history: PivHistory, extra: Mapping[str, np.ndarray] | None = None) -> str:
    """The CSV of one history (header, column line, one row per stage).

    ``extra`` columns (name → ``(s,)`` values, e.g. the LIGGGHTS ``timestep``) follow the
    standard ones; integral values are written as integers.
    """
    extra = {k: np.asarray(v).reshape(-1) for k, v in (extra or {}).items()}
    for name, values in extra.items():
        if name in CSV_COLUMNS or values.shape != (history.num_stages,):
            raise PivError(f"csv of {history.region}: extra column {name!r} must be new and have "
                           f"{history.num_stages} values, found {values.shape}")
    smoothing = history.meta.get("smoothing")
    if history.meta.get("mu_source") == "stress-dilatancy":
        mu_line = f"stress-dilatancy mu = beta + mu_cv (Eq. 2.16), mu_cv = {history.meta['mu_cv']}"
    else:
        mu_line = "average stress, mu = -q/p (Eq. 2.14)"
    lines = [
        f"# {FORMAT} csv, format_version {FORMAT_VERSION}",
        f"# region: {history.region}",
        "# units: SI; p, q, s_ij in Pa; gamma, eps_v, eps_s, mu, beta dimensionless",
        "# sign convention: tension positive; p = tr(s)/3 (negative in compression); "
        "q = sqrt(3/2)|dev s|; eps_v = tr(eps) (positive = dilation); "
        "eps_s = sqrt(2/3)|dev eps|; beta > 0 dilative",
        "# gamma: accumulated sum of the deviatoric strain of each increment; eps_v, eps_s: "
        "invariants of the accumulated strain",
        "# beta: d(eps_v)/d(eps_s) over the increment ending at the stage (Eq. 2.15); "
        "nan for the first stage; nan = undefined",
        f"# mu: {mu_line}",
        f"# smoothing: {json.dumps(smoothing) if smoothing else 'none'}",
        "# s_ij: average stress components (plain, not Mandel-scaled)",
        f"# meta: {json.dumps(history.meta, sort_keys=True)}",
        ",".join(CSV_COLUMNS + tuple(extra)),
    ]
    cols = history.columns()
    for k in range(history.num_stages):
        lines.append(",".join([str(int(cols["stage"][k]))]
                              + [csv_number(cols[c][k]) for c in CSV_COLUMNS[1:]]
                              + [_fmt_extra(v[k]) for v in extra.values()]))
    return "\n".join(lines) + "\n"


def _fmt_extra(v) -> str:
    if np.issubdtype(np.asarray(v).dtype, np.integer):
        return str(int(v))
    return csv_number(v)


def write_csv(path: str | os.PathLike, history: PivHistory,
              extra: Mapping[str, np.ndarray] | None = None) -> Path:
    """Write one history as CSV (atomically), with optional ``extra`` columns (see csv_text)."""
    text = csv_text(history, extra)
    return atomic_write(path, lambda fh: fh.write(text), text=True)


def read_csv(path: str | os.PathLike) -> PivHistory:
    """Read a CSV written by :func:`write_csv`; the strain tensor comes back as NaN."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise PivError(f"PIV csv {path}: {exc.strerror}") from None
    header: dict[str, str] = {}
    lines = text.splitlines()
    body_start = None
    for lineno, line in enumerate(lines, start=1):
        if line.startswith("#"):
            key, _, value = line[1:].strip().partition(": ")
            header[key] = value
        else:
            body_start = lineno
            break
    if not lines or not lines[0].startswith(f"# {FORMAT} csv"):
        raise PivError(f"PIV csv {path} line 1: expected '# {FORMAT} csv, ...'")
    names = tuple(lines[body_start - 1].split(",")) if body_start is not None else ()
    if names[:len(CSV_COLUMNS)] != CSV_COLUMNS:
        raise PivError(f"PIV csv {path} line {body_start}: expected the columns "
                       f"{','.join(CSV_COLUMNS)}")
    rows = []
    for lineno in range(body_start + 1, len(lines) + 1):
        line = lines[lineno - 1]
        if not line.strip():
            continue
        parts = line.split(",")
        if len(parts) != len(names):
            raise PivError(f"PIV csv {path} line {lineno}: expected {len(names)} fields, "
                           f"found {len(parts)}")
        try:
            rows.append([float(v) if v else np.nan for v in parts])
        except ValueError:
            raise PivError(f"PIV csv {path} line {lineno}: a field is not a number") from None
    if not rows:
        raise PivError(f"PIV csv {path}: no data rows")
    data = np.array(rows)
    try:
        meta = json.loads(header.get("meta", "{}"))
    except json.JSONDecodeError:
        raise PivError(f"PIV csv {path}: the '# meta:' line is not valid JSON") from None
    stress = np.empty((data.shape[0], 3, 3))
    for c, (i, j) in enumerate(tensors.MANDEL_PAIRS):
        stress[:, i, j] = stress[:, j, i] = data[:, 8 + c]
    s = data.shape[0]
    if len(names) > len(CSV_COLUMNS):  # extra columns (e.g. timestep) are kept in meta
        meta = {**meta, "extra_columns": {
            name: [None if not np.isfinite(v) else float(v) for v in data[:, c]]
            for c, name in enumerate(names) if c >= len(CSV_COLUMNS)}}
    return PivHistory(
        region=header.get("region", path.stem), stage=data[:, 0].astype(np.int64),
        time=np.full(s, np.nan), strain=np.full((s, 3, 3), np.nan), stress=stress,
        meta=meta, **{name: data[:, 1 + c] for c, name in enumerate(_CURVES)},
    )


__all__ = [
    "CSV_COLUMNS",
    "ElasticConstants",
    "FORMAT",
    "FORMAT_VERSION",
    "PivError",
    "PivHistory",
    "csv_text",
    "elastic_constants",
    "load_histories",
    "read_csv",
    "save_histories",
    "write_csv",
]
