"""The paper's first multiscale computation: a DEM triaxial test predicted by an 8-brick model.

:func:`run` goes, as §4 of Andrade et al. (2011):

1. **Direct simulation** — the built-in DEM triaxial (:mod:`granular_ms.dem.triaxial`) on rank 0
   only (the DEM is serial and deterministic for a seed), into ``OUT/dem``. It is a cache: a
   finished run there with the same settings is reused, an unfinished one with the same
   settings is resumed from its checkpoint, anything else is run anew.
2. **PIV histories** per unit cell and of the whole sample (:func:`granular_ms.micro.history.
   piv_histories`): the octants for ``cells = 8``, the whole sample as one cell for
   ``cells = 1`` (the paper's Remark 4). Rank 0 averages, the histories are broadcast.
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
   stage 1 (:func:`linear_part`): it exists whatever the number of stages below the
   threshold. ``"raw"`` uses the DEM's μ(γ) from the first stage, whose near-zero initial μ
   (the consolidated state carries almost no shear) makes the first steps yield at once and
   puts the continuum one step behind the DEM for the whole linear part. Either choice is
   written to ``summary.json`` and to the PIV files' ``meta``.
5. **Continuum** — :func:`granular_ms.continuum.meshes.box` of 2 × 2 × 2 trilinear bricks with
   the DEM sample's reference dimensions, confining pressure and final axial strain of the
   DEM, ``steps_per_stage`` load steps per recorded DEM stage; every quadrature point takes μ, β
   from its brick's cell (:class:`~granular_ms.providers.cells_field.GridMap`), looked up with
   its own accumulated γ (``drive = "local"``) or the sample's (``"global"``).
6. **Comparison** (:mod:`granular_ms.workflows.compare`): q and ε_v versus ε_s of the direct
   simulation (global history: Love–Weber stress, convex-hull strain) and of the continuum
   (volume averages over the integration points), relative L2 differences on the common ε_s
   range, peak q of each.

Files in ``OUT`` (rank 0 writes; SI units, tension positive):

- ``dem/`` the DEM run (snapshots, ``history.csv``, ``run.json``, checkpoint);
- ``pivs/cells_C/global.csv``, ``pivs/cells_C/cell_K.csv`` the PIV histories used;
- ``direct.csv`` (``stage, eps_a, eps_s, eps_v, p, q, mu, beta, gamma``: the DEM's global curves);
- ``cells_C/curves.csv``, ``cells_C/summary.json`` (``fields.xdmf`` too if asked) per variant;
- ``comparison.csv`` all curves on the common ε_s axis;
- ``fig7_pivs_cells_C.png`` (μ and β versus γ per cell and global, the paper's Fig. 7) and
  ``fig8_response.png`` (q and ε_v versus ε_s, direct and multiscale, the paper's Fig. 8);
- ``summary.json`` everything above in numbers.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granular_ms.errors import GranularMSError, InputError
from granular_ms.pivs import PivHistory, elastic_constants, write_csv
from granular_ms.workflows.compare import common_axis, relative_l2
from granular_ms.workflows.parallel import on_root
from granular_ms.workflows.tables import write_table

log = logging.getLogger(__name__)

CELLS = (8, 1)
ELASTIC_RANGES = ("hold", "raw")
ELASTIC_SOURCES = ("probe", "fit")
#: Cell specs of :func:`granular_ms.micro.cells.cells_from_spec` for each variant.
CELL_SPECS = {8: "octants", 1: "grid:1,1,1"}
DIRECT_COLUMNS = ("stage", "eps_a", "eps_s", "eps_v", "p", "q", "mu", "beta", "gamma")


@dataclass(frozen=True)
class DemMultiscaleConfig:
    """Settings of the DEM multiscale demo (SI units; stresses as magnitudes).

    The DEM fields are those of :class:`granular_ms.dem.triaxial.TriaxialConfig` (particles,
    confining, axial_strain, snapshot_spacing, seed, inertial_number, block_steps); the rest
    set the upscaling and the continuum (see the module docstring).
    """

    particles: int = 1800
    confining: float = 170e3
    axial_strain: float = 0.2
    snapshot_spacing: float = 0.001
    seed: int = 0
    inertial_number: float = 1e-3
    block_steps: int = 1000
    cells: tuple = CELLS
    elastic: str = "probe"
    elastic_fraction: float = 0.6
    elastic_range: str = "hold"
    smooth: int = 1
    drive: str = "local"
    steps_per_stage: int = 1
    linear_solver: str = "mumps"
    write_xdmf: bool = False
    probe_strain: float = 1e-4

    def __post_init__(self):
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
        if int(self.steps_per_stage) < 1:
            raise ValueError(f"dem multiscale: steps_per_stage must be >= 1, found {self.steps_per_stage}")

    def dem_config(self):
        """The :class:`~granular_ms.dem.triaxial.TriaxialConfig` of the direct simulation."""
        from granular_ms.dem.triaxial import TriaxialConfig

        return TriaxialConfig(n_particles=self.particles, confining=self.confining,
                              axial_strain=self.axial_strain, seed=self.seed,
                              snapshot_spacing=self.snapshot_spacing,
                              inertial_number=self.inertial_number, block_steps=self.block_steps,
                              probe_strain=self.probe_strain)

    def to_dict(self) -> dict:
        return {**dataclasses.asdict(self), "cells": list(self.cells)}


# ---------------------------------------------------------------------------- 1. direct simulation
def ensure_dem_run(path: str | Path, dem_config) -> dict:
    """Run (or reuse, or resume) the DEM triaxial of ``dem_config`` in ``path``; serial.

    Returns ``run.json`` with ``"cached"`` (true when nothing had to be run).
    """
    from granular_ms.dem.triaxial import CHECKPOINT, RUN_JSON, TriaxialRun

    path = Path(path)
    wanted = dem_config.to_dict()
    info = path / RUN_JSON
    if info.exists():
        from granular_ms.jsonfile import read_json

        done = read_json(info)  # a damaged run.json is named rather than half-trusted
        if done.get("completed") and done.get("config") == wanted:
            log.info("DEM: reusing the finished run in %s (%d particles, %.1f s when it ran)",
                     path, done["n_particles"], done["wall_time_s"])
            return {**done, "cached": True}
    run = None
    if (path / CHECKPOINT).exists():
        try:
            candidate = TriaxialRun.resume(path)
        except Exception as exc:  # an unreadable checkpoint is simply run again
            log.info("DEM: the checkpoint in %s cannot be resumed (%s); running anew", path, exc)
        else:
            if candidate.config.to_dict() == wanted:
                run = candidate
                log.info("DEM: resuming the run in %s", path)
    if run is None:
        path.mkdir(parents=True, exist_ok=True)
        for old in list(path.glob("snapshot_*.npz")) + [path / CHECKPOINT, info]:
            old.unlink(missing_ok=True)
        log.info("DEM: triaxial of %d spheres at %.4g Pa to axial strain %.3g into %s",
                 dem_config.n_particles, dem_config.confining, dem_config.axial_strain, path)
        run = TriaxialRun(dem_config, path)
    summary = run.run()
    return {**summary, "cached": False}


# ---------------------------------------------------------------------------- 2.–4. PIVs and elasticity
@dataclass
class Upscaled:
    """What the grain scale hands to the continuum: histories, elastic constants, the box."""

    histories: dict  # cells -> {"global": PivHistory, "cell_0": ...}
    global_history: PivHistory
    elastic: object  # pivs.ElasticConstants
    lengths: tuple
    axial_strain: np.ndarray  # (s,) axial strain of each recorded stage
    elastic_stages: int  # stages of the linear part (0..elastic_stages-1)
    grid_shapes: dict  # cells -> (nx, ny, nz)
    q_threshold: float = float("nan")  # Pa, the q that ends the linear part
    fit: object = None  # pivs.ElasticConstants of the linear part, None if it has too few stages
    fit_error: str | None = None  # why there is no fit
    early_slope: dict = dataclasses.field(default_factory=dict)


def upscale(run_dir: str | Path, cfg: DemMultiscaleConfig) -> Upscaled:
    """Snapshots → PIV histories per variant → elastic constants (serial; see the module docstring)."""
    from granular_ms.micro.cells import cells_from_spec
    from granular_ms.micro.history import GLOBAL, piv_histories
    from granular_ms.micro.snapshot import load_snapshots
    from granular_ms.providers.cells_field import grid_shape

    snaps = load_snapshots(run_dir)
    ref = snaps[0]
    histories, shapes = {}, {}
    for c in cfg.cells:
        cells = cells_from_spec(CELL_SPECS[c], ref)
        hist = piv_histories(snaps, cells)
        if cfg.smooth != 1:
            hist = {k: h.smoothed(cfg.smooth) for k, h in hist.items()}
        histories[c], shapes[c] = hist, grid_shape(cells)
    glob = histories[cfg.cells[0]][GLOBAL]
    threshold = cfg.elastic_fraction * float(np.nanmax(glob.q))
    end = linear_part(glob, threshold)  # stages 0..end-1 are the linear part
    fit = _fit_or_reason(glob, threshold)
    if cfg.elastic == "probe":
        from granular_ms.providers.dem import dem_elastic_constants

        elastic = dem_elastic_constants(run_dir)
    elif isinstance(fit, str):
        raise InputError(f"DEM run {run_dir}: {fit}; the probe of the consolidated packing "
                         "(elastic = probe) does not depend on it")
    else:
        elastic = dataclasses.replace(fit, method=f"fit of stages 0..{fit.stages_used - 1} ({fit.method})")
    if cfg.elastic_range == "hold":
        histories = {c: {k: hold_elastic_range(h, end) for k, h in hist.items()}
                     for c, hist in histories.items()}
    axial = np.array([float(s.meta.get("axial_strain", np.nan)) for s in snaps])
    log.info("elastic constants (%s): K = %.5g Pa, G = %.5g Pa, nu = %.4f; linear part: stages "
             "0..%d (q <= %.4g Pa)", elastic.method, elastic.bulk, elastic.shear, elastic.poisson,
             end - 1, threshold)
    return Upscaled(histories, histories[cfg.cells[0]][GLOBAL], elastic, tuple(float(v) for v in ref.lengths),
                    axial, end, shapes, q_threshold=threshold,
                    fit=None if isinstance(fit, str) else fit,
                    fit_error=fit if isinstance(fit, str) else None, early_slope=_early_slope(glob))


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


def hold_elastic_range(history: PivHistory, stages: int) -> PivHistory:
    """A copy with μ of stages ``0..stages−2`` set to μ of stage ``stages − 1``.

    The first ``stages`` stages are the linear part the elastic constants were fitted on; the
    cone is held open to the friction the region has where it leaves that part, so the
    continuum responds elastically there (see the module docstring). β is unchanged. Recorded in
    ``meta["elastic_range"]``.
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


def direct_curves(history: PivHistory, axial_strain: np.ndarray) -> dict[str, np.ndarray]:
    """The direct simulation's global curves (the columns of ``direct.csv``)."""
    return {"stage": history.stage.astype(float), "eps_a": np.asarray(axial_strain, float),
            "eps_s": history.eps_s, "eps_v": history.eps_v, "p": history.p, "q": history.q,
            "mu": history.mu, "beta": history.beta, "gamma": history.gamma}


# ---------------------------------------------------------------------------- 5. continuum
def solve_continuum(up: Upscaled, cells: int, cfg: DemMultiscaleConfig, comm,
                    out_dir: Path | None = None) -> tuple[list, dict]:
    """The 8-brick continuum driven by the histories of variant ``cells``; all ranks.

    Returns the step records and the run summary; writes ``curves.csv``, ``summary.json`` (and
    ``fields.xdmf`` if ``cfg.write_xdmf``) into ``out_dir`` when given.
    """
    from granular_ms.continuum import meshes, output
    from granular_ms.continuum.triaxial import TriaxialSolver, summarise
    from granular_ms.settings import Loading, Material, SolverOptions
    from granular_ms.micro.history import cell_key
    from granular_ms.providers.cells_field import CellPIVField, GridMap

    t0 = time.perf_counter()
    hist = up.histories[cells]
    regions = [hist[cell_key(k)] for k in range(int(np.prod(up.grid_shapes[cells])))]
    field = CellPIVField(regions, GridMap(up.grid_shapes[cells]), drive=cfg.drive)
    stages = len(up.axial_strain) - 1
    final = float(up.axial_strain[-1])
    material = Material(up.elastic.shear, up.elastic.poisson)
    loading = Loading(cfg.confining, final, stages * int(cfg.steps_per_stage))
    tagged = meshes.box(comm, up.lengths, (2, 2, 2))
    solver = TriaxialSolver(tagged, material, loading, field, SolverOptions(linear=cfg.linear_solver))
    try:
        if out_dir is not None and cfg.write_xdmf:
            with output.FieldWriter(out_dir / "fields.xdmf", tagged.mesh) as writer:
                solver.run(writer)
        else:
            solver.run()
        summary = summarise(solver, time.perf_counter() - t0)
    finally:
        solver.close()
    summary["cells"] = cells
    if out_dir is not None:
        output.write_curves(out_dir / "curves.csv", solver.records, comm)
        output.write_json(out_dir / "summary.json", summary, comm)
    return solver.records, summary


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
def run(out: str | Path, cfg: DemMultiscaleConfig = DemMultiscaleConfig(), comm=None) -> dict:
    """The whole demo into ``out`` (see the module docstring); returns ``summary.json``'s content.

    Collective: call on every rank of ``comm`` (default ``MPI.COMM_WORLD``).
    """
    from mpi4py import MPI

    from granular_ms import plots
    from granular_ms.continuum import output

    comm = MPI.COMM_WORLD if comm is None else comm
    out = Path(out)
    t0 = time.perf_counter()
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    dem = _on_root(comm, lambda: ensure_dem_run(out / "dem", cfg.dem_config()), "the DEM run")
    t_dem = time.perf_counter() - t0
    up = _on_root(comm, lambda: upscale(out / "dem", cfg), "the PIV extraction")
    t_up = time.perf_counter() - t0 - t_dem
    direct = direct_curves(up.global_history, up.axial_strain)

    results, variants = {}, {}
    for cells in cfg.cells:
        vdir = out / f"cells_{cells}"
        if comm.rank == 0:
            vdir.mkdir(parents=True, exist_ok=True)
        comm.Barrier()
        records, run_summary = solve_continuum(up, cells, cfg, comm, vdir)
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


def _on_root(comm, fn, what: str):
    """:func:`on_root`, with the package's own errors raised as themselves on every rank, so
    that a bad input or a failed calibration ends in its one-line message."""
    def guarded():
        try:
            return fn(), None
        except GranularMSError as exc:
            return None, exc
    value, error = on_root(comm, guarded, what)
    if error is not None:
        raise error
    return value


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


__all__ = ["CELLS", "CELL_SPECS", "DemMultiscaleConfig", "ELASTIC_SOURCES", "Upscaled", "compare",
           "direct_curves", "ensure_dem_run", "hold_elastic_range", "linear_part", "run",
           "solve_continuum", "upscale", "write_pivs"]
