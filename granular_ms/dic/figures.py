"""The figure of a DIC analysis: β map, accumulated ε_s map, β curves and load curve.

Sections are vertical planes through the specimen axis, turned to the band's dip direction
(found from the band elements), so that the band shows as an inclined stripe (as Fig. 10 of
the paper). Axes keep the sign convention, except where a label says otherwise.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from granular_ms.atomic import atomic_write
from granular_ms.plots import new_figure


def section_direction(a) -> np.ndarray:
    """Horizontal unit vector of the band's dip direction (x if the band is too small)."""
    pts = a.centres[a.in_band]
    if pts.shape[0] < 4:
        return np.array([1.0, 0.0])
    _, _, vt = np.linalg.svd(pts - pts.mean(axis=0), full_matrices=False)
    normal = vt[-1]
    h = normal[:2]
    n = np.linalg.norm(h)
    return h / n if n > 1e-9 else np.array([1.0, 0.0])


def section(a) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(near, s, z)``: mask of the elements in the section layer, their section coordinate
    and height above the bottom platen (m)."""
    d = section_direction(a)
    rel = a.centres[:, :2] - np.array(a.specimen.centre)
    s = rel @ d
    off = rel @ np.array([-d[1], d[0]])
    h = float(np.max(a.grid.spacing))
    near = np.abs(off) <= 0.5 * h + 1e-12
    return near, s, a.centres[:, 2] - a.specimen.z_bottom


def plot_analysis(a, path: str | Path, title: str | None = None) -> Path:
    """Write the four-panel PNG of an analysis."""
    fig = new_figure(15.0, 4.6)
    ax_g, ax_b, ax_c, ax_q = fig.subplots(1, 4, width_ratios=[0.8, 0.8, 1.2, 1.2])
    near, s, z = section(a)
    after = min(a.split_stage, a.num_stages)
    size = 22.0
    sc = ax_g.scatter(1e3 * s[near], 1e3 * z[near], c=a.gamma[-1][near], s=size, marker="s",
                      cmap="viridis")
    fig.colorbar(sc, ax=ax_g, label=r"accumulated $\varepsilon_s = \sum\Delta\varepsilon_s$")
    ax_g.set_title(f"stage {a.num_stages}", fontsize="small")
    # β only where the element shears: elsewhere Δε_s is noise and so is the ratio
    es = a.eps_s[after - 1]
    shearing = es >= 0.1 * np.nanpercentile(es, 95)
    beta = np.where(shearing, a.beta_plastic[after - 1], np.nan)[near]
    finite = beta[np.isfinite(beta)]
    lim = float(np.percentile(np.abs(finite), 98)) if finite.size else 1.0
    ax_b.scatter(1e3 * s[near], 1e3 * z[near], c="0.85", s=size, marker="s")
    # only finite values: matplotlib fails on a colour array without any
    shown = np.isfinite(beta)
    sc = ax_b.scatter(1e3 * s[near][shown], 1e3 * z[near][shown], c=beta[shown], s=size,
                      marker="s", cmap="coolwarm", vmin=-lim, vmax=lim)
    fig.colorbar(sc, ax=ax_b, label=r"element plastic $\beta = \Delta\varepsilon^p_v/\Delta\varepsilon^p_s$")
    ax_b.set_title(f"increment {after - 1}→{after} (grey: not shearing)", fontsize="small")
    for ax in (ax_g, ax_b):
        band = near & a.in_band
        ax.scatter(1e3 * s[band], 1e3 * z[band], s=3, c="k", marker=".")
        ax.set_aspect("equal")
        ax.set_xlabel("section coordinate (mm)")
        ax.set_ylabel("height above the bottom platen (mm)")
    g = a.eps_s_global
    ax_c.plot(100 * g, a.beta_band, "o-", color="C3", label="band")
    ax_c.plot(100 * g, a.beta_outside, "s--", color="C0", label="outside (frozen after peak)")
    ax_c.plot(100 * g, a.beta_measured["band"], "x", color="C3", alpha=0.6,
              label="band, measured (before the rules)")
    ax_c.axvline(100 * g[a.peak_stage], color="0.5", lw=0.8, ls=":")
    ax_c.axhline(0.0, color="0.6", lw=0.6)
    ax_c.set_xlabel(r"global $\varepsilon_s$ (%)")
    ax_c.set_ylabel(r"dilatancy $\beta$ (> 0 dilative)")
    ax_c.legend(fontsize="x-small")
    ax_c.set_title(f"μ = β + μ_cv, μ_cv = {a.mu_cv:.3f}", fontsize="small")
    cv = a.curve
    ax_q.plot(-100 * cv.axial_strain, cv.q / 1e3, "-", color="k", lw=1.0)
    rows = [cv.row_of(int(k)) for k in a.stages]
    ax_q.plot(-100 * cv.axial_strain[rows], cv.q[rows] / 1e3, "o", color="C1", label="DIC stages")
    c = a.calibration
    ax_q.plot(-100 * c.onset_axial_strain, c.onset_q / 1e3, "v", color="C2", ms=9,
              label="onset of plasticity")
    pk = cv.row_of(c.peak_stage)
    ax_q.plot(-100 * cv.axial_strain[pk], cv.q[pk] / 1e3, "^", color="C3", ms=9, label="peak")
    ax_q.set_xlabel(r"$-\varepsilon_a$ (%, compression positive)")
    ax_q.set_ylabel("deviator stress q (kPa)")
    ax_q.legend(fontsize="x-small")
    ax_q.set_title(f"G = {c.shear_modulus / 1e6:.4g} MPa (ν = {c.poisson:g})", fontsize="small")
    if title:
        fig.suptitle(title)
    return atomic_write(Path(path), lambda fh: fig.savefig(fh, format="png", dpi=110))
