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


def new_figure(width: float, height: float):
    """A matplotlib figure of ``width × height`` inches on its own Agg canvas, constrained layout.

    Every figure of the package is made here: no pyplot state, no display, no backend switch.
    """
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

    fig = new_figure(10.0, 4.2)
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


def plot_response(curves, path: str | os.PathLike, *, title: str | None = None,
                  markers: bool = False) -> Path:
    """q and ε_v versus ε_s of several runs side by side (as Figs. 8 and 12 of the paper).

    Args:
        curves: sequence of ``(label, eps_s, q, eps_v)``; ``eps_v`` may be None (no volume
            data, as for an experiment's load curve). The first curve is the reference, drawn
            thick and black.
        path: output image (``.png``); written atomically.
        markers: mark the points of the reference curve (recorded stages).

    ε_s is the deviatoric invariant of the average strain (%), q in kPa, ε_v in % with dilation
    positive (the project's sign convention).
    """
    from granular_ms.atomic import atomic_write

    fig = new_figure(10.0, 4.2)
    ax_q, ax_v = fig.subplots(1, 2, sharex=True)
    colours = _colours(max(len(curves) - 1, 1))
    for i, (label, es, q, ev) in enumerate(curves):
        es = 100 * np.asarray(es, float)
        style = dict(color="k", lw=2.2, zorder=10) if i == 0 else dict(color=colours[i - 1], lw=1.4)
        if i == 0 and markers:
            style.update(marker="o", ms=4)
        ax_q.plot(es, np.asarray(q, float) / 1e3, label=label, **style)
        if ev is not None:
            ax_v.plot(es, 100 * np.asarray(ev, float), **style)
    ax_q.set_ylabel("deviator stress q (kPa)")
    ax_v.set_ylabel(r"volumetric strain $\varepsilon_v$ (%, > 0 dilation)")
    ax_v.axhline(0.0, color="0.6", lw=0.6)
    for ax in (ax_q, ax_v):
        ax.set_xlabel(r"deviatoric strain $\varepsilon_s$ (%)")
        ax.grid(True, lw=0.3, alpha=0.5)
    ax_q.legend(fontsize="small", loc="lower right")
    if title:
        fig.suptitle(title)
    out = atomic_write(Path(path), lambda fh: fig.savefig(fh, format="png", dpi=110))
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


__all__ = ["new_figure", "plot_pivs", "plot_response"]
