"""The paper's first multiscale computation: a DEM triaxial test predicted by an 8-brick model.

:func:`run` goes, as §4 of Andrade et al. (2011):

1. **Direct simulation** — the built-in DEM triaxial (:mod:`granular_ms.dem.triaxial`) on rank 0
   only (the DEM is serial and deterministic for a seed), into ``OUT/dem``. It is a cache
   (:func:`granular_ms.dem.runcache.ensure_run`, as for ``granular-ms dem triaxial``): a
   finished run there with the same settings is reused, an unfinished one with the same
   settings is resumed from its checkpoint, anything else is run anew.
2. **PIV histories** (plastic internal variables μ, β) per unit cell and of the whole sample,
   by the upscaling pipeline of the ``dem`` provider and ``granular-ms pivs``
   (:func:`granular_ms.micro.upscale.cell_histories`): the octants for ``cells = 8``, the
   whole sample as one cell for ``cells = 1`` (the paper's Remark 4). Rank 0 averages, the
   histories are broadcast.
3. **Elastic constants** K, G (``elastic = "probe"``, default) from the small-strain probes of
   the consolidated packing that the DEM records before shearing (:mod:`granular_ms.dem.probe`,
   ``run.json``'s ``elastic_probe``): the contact-level elastic response, independent of how
   many recorded stages fall in the linear part of the shearing curve. ``elastic = "fit"``
   fits them instead to the stages before q first exceeds ``elastic_fraction`` × peak q
   (:func:`granular_ms.pivs.elastic_constants`), which needs at least two stages after the
   first there: with stages 0.001 of axial strain apart the dense packing's curve bends from
   the second increment on, so that count depends on the build (see
   ``docs/dem-elastic-constants.md``).
4. **The elastic range.** With ``elastic_range = "hold"`` (default) μ of every cell is held,
   for γ up to the cell's γ at the last stage of the linear part, at the cell's μ of that
   stage (the cone through the state where the DEM leaves its linear part), so the continuum
   is elastic where the DEM is; beyond it μ and β follow the DEM, stage by stage, which is
   what drives the hardening (and softening). The last stage of the linear part is the last
   stage before the sample's q first exceeds ``elastic_fraction`` × peak q, and at least
   stage 1 (:func:`granular_ms.micro.upscale.linear_part`): it exists whatever the number of
   stages below the threshold. ``"raw"`` uses the DEM's μ(γ) from the first stage, whose
   near-zero initial μ (the consolidated state carries almost no shear) makes the first steps
   yield at once and puts the continuum one step behind the DEM for the whole linear part.
   Either choice is written to ``summary.json``, to the PIV files' ``meta`` and to the
   ``[provider]`` table of the run.toml files (``elastic_range``, ``elastic_fraction``).
5. **Continuum** — :func:`granular_ms.continuum.meshes.box` of 2 × 2 × 2 trilinear bricks with
   the DEM sample's reference dimensions, confining pressure and final axial strain of the
   DEM, ``steps_per_stage`` load steps per recorded DEM stage; every quadrature point takes μ, β
   from its brick's cell (:class:`~granular_ms.providers.cells_field.GridMap`), looked up with
   its own accumulated γ (``drive = "local"``) or the sample's (``"global"``). Each variant is
   a run configuration, written as ``cells_C/run.toml`` and run by
   :func:`granular_ms.multiscale.run_continuum`: ``granular-ms triaxial cells_C/run.toml``
   gives the same curves (its ``dem`` provider reads the DEM run in ``OUT/dem`` through the
   same pipeline).
6. **Comparison** (:mod:`granular_ms.workflows.compare`): q and ε_v versus ε_s of the direct
   simulation (global history: Love–Weber stress, convex-hull strain) and of the continuum
   (volume averages over the integration points), relative L2 differences on the common ε_s
   range, peak q of each.

Files in ``OUT`` (rank 0 writes; SI units, tension positive):

- ``dem/`` the DEM run (snapshots, ``history.csv``, ``run.json``, checkpoint);
- ``pivs/cells_C/global.csv``, ``pivs/cells_C/cell_K.csv`` the PIV histories used;
- ``direct.csv`` (``stage, eps_a, eps_s, eps_v, p, q, mu, beta, gamma``: the DEM's global curves);
- ``cells_C/run.toml``, ``cells_C/curves.csv``, ``cells_C/summary.json`` (``fields.xdmf`` too
  if asked) per variant;
- ``comparison.csv`` all curves on the common ε_s axis;
- ``fig7_pivs_cells_C.png`` (μ and β versus γ per cell and global, the paper's Fig. 7) and
  ``fig8_response.png`` (q and ε_v versus ε_s, direct and multiscale, the paper's Fig. 8);
- ``summary.json`` everything above in numbers.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granular_ms.errors import GranularMSError, InputError
from granular_ms.micro.upscale import ELASTIC_RANGES, CellHistories, UpscaleOptions
from granular_ms.pivs import PivHistory, elastic_constants, write_csv
from granular_ms.workflows.compare import common_axis, relative_l2
from granular_ms.workflows.parallel import on_root
from granular_ms.workflows.tables import write_table

log = logging.getLogger(__name__)

CELLS = (8, 1)
ELASTIC_SOURCES = ("probe", "fit")
#: Cell specs of :func:`granular_ms.micro.cells.cells_from_spec` for each variant.
CELL_SPECS = {8: "octants", 1: "grid:1,1,1"}
DIRECT_COLUMNS = ("stage", "eps_a", "eps_s", "eps_v", "p", "q", "mu", "beta", "gamma")


@dataclass(frozen=True)
class DirectSimulationSettings:
    """The direct simulation (DNS) of a demo that compares a multiscale model with it, and the
    continuum's stepping (SI units; stresses as magnitudes). The DEM fields are those of
    :class:`granular_ms.dem.triaxial.TriaxialConfig` (particles, confining, axial_strain,
    snapshot_spacing, seed, inertial_number, block_steps, probe_strain)."""

    particles: int = 1800
    confining: float = 170e3
    axial_strain: float = 0.2
    snapshot_spacing: float = 0.001
    seed: int = 0
    inertial_number: float = 1e-3
    block_steps: int = 1000
    probe_strain: float = 1e-4
    steps_per_stage: int = 1
    linear_solver: str = "mumps"

    #: The demo's name in messages.
    label = "dem multiscale"

    def __post_init__(self):
        if int(self.steps_per_stage) < 1:
            raise ValueError(f"{self.label}: steps_per_stage must be >= 1, found {self.steps_per_stage}")

    def dem_config(self):
        """The :class:`~granular_ms.dem.triaxial.TriaxialConfig` of the direct simulation."""
        from granular_ms.dem.triaxial import TriaxialConfig

        return TriaxialConfig(n_particles=self.particles, confining=self.confining,
                              axial_strain=self.axial_strain, seed=self.seed,
                              snapshot_spacing=self.snapshot_spacing,
                              inertial_number=self.inertial_number, block_steps=self.block_steps,
                              probe_strain=self.probe_strain)


@dataclass(frozen=True)
class DemMultiscaleConfig(DirectSimulationSettings):
    """Settings of the DEM multiscale demo: the direct simulation's
    (:class:`DirectSimulationSettings`), then the upscaling and the continuum (see the module
    docstring)."""

    cells: tuple = CELLS
    elastic: str = "probe"
    elastic_fraction: float = 0.6
    elastic_range: str = "hold"
    smooth: int = 1
    drive: str = "local"
    write_xdmf: bool = False

    def __post_init__(self):
        super().__post_init__()
        cells = tuple(int(c) for c in self.cells)
        object.__setattr__(self, "cells", cells)
        if not cells or any(c not in CELL_SPECS for c in cells):
            raise ValueError(f"dem multiscale: cells must be among {tuple(CELL_SPECS)}, found {self.cells}")
        if self.elastic not in ELASTIC_SOURCES:
            raise ValueError(f"dem multiscale: elastic must be one of {ELASTIC_SOURCES}, "
                             f"found {self.elastic!r}")
        if self.elastic_range not in ELASTIC_RANGES:
            raise ValueError(f"dem multiscale: elastic_range must be one of {ELASTIC_RANGES}, "
                             f"found {self.elastic_range!r}")
        if not 0 < self.elastic_fraction < 1:
            raise ValueError(f"dem multiscale: elastic_fraction must lie in (0, 1), found {self.elastic_fraction}")
        if self.drive not in ("local", "global"):
            raise ValueError(f"dem multiscale: drive must be 'local' or 'global', found {self.drive!r}")

    def upscale_options(self, cells: int) -> UpscaleOptions:
        """The upscaling of variant ``cells`` (the ``dem`` provider's keys of its run.toml)."""
        return UpscaleOptions(cells=CELL_SPECS[cells], smooth=self.smooth,
                              elastic_range=self.elastic_range,
                              elastic_fraction=self.elastic_fraction)

    def to_dict(self) -> dict:
        return {**dataclasses.asdict(self), "cells": list(self.cells)}


# ---------------------------------------------------------------------------- 2.–4. PIVs and elasticity
@dataclass
class Upscaled:
    """What the grain scale hands to the continuum: histories, elastic constants, the box."""

    variants: dict  # cells -> CellHistories
    global_history: PivHistory
    elastic: object  # pivs.ElasticConstants
    lengths: tuple
    axial_strain: np.ndarray  # (s,) axial strain of each recorded stage
    elastic_stages: int  # stages of the linear part (0..elastic_stages-1)
    q_threshold: float = float("nan")  # Pa, the q that ends the linear part
    fit: object = None  # pivs.ElasticConstants of the linear part, None if it has too few stages
    fit_error: str | None = None  # why there is no fit
    early_slope: dict = dataclasses.field(default_factory=dict)

    @property
    def histories(self) -> dict:
        """cells -> {"global": PivHistory, "cell_0": ...}"""
        return {c: v.histories for c, v in self.variants.items()}


def upscale(run_dir: str | Path, cfg: DemMultiscaleConfig) -> Upscaled:
    """Snapshots → PIV histories per variant → elastic constants (serial; see the module docstring)."""
    from granular_ms.micro.snapshot import load_snapshots
    from granular_ms.micro.upscale import cell_histories

    snaps = load_snapshots(run_dir)
    variants: dict[int, CellHistories] = {c: cell_histories(snaps, cfg.upscale_options(c))
                                          for c in cfg.cells}
    first = variants[cfg.cells[0]]
    glob = first.global_history
    end, threshold = first.linear_part()  # stages 0..end-1 are the linear part
    fit = _fit_or_reason(glob, threshold)
    if cfg.elastic == "probe":
        from granular_ms.providers.dem import dem_elastic_constants

        elastic = dem_elastic_constants(run_dir)
    elif isinstance(fit, str):
        raise InputError(f"DEM run {run_dir}: {fit}; the probe of the consolidated packing "
                         "(elastic = probe) does not depend on it")
    else:
        elastic = dataclasses.replace(fit, method=f"fit of stages 0..{fit.stages_used - 1} ({fit.method})")
    axial = np.array([float(s.meta.get("axial_strain", np.nan)) for s in snaps])
    log.info("elastic constants (%s): K = %.5g Pa, G = %.5g Pa, nu = %.4f; linear part: stages "
             "0..%d (q <= %.4g Pa)", elastic.method, elastic.bulk, elastic.shear, elastic.poisson,
             end - 1, threshold)
    return Upscaled(variants, glob, elastic, tuple(float(v) for v in first.reference.lengths),
                    axial, end, q_threshold=threshold,
                    fit=None if isinstance(fit, str) else fit,
                    fit_error=fit if isinstance(fit, str) else None, early_slope=_early_slope(glob))


def _fit_or_reason(history: PivHistory, q_threshold: float):
    """The fit of the linear part, or why there is none (a one-line reason)."""
    try:
        return elastic_constants(history, q_threshold)
    except GranularMSError as exc:
        return str(exc)


def _early_slope(history: PivHistory) -> dict:
    """Secant moduli of the first recorded increment of the shearing (for comparison)."""
    d_sig, d_eps = history.stress[1] - history.stress[0], history.strain[1] - history.strain[0]
    if not (np.all(np.isfinite(d_sig)) and np.all(np.isfinite(d_eps))):
        return {}
    from granular_ms import tensors

    dq = float(history.q[1] - history.q[0])
    es = float(tensors.deviatoric_strain(d_eps))
    return {"stage": int(history.stage[1]), "d_q": dq, "d_eps_s": es,
            "shear_modulus": dq / (3 * es) if es > 0 else None}


def direct_curves(history: PivHistory, axial_strain: np.ndarray) -> dict[str, np.ndarray]:
    """The direct simulation's global curves (the columns of ``direct.csv``)."""
    return {"stage": history.stage.astype(float), "eps_a": np.asarray(axial_strain, float),
            "eps_s": history.eps_s, "eps_v": history.eps_v, "p": history.p, "q": history.q,
            "mu": history.mu, "beta": history.beta, "gamma": history.gamma}


# ---------------------------------------------------------------------------- 5. continuum
def run_config(up: Upscaled, cells: int, cfg: DemMultiscaleConfig, dem_dir: Path) -> dict:
    """The run configuration of variant ``cells`` (the tables of ``cells_C/run.toml``): the
    8-brick box of the sample's size, K and G, the DEM's loading, and the ``dem`` provider on
    the run in ``dem_dir`` with the upscaling of :meth:`DemMultiscaleConfig.upscale_options`."""
    stages = len(up.axial_strain) - 1
    upscaling = cfg.upscale_options(cells)
    return {
        "mesh": {"kind": "box", "lengths": [float(v) for v in up.lengths], "cells": [2, 2, 2]},
        "material": {"shear_modulus": float(up.elastic.shear), "poisson": float(up.elastic.poisson)},
        "loading": {"confining": float(cfg.confining), "axial_strain": float(up.axial_strain[-1]),
                    "steps": stages * int(cfg.steps_per_stage)},
        "solver": {"linear": cfg.linear_solver},
        "provider": {"name": "dem", "run": str(dem_dir), "cells": upscaling.cells,
                     "mapping": "cell", "drive": cfg.drive, "smooth": upscaling.smooth,
                     "elastic_range": upscaling.elastic_range,
                     "elastic_fraction": upscaling.elastic_fraction,
                     "triaxial": cfg.dem_config().to_dict()},
        "output": {"xdmf": bool(cfg.write_xdmf)},
    }


RUN_TOML = "run.toml"
_TOML_HEADER = """The continuum of `demo dem-multiscale`, variant of {cells} unit cell(s): granular-ms triaxial
on this file (with --out DIR) repeats the demo's curves.csv; the [provider] reads the DEM run
in {dem} (reused when it holds the run of [provider.triaxial], run there otherwise)."""


def solve_continuum(up: Upscaled, cells: int, cfg: DemMultiscaleConfig, comm, out_dir: Path,
                    dem_dir: Path):
    """The 8-brick continuum driven by the histories of variant ``cells``; all ranks.

    Writes ``run.toml`` (:func:`run_config`, naming the DEM run ``dem_dir``) into ``out_dir``
    and runs it (:func:`granular_ms.multiscale.run_continuum`, with the field of the histories
    already made): ``curves.csv``, ``summary.json`` (and ``fields.xdmf`` if
    ``cfg.write_xdmf``). Returns the :class:`~granular_ms.multiscale.ContinuumRun`.
    """
    from granular_ms import config, tomlfile
    from granular_ms.atomic import atomic_write
    from granular_ms.multiscale import run_continuum
    from granular_ms.providers.cells_field import field_from_histories

    data = run_config(up, cells, cfg, dem_dir)
    text = tomlfile.dumps(data, _TOML_HEADER.format(cells=cells, dem=dem_dir))

    def write():
        out_dir.mkdir(parents=True, exist_ok=True)
        atomic_write(out_dir / RUN_TOML, lambda fh: fh.write(text), text=True)
    on_root(comm, write, f"writing {out_dir / RUN_TOML}")
    run_cfg = config.from_dict(data, source=str(dem_dir.parent / f"cells_{cells}" / RUN_TOML))
    p = data["provider"]
    field = field_from_histories(up.variants[cells], mapping=p["mapping"], drive=p["drive"],
                                 source=f"dem {dem_dir}")
    return run_continuum(run_cfg, comm, out_dir, field=field)


# ---------------------------------------------------------------------------- 6. comparison
def compare(direct: dict, records) -> dict:
    """Relative L2 differences (q and ε_v versus ε_s) and peak q of direct and multiscale."""
    es = np.array([r.eps_s for r in records])
    q = np.array([r.q for r in records])
    ev = np.array([r.eps_v for r in records])
    dq = relative_l2(direct["eps_s"], direct["q"], es, q)
    dv = relative_l2(direct["eps_s"], direct["eps_v"], es, ev)
    return {"relative_l2_q": dq.relative_l2, "relative_l2_eps_v": dv.relative_l2,
            "eps_s_range": [dq.x_lo, dq.x_hi], "peak_q_direct": float(np.nanmax(direct["q"])),
            "peak_q_multiscale": float(q.max()),
            "final_q_direct": float(direct["q"][-1]), "final_q_multiscale": float(q[-1])}


def _curve_table(direct: dict, results: dict) -> dict[str, np.ndarray]:
    xs = [np.array([r.eps_s for r in recs]) for recs in results.values()]
    grid = common_axis(direct["eps_s"], np.concatenate(xs)) if xs else direct["eps_s"]
    for x in xs:
        grid = grid[grid <= x.max() + 1e-15]
    table = {"eps_s": grid,
             "q_direct": np.interp(grid, direct["eps_s"], direct["q"]),
             "eps_v_direct": np.interp(grid, direct["eps_s"], direct["eps_v"])}
    for cells, recs in results.items():
        es = np.array([r.eps_s for r in recs])
        order = np.argsort(es, kind="stable")
        table[f"q_cells_{cells}"] = np.interp(grid, es[order], np.array([r.q for r in recs])[order])
        table[f"eps_v_cells_{cells}"] = np.interp(grid, es[order], np.array([r.eps_v for r in recs])[order])
    return table


# ---------------------------------------------------------------------------- the whole job
def run(out: str | Path, cfg: DemMultiscaleConfig = DemMultiscaleConfig(), comm=None,
        final: str | Path | None = None) -> dict:
    """The whole demo into ``out`` (see the module docstring); returns ``summary.json``'s content.

    ``final`` is where ``out`` will be once written (default ``out`` itself; a staging
    directory is moved there): the run.toml files name the DEM run there. Collective: call on
    every rank of ``comm`` (default ``MPI.COMM_WORLD``).
    """
    from mpi4py import MPI

    from granular_ms import plots
    from granular_ms.continuum import output
    from granular_ms.dem.runcache import ensure_run

    comm = MPI.COMM_WORLD if comm is None else comm
    out = Path(out)
    final = Path(os.path.abspath(out if final is None else final))
    t0 = time.perf_counter()
    on_root(comm, lambda: out.mkdir(parents=True, exist_ok=True), f"creating {out}")
    # OUT/dem is the demo's own cache: a run of other settings there is replaced
    dem = ensure_run(out / "dem", cfg.dem_config(), comm=comm, overwrite=True,
                     option="the DEM run")
    t_dem = time.perf_counter() - t0
    up = on_root(comm, lambda: upscale(out / "dem", cfg), "the PIV extraction")
    t_up = time.perf_counter() - t0 - t_dem
    direct = direct_curves(up.global_history, up.axial_strain)

    results, variants = {}, {}
    for cells in cfg.cells:
        done = solve_continuum(up, cells, cfg, comm, out / f"cells_{cells}", final / "dem")
        records, run_summary = done.records, done.summary
        results[cells] = records
        variants[str(cells)] = {**compare(direct, records),
                                "wall_time_s": run_summary["wall_time_s"],
                                "steps": run_summary["steps"],
                                "newton_iterations": run_summary["newton_iterations"],
                                "step_cuts": run_summary["step_cuts"]}
        log.info("%d cell(s): relative L2 difference q %.4f, eps_v %.4f; peak q %.5g Pa (direct %.5g Pa)",
                 cells, variants[str(cells)]["relative_l2_q"], variants[str(cells)]["relative_l2_eps_v"],
                 variants[str(cells)]["peak_q_multiscale"], variants[str(cells)]["peak_q_direct"])
    t_fe = time.perf_counter() - t0 - t_dem - t_up

    figures = {}
    if comm.rank == 0:
        for cells, hist in up.histories.items():
            write_pivs(out / "pivs" / f"cells_{cells}", hist)
            if cells > 1 or len(cfg.cells) == 1:
                name = f"fig7_pivs_cells_{cells}.png"
                plots.plot_pivs(hist, out / name, title=f"PIVs of the DEM: {cells} unit cell(s) and "
                                "the whole sample" + _range_note(cfg))
                figures[f"fig7_cells_{cells}"] = name
        write_table(out / "direct.csv", direct)
        write_table(out / "comparison.csv", _curve_table(direct, results))
        curves = [("direct simulation (DEM)", direct["eps_s"], direct["q"], direct["eps_v"])]
        for cells, recs in results.items():
            curves.append((f"multiscale, {cells} cell{'s' if cells > 1 else ''} "
                           f"(L2 q {100 * variants[str(cells)]['relative_l2_q']:.1f} %)",
                           [r.eps_s for r in recs], [r.q for r in recs], [r.eps_v for r in recs]))
        plots.plot_response(curves, out / "fig8_response.png",
                            title=f"DEM triaxial, {cfg.particles} spheres, {cfg.confining / 1e3:g} kPa")
        figures["fig8"] = "fig8_response.png"
    summary = {
        "demo": "dem-multiscale",
        "config": cfg.to_dict(),
        "ranks": comm.size,
        "dem": {k: dem.get(k) for k in ("n_particles", "steps", "wall_time_s", "peak_q",
                                        "axial_strain_at_peak_q", "max_inertial_number",
                                        "max_unbalanced_force", "cached")},
        "stages": int(len(up.axial_strain)),
        "elastic": _elastic_summary(up, cfg, dem.get("elastic_probe")),
        "linear_part": {"stages": up.elastic_stages, "last_stage": up.elastic_stages - 1,
                        "q_threshold": up.q_threshold,
                        "rule": "stages before q first exceeds elastic_fraction x peak q, "
                                "at least stages 0 and 1"},
        "elastic_range": cfg.elastic_range,
        "peak_q_direct": float(np.nanmax(direct["q"])),
        "variants": variants,
        "figures": figures,
        "wall_time_s": {"dem": t_dem, "upscaling": t_up, "continuum": t_fe,
                        "total": time.perf_counter() - t0},
    }
    output.write_json(out / "summary.json", summary, comm)
    return summary


def _elastic_summary(up: Upscaled, cfg: DemMultiscaleConfig, probe: dict | None) -> dict:
    """The elastic constants used, and the other measurements of them for comparison."""
    e = up.elastic
    out = {"source": cfg.elastic, "method": e.method, "bulk_modulus": e.bulk,
           "shear_modulus": e.shear, "young_modulus": e.young, "poisson": e.poisson}
    if probe:
        out["probe"] = {k: probe[k] for k in ("amplitude", "bulk_modulus", "shear_modulus",
                                              "young_modulus", "poisson", "linearity",
                                              "love_weber_mismatch")}
        out["probe"]["amplitudes"] = [{k: a[k] for k in ("amplitude", "bulk_modulus", "shear_modulus")}
                                      for a in probe["amplitudes"]]
    f = up.fit
    out["fit"] = ({"bulk_modulus": f.bulk, "shear_modulus": f.shear, "poisson": f.poisson,
                   "stages_used": f.stages_used, "q_max": f.q_max} if f is not None else
                  {"error": up.fit_error})
    out["early_slope"] = up.early_slope
    return out


def _range_note(cfg: DemMultiscaleConfig) -> str:
    return " (μ held over the linear part)" if cfg.elastic_range == "hold" else ""


def write_pivs(directory: Path, histories: dict) -> list[Path]:
    """One CSV per region (:func:`granular_ms.pivs.write_csv`)."""
    return [write_csv(directory / f"{key}.csv", h) for key, h in histories.items()]


__all__ = ["CELLS", "CELL_SPECS", "DemMultiscaleConfig", "ELASTIC_SOURCES", "RUN_TOML", "Upscaled",
           "compare", "direct_curves", "run", "run_config", "solve_continuum", "upscale",
           "write_pivs"]
