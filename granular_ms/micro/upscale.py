"""The upscaling pipeline: grain-scale snapshots → plastic internal variables (PIVs) per unit cell.

:func:`cell_histories` is the one way from a sequence of snapshots to the μ and β histories
that drive the continuum; ``granular-ms pivs``, the ``dem`` and ``liggghts`` providers and the
DEM multiscale workflow all call it, so that a result of one can be reproduced by another. The
steps, each set by a field of :class:`UpscaleOptions` (the same names as the ``[provider]``
keys of a run configuration, :data:`granular_ms.config_keys.UPSCALE`):

1. the reference stage (``reference_stage``, default the first) and the unit cells built on it
   (``cells``: ``"octants"``, ``"grid:NX,NY,NZ"`` or ``"labels:FILE"``);
2. the averages of every stage per cell and of the whole sample, and μ, β from them
   (:func:`granular_ms.micro.history.piv_histories`; ``increments``, ``mu_cv``);
3. smoothing (``smooth``, ``smooth_mu``; :meth:`granular_ms.pivs.PivHistory.smoothed`);
4. the elastic range (``elastic_range``): ``"raw"`` leaves μ as measured; ``"hold"`` holds μ
   of every region, over the *linear part* of the test, at its value where the sample leaves
   that part (:func:`hold_elastic_range`), so that a continuum driven by the histories is
   elastic where the grains are. The linear part is the stages before the sample's q first
   exceeds ``elastic_fraction`` × its peak q, and at least stages 0 and 1 (:func:`linear_part`).

The result, :class:`CellHistories`, keeps the unit cells and the reference snapshot, from
which :func:`granular_ms.providers.cells_field.field_from_histories` maps the regions onto a
mesh. Pure numpy/scipy: no FE stack.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence

import numpy as np

from granular_ms.errors import InputError
from granular_ms.micro.averaging import require_stage
from granular_ms.micro.cells import UnitCells, cells_from_spec
from granular_ms.micro.history import GLOBAL, cell_key, piv_histories
from granular_ms.micro.snapshot import Snapshot, SnapshotError
from granular_ms.pivs import PivError, PivHistory

log = logging.getLogger(__name__)

ELASTIC_RANGES = ("raw", "hold")


@dataclasses.dataclass(frozen=True)
class UpscaleOptions:
    """The settings of :func:`cell_histories` (see the module docstring); checked as the
    configuration keys of the same names are."""

    cells: str = "octants"
    reference_stage: int | None = None
    increments: str = "reference"
    mu_cv: float | None = None
    smooth: int = 1
    smooth_mu: bool = False
    elastic_range: str = "raw"
    elastic_fraction: float = 0.6

    def __post_init__(self):
        from granular_ms.config_keys import UPSCALE
        from granular_ms.validation import check_fields

        check_fields(self, UPSCALE, "upscale")


@dataclasses.dataclass
class CellHistories:
    """What :func:`cell_histories` returns: the histories keyed ``"global"``, ``"cell_0"``, ...,
    the unit cells, the reference snapshot, the options, and the linear part (``None`` unless
    the elastic range is held)."""

    histories: dict[str, PivHistory]
    cells: UnitCells
    reference: Snapshot
    options: UpscaleOptions
    linear_stages: int | None = None
    q_threshold: float | None = None

    @property
    def global_history(self) -> PivHistory:
        return self.histories[GLOBAL]

    @property
    def regions(self) -> list[PivHistory]:
        """The cells' histories in cell order (region ``k`` ↔ cell ``k``)."""
        return [self.histories[cell_key(k)] for k in range(len(self.cells))]

    def linear_part(self) -> tuple[int, float]:
        """``(stages, q threshold)`` of the linear part of the sample's history."""
        g = self.global_history
        if not g.has_stress:
            raise PivError(f"PIV history {g.region}: no stress, so no linear part "
                           "(elastic_range = hold needs q)")
        threshold = self.options.elastic_fraction * float(np.nanmax(g.q))
        return linear_part(g, threshold), threshold


def cell_histories(snapshots: Sequence[Snapshot], options: UpscaleOptions = UpscaleOptions(),
                   cells: UnitCells | None = None) -> CellHistories:
    """Snapshots → unit cells → μ, β histories → smoothing → elastic range (module docstring).

    ``cells`` (built on the reference snapshot) replaces ``options.cells`` when given.
    """
    snaps = sorted(snapshots, key=lambda s: s.stage)
    if not snaps:
        raise SnapshotError("no snapshots given")
    ref = snaps[0] if options.reference_stage is None else require_stage(snaps, options.reference_stage)
    if cells is None:
        cells = cells_from_spec(options.cells, ref.validate())
    hist = piv_histories(snaps, cells, reference_stage=ref.stage, increments=options.increments,
                         mu_cv=options.mu_cv)
    if options.smooth != 1 or options.smooth_mu:
        hist = {k: h.smoothed(options.smooth, mu=options.smooth_mu) for k, h in hist.items()}
    out = CellHistories(hist, cells, ref, options)
    if options.elastic_range == "hold":
        end, threshold = out.linear_part()
        out.histories = {k: hold_elastic_range(h, end) for k, h in hist.items()}
        out.linear_stages, out.q_threshold = end, threshold
        log.info("elastic range: mu held over stages 0..%d (q <= %.4g Pa)", end - 1, threshold)
    return out


def linear_part(history: PivHistory, q_threshold: float) -> int:
    """Number of stages of the linear part: up to the last stage before q first exceeds
    ``q_threshold`` (Pa), and at least stages 0 and 1, so that it exists however few stages
    lie below the threshold. A history of one stage has no linear part (InputError)."""
    if history.num_stages < 2:
        raise InputError(f"PIV history {history.region}: {history.num_stages} stage(s); the "
                         "multiscale model needs at least 2")
    above = np.flatnonzero(~(history.q <= q_threshold))
    first_above = int(above[0]) if above.size else history.num_stages
    return max(first_above, 2)


def hold_elastic_range(history: PivHistory, stages: int) -> PivHistory:
    """A copy with μ of stages ``0..stages−2`` set to μ of stage ``stages − 1``.

    The first ``stages`` stages are the linear part; the cone is held open to the friction the
    region has where it leaves that part, so the continuum responds elastically there. β is
    unchanged. Recorded in ``meta["elastic_range"]``.
    """
    stages = int(stages)
    if not 1 <= stages <= history.num_stages:
        raise ValueError(f"hold_elastic_range: stages must lie in 1..{history.num_stages}, found {stages}")
    mu = history.mu.copy()
    held = float(mu[stages - 1])
    mu[:stages - 1] = held
    meta = {**history.meta, "elastic_range": {
        "rule": "mu held at its value at the last stage of the linear part for the stages before it",
        "last_linear_stage": int(history.stage[stages - 1]), "mu_held": held,
        "gamma_held": float(history.gamma[stages - 1])}}
    return dataclasses.replace(history, mu=mu, meta=meta)


__all__ = ["CellHistories", "ELASTIC_RANGES", "UpscaleOptions", "cell_histories",
           "hold_elastic_range", "linear_part"]
