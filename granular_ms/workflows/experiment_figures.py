"""Figures of the experiment multiscale demo (as Figs. 10, 11 and 13 of the paper).

Maps are vertical sections through the specimen axis, turned to the band's dip direction
(:func:`granular_ms.dic.figures.section_direction`), one layer of DIC elements thick, so that
the band shows as an inclined stripe. Values keep the sign convention (β > 0 dilative).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from granular_ms.atomic import atomic_write
from granular_ms.dic.figures import section
from granular_ms.plots import new_figure

MARKER = 20.0


def _map(ax, s, z, values, **kw):
    sc = ax.scatter(1e3 * s, 1e3 * z, c=values, s=MARKER, marker="s", **kw)
    ax.set_aspect("equal")
    ax.set_xlabel("section (mm)")
    return sc


def _save(fig, path) -> Path:
    return atomic_write(Path(path), lambda fh: fig.savefig(fh, format="png", dpi=110))


def plot_stages(a, path) -> Path:
    """Accumulated ε_s = Σ Δε_s of every DIC stage on the section (Fig. 10)."""
    near, s, z = section(a)
    n = a.num_stages
    cols = min(n, 4)
    rows = int(np.ceil(n / cols))
    fig = new_figure(2.3 * cols + 1.0, 3.6 * rows)
    axes = np.atleast_1d(fig.subplots(rows, cols, sharex=True, sharey=True)).ravel()
    vmax = float(np.nanpercentile(a.gamma[-1][near], 99))
    for k in range(1, n + 1):
        ax = axes[k - 1]
        sc = _map(ax, s[near], z[near], a.gamma[k - 1][near], cmap="viridis", vmin=0.0, vmax=vmax)
        eps_a = -a.curve.axial_strain[a.curve.row_of(k)]
        ax.set_title(f"stage {k}: $-\\varepsilon_a$ = {100 * eps_a:.1f} %", fontsize="small")
    for ax in axes[n:]:
        ax.set_visible(False)
    for ax in axes[::cols]:
        ax.set_ylabel("height (mm)")
    fig.colorbar(sc, ax=axes.tolist(), label=r"accumulated $\varepsilon_s = \sum \Delta\varepsilon_s$",
                 shrink=0.8)
    fig.suptitle("DIC: accumulated deviatoric strain per stage (vertical section along the band's dip)")
    return _save(fig, path)


def plot_beta(a, path) -> Path:
    """The β map of the first localised increment and the band β curve (Fig. 11)."""
    near, s, z = section(a)
    fig = new_figure(10.5, 4.6)
    ax_m, ax_c = fig.subplots(1, 2, width_ratios=[0.7, 1.3])
    k = min(a.split_stage, a.num_stages)
    es = a.eps_s[k - 1]
    shearing = es >= 0.1 * np.nanpercentile(es, 95)
    beta = np.where(shearing, a.beta_plastic[k - 1], np.nan)[near]
    finite = beta[np.isfinite(beta)]
    lim = float(np.percentile(np.abs(finite), 98)) if finite.size else 1.0
    ax_m.scatter(1e3 * s[near], 1e3 * z[near], c="0.85", s=MARKER, marker="s")
    sc = _map(ax_m, s[near], z[near], beta, cmap="coolwarm", vmin=-lim, vmax=lim)
    fig.colorbar(sc, ax=ax_m,
                 label=r"element plastic $\beta = \Delta\varepsilon^p_v/\Delta\varepsilon^p_s$ (> 0 dilative)")
    ax_m.set_ylabel("height (mm)")
    ax_m.set_title(f"increment {k - 1}→{k} (grey: not shearing)", fontsize="small")
    g = 100 * a.eps_s_global
    ax_c.plot(g, a.beta_band, "o-", color="C3", label="band (used by the model)")
    ax_c.plot(g, a.beta_outside, "s--", color="C0", label="outside the band (keeps its friction once it unloads)")
    ax_c.plot(g, a.beta_measured["band"], "x", color="C3", alpha=0.6, label="band, measured (plastic)")
    ax_c.plot(g, a.beta_total["band"], "+", color="0.4", alpha=0.6, label="band, total increments")
    ax_c.axvline(g[a.peak_stage], color="0.5", lw=0.8, ls=":")
    if a.split_stage <= a.num_stages:
        ax_c.axvline(g[a.split_stage - 1], color="C2", lw=0.8, ls="--")
    ax_c.axhline(0.0, color="0.6", lw=0.6)
    ax_c.set_xlabel(r"global $\varepsilon_s$ (%)")
    ax_c.set_ylabel(r"dilatancy $\beta$ (> 0 dilative)")
    ax_c.set_title(f"μ = β + μ_cv, μ_cv = {a.mu_cv:.3f}; dotted: peak stage {a.peak_stage}; "
                   f"dashed: band forms (stage {a.split_stage})", fontsize="small")
    ax_c.legend(fontsize="x-small")
    ax_c.grid(True, lw=0.3, alpha=0.5)
    return _save(fig, path)


def plot_band_maps(a, band: dict, path) -> Path:
    """Accumulated ε_s at a stage, experiment and model side by side (Fig. 13)."""
    near, s, z = section(a)
    fig = new_figure(8.0, 5.0)
    axes = fig.subplots(1, 2, sharey=True)
    vmax = float(np.nanpercentile(np.concatenate([band["measured_gamma"][near], band["model_gamma"][near]]), 99))
    for ax, key, title in ((axes[0], "measured_gamma", "experiment (DIC)"),
                           (axes[1], "model_gamma", "multiscale model")):
        values = band[key][near]
        sc = _map(ax, s[near], z[near], values, cmap="viridis", vmin=0.0, vmax=vmax)
        above = values > band["threshold"]
        ax.scatter(1e3 * s[near][above], 1e3 * z[near][above], s=3, c="w", marker=".")
        ax.set_title(title, fontsize="small")
    axes[0].set_ylabel("height (mm)")
    fig.colorbar(sc, ax=axes.tolist(), label=r"accumulated $\varepsilon_s$ (dots: > %g)" % band["threshold"])
    overlap = "no element above it" if band["overlap"] is None else f"{100 * band['overlap']:.0f} %"
    fig.suptitle(f"stage {band['stage']}: overlap of the regions above {band['threshold']:g}: "
                 f"{overlap}", fontsize="medium")
    return _save(fig, path)


__all__ = ["plot_band_maps", "plot_beta", "plot_stages", "section"]
