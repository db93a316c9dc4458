"""The ``dic`` provider: μ and β from a DIC analysis of an experiment (Andrade et al. 2011, §3).

The field answers from what ``granular-ms dic analyse`` found (or a
:class:`~granular_ms.dic.analysis.DicAnalysis` in memory):

- the driving γ (by default the global accumulated deviatoric strain of the FE sample, matched
  with the DIC ``eps_s_global`` of ``band_beta.csv``) is looked up on **continuous** β(γ)
  curves, piecewise linear through β = 0 up to the end of the elastic stages and through each
  plastic stage's β at the stage's γ_k (the stress measured at a scan is on the cone of the
  increment that ends there, μ_k = μ_cv + β_k, Eq. 2.16), held beyond the last stage: μ and β
  change with every load step, not per stage;
- at the localisation stage the band curve steps, where the stage's increment starts, from the
  homogeneous β to the band's β of that increment (the band carried all of it), and holds it
  to the stage's end (``onset="jump"``; ``"linear"`` runs linearly from the homogeneous β);
- a point whose nearest DIC element centre is a band element (of the whole specimen) follows
  the band curve ``beta_band``, any other point ``beta_outside``; beyond the region the DIC
  measures (it is cropped away from the membrane and the platens), a point follows the band
  curve when it lies within the band's fitted plane and thickness (``extend="plane"``); both
  equal ``beta_all`` (the homogeneous response) before the localisation stage ``split_stage``;
- μ = β + μ_cv (Eq. 2.16).

The FE mesh may be the DIC brick mesh or a gmsh cylinder: points are matched by location.
``frame="specimen"`` (default) moves the DIC element centres into the frame of
:func:`granular_ms.continuum.meshes.cylinder` (axis at x = y = 0, bottom platen at z = 0) with
the specimen geometry of the analysis; ``frame="dic"`` keeps the DIC coordinates (for a mesh
built on the DIC grid itself). No dolfinx here.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from granular_ms.dic.band import fit_plane
from granular_ms.providers.base import Drive, PointQuery, driving_gamma

log = logging.getLogger(__name__)

FRAMES = ("specimen", "dic")
#: Where a point follows the band curve beyond the measured region: within the band's fitted
#: plane and thickness, or as its nearest element; ``"slab"``: within the fitted slab everywhere.
EXTENSIONS = ("plane", "nearest", "slab")
#: How the band curve starts at the localisation stage (:class:`DicField`).
ONSETS = ("jump", "linear")


def _filled(values: np.ndarray, name: str, source: str) -> np.ndarray:
    """NaN (undefined) entries take the previous defined value (0 before the first)."""
    out = np.array(values, float)
    last = 0.0
    for i, v in enumerate(out):
        if np.isfinite(v):
            last = v
        else:
            log.warning("provider 'dic' (%s): %s undefined at stage %d; holding %.4g", source,
                        name, i, last)
            out[i] = last
    return out


@dataclass(frozen=True, eq=False)
class DicField:
    """PIV field of a DIC experiment (see the module docstring).

    Attributes:
        centres: ``(E, 3)`` DIC element centres in the FE frame, m.
        in_band: ``(E,)`` band mask.
        gamma: ``(N + 1,)`` γ at stages 0..N (global ε_s of the DIC), increasing.
        beta_all, beta_band, beta_outside: ``(N + 1,)`` β per stage (after the analysis rules).
        mu_cv: μ_cv of μ = β + μ_cv.
        peak_stage: the stage of the largest q (kept for the record).
        last_elastic: the last elastic stage (β = 0 up to γ at its end).
        split_stage: the localisation stage (default ``peak_stage + 1``): before it band and
            outside follow ``beta_all``.
        outside_flowing: ``(N + 1,)`` whether the outside flows at each stage (default: all).
        predict: look the curves up at the predicted end-of-step γ, γ + (γ − γ_prev), γ_prev
            the driving γ of the previous load step: the PIVs are frozen over a step, and the
            stress at the end of a perfectly plastic step lies on the cone of the step's μ, as
            the stress measured at a scan lies on the cone of the increment ending there; the
            start-of-step value would lag the curves by a step. Global drive only; the field
            then remembers the γ of the last step it was asked about (one field per run).
        extend: the band beyond the measured region, ``"plane"`` or ``"nearest"``, or
            ``"slab"``: the fitted slab everywhere (:meth:`band_of`).
        onset: ``"jump"``: the band curve steps, where the localisation increment starts, from
            the homogeneous β to that increment's band β (the band carried the whole increment)
            and holds it to the increment's end; ``"linear"``: linear from the homogeneous β.
    """

    centres: np.ndarray
    in_band: np.ndarray
    gamma: np.ndarray
    beta_all: np.ndarray
    beta_band: np.ndarray
    beta_outside: np.ndarray
    mu_cv: float
    peak_stage: int
    drive: Drive = "global"
    source: str = field(default="in memory", compare=False)
    last_elastic: int = 0
    split_stage: int | None = None
    outside_flowing: np.ndarray | None = None
    predict: bool = False
    extend: str = "plane"
    onset: str = "jump"

    def __post_init__(self):
        from scipy.spatial import cKDTree

        name = f"provider 'dic' ({self.source})"
        centres = np.asarray(self.centres, float)
        in_band = np.asarray(self.in_band, bool)
        if centres.ndim != 2 or centres.shape[1] != 3 or centres.shape[0] == 0:
            raise ValueError(f"{name}: centres must have shape (E, 3), found {centres.shape}")
        if in_band.shape != (centres.shape[0],):
            raise ValueError(f"{name}: in_band must have shape ({centres.shape[0]},)")
        gamma = np.asarray(self.gamma, float)
        if gamma.ndim != 1 or gamma.size < 2 or np.any(np.diff(gamma) < 0) or not np.all(np.isfinite(gamma)):
            raise ValueError(f"{name}: gamma must be a finite non-decreasing list of >= 2 stages")
        curves = {}
        for key in ("beta_all", "beta_band", "beta_outside"):
            v = np.asarray(getattr(self, key), float)
            if v.shape != gamma.shape:
                raise ValueError(f"{name}: {key} has shape {v.shape}, gamma {gamma.shape}")
            curves[key] = _filled(v, key, self.source)
        if not np.isfinite(self.mu_cv):
            raise ValueError(f"{name}: mu_cv must be finite, found {self.mu_cv!r}")
        if not 0 <= int(self.peak_stage) < gamma.size:
            raise ValueError(f"{name}: peak_stage must lie in 0..{gamma.size - 1}")
        if self.drive not in ("global", "local"):
            raise ValueError(f"{name}: drive must be 'global' or 'local', found {self.drive!r}")
        n = gamma.size - 1
        if not 0 <= int(self.last_elastic) <= n:
            raise ValueError(f"{name}: last_elastic must lie in 0..{n}")
        split = int(self.peak_stage) + 1 if self.split_stage is None else int(self.split_stage)
        if not 1 <= split <= n + 1:
            raise ValueError(f"{name}: split_stage must lie in 1..{n + 1}, found {split}")
        stages = np.arange(n + 1)
        for key in ("beta_band", "beta_outside"):  # homogeneous before the localisation stage
            curves[key] = np.where(stages < split, curves["beta_all"], curves[key])
        for key, value in (("centres", centres), ("in_band", in_band), ("gamma", gamma), *curves.items()):
            object.__setattr__(self, key, value)
        object.__setattr__(self, "split_stage", split)
        object.__setattr__(self, "_tree", cKDTree(centres))
        if self.onset not in ONSETS:
            raise ValueError(f"{name}: onset must be one of {ONSETS}, found {self.onset!r}")
        if self.extend not in EXTENSIONS:
            raise ValueError(f"{name}: extend must be one of {EXTENSIONS}, found {self.extend!r}")
        # one DIC element: the median distance between neighbouring centres
        spacing = float(np.median(self._tree.query(centres, k=2)[0][:, 1])) if len(centres) > 1 else 0.0
        object.__setattr__(self, "_reach", 0.5 * np.sqrt(3.0) * spacing)
        plane = fit_plane(centres, in_band, spacing) if self.extend != "nearest" and spacing > 0 else None
        object.__setattr__(self, "_plane", plane)
        flowing = np.ones(n + 1, bool) if self.outside_flowing is None else np.asarray(self.outside_flowing, bool)
        if flowing.shape != (n + 1,):
            raise ValueError(f"{name}: outside_flowing must have shape ({n + 1},)")
        object.__setattr__(self, "outside_flowing", flowing)
        object.__setattr__(self, "_knots", self._knot_gamma())
        object.__setattr__(self, "_steps", {})
        object.__setattr__(self, "_formed", [False])
        if self.predict and self.drive != "global":
            raise ValueError(f"{name}: predict needs the global drive")

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def from_analysis(cls, a, frame: str = "specimen", drive: Drive = "global",
                      predict: bool = False, extend: str = "plane") -> "DicField":
        """From a :class:`~granular_ms.dic.analysis.DicAnalysis` in memory."""
        centres = a.specimen.to_local(a.centres) if _frame(frame) == "specimen" else a.centres
        return cls(centres, a.in_band, a.eps_s_global, a.beta_all, a.beta_band, a.beta_outside,
                   float(a.mu_cv), int(a.peak_stage), drive=drive, source="analysis in memory",
                   last_elastic=int(a.calibration.last_elastic_stage),
                   split_stage=int(a.split_stage), outside_flowing=a.outside_flowing,
                   predict=predict, extend=extend)

    @classmethod
    def from_directory(cls, path: str | Path, frame: str = "specimen",
                       drive: Drive = "global") -> "DicField":
        """From the output directory of ``granular-ms dic analyse`` (calibration.json,
        band_beta.csv and the last elements_stage_K.csv)."""
        path = Path(path)
        cal_path = path / "calibration.json"
        try:
            cal = json.loads(cal_path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ValueError(f"provider 'dic': {cal_path} not found; point 'analysis' at the "
                             "--out directory of 'granular-ms dic analyse'") from None
        except json.JSONDecodeError as exc:
            raise ValueError(f"provider 'dic': {cal_path} line {exc.lineno}: {exc.msg}") from None
        for key in ("mu_cv", "peak_stage", "last_stage", "specimen"):
            if key not in cal:
                raise ValueError(f"provider 'dic': {cal_path} lacks {key!r}")
        band = _columns(path / "band_beta.csv")
        elements = _columns(path / f"elements_stage_{int(cal['last_stage'])}.csv")
        for file, cols, need in ((path / "band_beta.csv", band,
                                  ("stage", "eps_s_global", "beta_band", "beta_outside", "beta_all")),
                                 (path / "elements_stage_K.csv", elements, ("x", "y", "z", "in_band"))):
            missing = [c for c in need if c not in cols]
            if missing:
                raise ValueError(f"provider 'dic': {file} lacks column(s) {missing}")
        order = np.argsort(band["stage"])
        centres = np.column_stack([elements["x"], elements["y"], elements["z"]])
        if _frame(frame) == "specimen":
            from granular_ms.dic.grid import Specimen

            centres = Specimen.from_dict(cal["specimen"]).to_local(centres)
        return cls(centres, elements["in_band"] > 0.5, band["eps_s_global"][order],
                   band["beta_all"][order], band["beta_band"][order], band["beta_outside"][order],
                   float(cal["mu_cv"]), int(cal["peak_stage"]), drive=drive, source=str(path),
                   last_elastic=int(cal.get("last_elastic_stage", 0)),
                   split_stage=cal.get("split_stage"),
                   outside_flowing=band["outside_flowing"][order] > 0.5 if "outside_flowing" in band else None)

    # -- the PIV field ----------------------------------------------------------------------
    def _knot_gamma(self) -> np.ndarray:
        """γ of the curve knots, one per stage 0..N (module docstring)."""
        return self.gamma.copy()

    def curve(self, name: str, gamma: np.ndarray, localised=None) -> np.ndarray:
        """β of curve ``name`` (``beta_all``, ``beta_band``, ``beta_outside``) at ``gamma``.

        ``localised`` (bool or array): whether the band has formed, for the band curve with
        ``onset="jump"``; by default where ``gamma`` is past the localisation increment's start.
        """
        values = getattr(self, name).copy()
        values[: self.last_elastic + 1] = 0.0
        knots = self._knots
        # knots must increase: drop a stage whose increment has no shear at all
        keep = np.concatenate([[True], np.diff(knots) > 0])
        gamma = np.asarray(gamma, float)
        out = np.interp(gamma, knots[keep], values[keep])
        split = int(self.split_stage)
        if name == "beta_band" and self.onset == "jump" and split < knots.size:
            # the band carried the whole localisation increment at that increment's β: past
            # the increment's start the curve runs from that value, held to the increment's end
            start = knots[split - 1]
            x = np.concatenate([[start], knots[split:]])
            y = np.concatenate([[values[split]], values[split:]])
            rising = np.concatenate([[True], np.diff(x) > 0])
            formed = gamma > start if localised is None else np.asarray(localised, bool)
            out = np.where(formed, np.interp(np.maximum(gamma, start), x[rising], y[rising]), out)
        return out

    def stage_of(self, gamma: np.ndarray) -> np.ndarray:
        """DIC stage whose increment (γ_{k−1}, γ_k] holds ``gamma`` (clipped to 1..N)."""
        n = self.gamma.size - 1
        return np.clip(np.searchsorted(self.gamma[1:], np.asarray(gamma, float), side="left") + 1, 1, n)

    def band_of(self, points: np.ndarray) -> np.ndarray:
        """``(n,)`` true for points of the band.

        Within the measured region (a DIC element centre within half an element diagonal):
        where the nearest element is a band element. Beyond it (the DIC crops the specimen
        away from the membrane and the platens), with ``extend="plane"``: within the band's
        fitted mid-plane and thickness (:func:`granular_ms.dic.band.fit_plane`), since the
        nearest cropped element would bend a dipping band into a vertical one there;
        ``extend="nearest"``: the nearest element everywhere.
        """
        points = np.asarray(points, float)
        if self._plane is not None:
            point, normal, half = self._plane
            in_slab = np.abs((points - point) @ normal) <= half
            if self.extend == "slab":
                return in_slab
        d, idx = self._tree.query(points)
        band = self.in_band[idx]
        if self._plane is not None:
            band = np.where(d > self._reach, in_slab, band)
        return band

    def _predicted(self, query: PointQuery) -> float:
        """End-of-step γ from this step's start and the previous step's (see ``predict``)."""
        g = float(query.global_gamma)
        self._steps[int(query.stage)] = g
        previous = self._steps.get(int(query.stage) - 1)
        return g if previous is None else g + max(g - previous, 0.0)

    @property
    def plane(self) -> tuple[np.ndarray, np.ndarray, float] | None:
        """The band's fitted mid-plane ``(point, unit normal, half-thickness)`` (m), or None
        (:func:`granular_ms.dic.band.fit_plane`; not with ``extend="nearest"``)."""
        return self._plane

    @property
    def formed(self) -> bool:
        """Whether the band had formed at the step of the last query: the step belongs to the
        localisation stage or a later one (as the band curve's ``onset="jump"`` decides), so
        a band law switches on with the band curve."""
        return self._formed[0]

    def __call__(self, query: PointQuery) -> tuple[np.ndarray, np.ndarray]:
        localised = None
        start = self._knots[int(self.split_stage) - 1]
        if self.predict:
            end = self._predicted(query)
            g = np.full(len(query.gamma), end)
            # a step belongs to the localisation stage when most of it lies past the stage's
            # start: its predicted midpoint, not its predicted end, which may overshoot the
            # peak stage's end on coarse steps
            localised = 0.5 * (float(query.global_gamma) + end) > start
            self._formed[0] = bool(localised)
        else:
            g = driving_gamma(self, query)
            self._formed[0] = bool(float(query.global_gamma) > start)
        band = self.band_of(query.points)
        beta = np.where(band, self.curve("beta_band", g, localised), self.curve("beta_outside", g))
        return beta + self.mu_cv, beta


def _frame(frame: str) -> str:
    if frame not in FRAMES:
        raise ValueError(f"provider 'dic': frame must be one of {FRAMES}, found {frame!r}")
    return frame


def _columns(path: Path) -> dict[str, np.ndarray]:
    try:
        with open(path, encoding="utf-8") as fh:
            header = fh.readline().strip().split(",")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except FileNotFoundError:
        raise ValueError(f"provider 'dic': {path} not found") from None
    except ValueError as exc:
        raise ValueError(f"provider 'dic': {path}: {exc}") from None
    if data.shape[1] != len(header):
        raise ValueError(f"provider 'dic': {path}: {len(header)} columns in the header, "
                         f"{data.shape[1]} in the rows")
    return {name: data[:, i] for i, name in enumerate(header)}
