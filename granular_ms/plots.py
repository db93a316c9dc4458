"""Figures (matplotlib, Agg canvas: no display and no global backend switch needed).

Axes keep the project's sign convention (tension positive) unless a label says otherwise.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def plot_pivs(histories: Mapping[str, object], path: str | os.PathLike, *,
              global_key: str = "global", title: str | None = None) -> Path:
    """μ and β versus γ per region, with the global curve drawn on top (as Fig. 7 of the paper).

    Args:
        histories: :class:`~granular_ms.pivs.PivHistory` objects keyed by region; the one under
            ``global_key`` (if any) is drawn last, thick and black.
        path: output image (``.png``); written atomically.
        title: optional figure title.

    γ is the accumulated deviatoric strain, shown in %; μ and β are dimensionless, β > 0 dilative.
    """
    from granular_ms.atomic import atomic_write

    fig = _figure(10.0, 4.2)
    ax_mu, ax_beta = fig.subplots(1, 2, sharex=True)
    cells = [(k, h) for k, h in histories.items() if k != global_key]
    colours = _colours(len(cells))
    for (key, h), colour in zip(cells, colours):
        label = h.meta.get("name", key)
        label = f"{key} ({label})" if label != key else key
        ax_mu.plot(100 * h.gamma, h.mu, color=colour, lw=1.0, alpha=0.85, label=label)
        ax_beta.plot(100 * h.gamma, h.beta, color=colour, lw=1.0, alpha=0.85)
    if global_key in histories:
        h = histories[global_key]
        ax_mu.plot(100 * h.gamma, h.mu, color="k", lw=2.4, label="global", zorder=10)
        ax_beta.plot(100 * h.gamma, h.beta, color="k", lw=2.4, zorder=10)
    ax_mu.set_ylabel(r"friction $\mu = -q/p$" if _mu_from_stress(histories)
                     else r"friction $\mu = \beta + \mu_{cv}$")
    ax_beta.set_ylabel(r"dilatancy $\beta = \Delta\varepsilon_v/\Delta\varepsilon_s$ (> 0 dilative)")
    ax_beta.axhline(0.0, color="0.6", lw=0.6)
    for ax in (ax_mu, ax_beta):
        ax.set_xlabel(r"accumulated deviatoric strain $\gamma = \sum \Delta\varepsilon_s$ (%)")
        ax.grid(True, lw=0.3, alpha=0.5)
    ax_mu.legend(fontsize="x-small", ncols=2 if len(cells) > 8 else 1, loc="lower right")
    if title:
        fig.suptitle(title)
    smoothing = {str(h.meta.get("smoothing")) for h in histories.values()}
    if smoothing != {"None"}:
        fig.text(0.99, 0.005, f"smoothing: {', '.join(sorted(smoothing))}", ha="right",
                 va="bottom", fontsize="xx-small", color="0.4")
    out = atomic_write(Path(path), lambda fh: fig.savefig(fh, format="png", dpi=130))
    log.debug("wrote %s", out)
    return out


def _mu_from_stress(histories: Mapping[str, object]) -> bool:
    return all(h.meta.get("mu_source", "stress") == "stress" for h in histories.values())


def _colours(n: int) -> list:
    from matplotlib import colormaps

    cmap = colormaps["tab10" if n <= 10 else "viridis"]
    if n <= 10:
        return [cmap(i) for i in range(n)]
    return [cmap(v) for v in np.linspace(0.0, 0.95, n)]


__all__ = ["plot_pivs"]
