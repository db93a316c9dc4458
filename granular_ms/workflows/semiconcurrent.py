"""Semi-concurrent FE × DEM: the 8-brick triaxial with a live grain cell in every brick.

:func:`run` puts three predictions of the same DEM triaxial side by side:

1. **Direct simulation (DNS)** — the built-in DEM triaxial of the DEM multiscale demo
   (:mod:`granular_ms.workflows.dem_multiscale`, :func:`~granular_ms.dem.runcache.ensure_run`),
   cached in ``OUT/dem``; its global curves, PIV histories and elastic probe as there.
2. **Hierarchical** — the 8-brick continuum of that demo, each brick driven by the PIV
   history its octant of the DNS recorded (:func:`~granular_ms.workflows.dem_multiscale.solve_continuum`).
3. **Semi-concurrent** — the same 8-brick continuum (mesh, K and G of the DNS's probe, loading,
   steps), each brick with its own live periodic grain cell (``hot = "all"``, the ``live``
   provider, :class:`~granular_ms.providers.live_cells.LiveCellField`): at every load step the
   cell is driven by its brick's deviatoric strain increment with its mean stress servo-held at
   the brick's, and answers μ = −q/p and β = Δε_v/Δε_s for the next step. A cell holds
   ``cell_particles`` spheres (default 1800/8: the grains of one octant), of the DNS's size
   distribution and contact law, seeded by (``seed``, element id), compacted isotropically to
   the brick's first mean stress (the confining pressure) with the particle friction lowered to
   ``compaction_friction`` (default 0.02), then held there with the grains' friction. The DNS is
   consolidated frictionless too, but between walls, from a lattice, at a higher rate: its core
   ends at a solid fraction of 0.636 (seed 0), which a periodic cell compacted frictionless
   overshoots (0.643 on average over the 8 cells) and a friction of 0.02 matches (0.637 over
   the 8 cells of seed 1). A denser cell peaks higher and dilates sooner. The cells work in
   the continuum's small-strain measure (``strain_measure = "small"``,
   :class:`~granular_ms.semiconcurrent.measure.SmallStrainCell`), the DNS's too, and answer β
   over their last ``beta_window`` increments (:class:`~granular_ms.semiconcurrent.measure.WindowedCell`).
   Until a cell has answered (the first step) a brick has the fallback μ = ``first_step_mu``,
   β = 0: the first step of 0.001 axial strain is elastic, as the DNS's is.

How close the cells start to the DNS's consolidated state is measured and written: the DNS's
solid fraction inside a core away from its walls (:func:`core_solid_fraction`, the walls make
the layer next to them looser), its mean stress and coordination, against each cell's.

Files in ``OUT`` (rank 0 writes; SI, tension positive):

- ``dem/`` the DNS (a cache, as in the DEM multiscale demo); ``direct.csv`` its global curves;
- ``hierarchical/`` and ``semi_concurrent/``: ``run.toml``, ``curves.csv``, ``summary.json`` of
  each continuum (``granular-ms triaxial semi_concurrent/run.toml`` runs the live one again);
- ``comparison.csv``: q and ε_v of the three on the common ε_s axis;
- ``cells.csv``: per cell and accepted increment, the cell's own accumulated ε_s and ε_v, μ, β,
  p, q;
- ``fig_response.png`` (q and ε_v against ε_s), ``fig_cells.png`` (μ and β per cell against
  the cell's ε_s, with the DNS's octants dashed);
- ``summary.json``: the relative L2 differences of q and ε_v of both continua against the DNS,
  the initial states, the cells' costs and wall times.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granular_ms.providers.live_cells import LiveCellField
from granular_ms.semiconcurrent.engines import ENGINES, STRAIN_MEASURES
from granular_ms.workflows.compare import common_axis
from granular_ms.workflows.dem_multiscale import DirectSimulationSettings
from granular_ms.workflows.parallel import on_root
from granular_ms.workflows.tables import write_table

log = logging.getLogger(__name__)

HIERARCHICAL = "hierarchical"
SEMI = "semi_concurrent"
#: Distance from the walls (in median diameters) of the DNS's core whose solid fraction the
#: cells are compared with.
CORE_MARGIN = 2.0
CELL_COLUMNS = ("element", "increment", "x", "y", "z", "eps_s", "eps_v", "mu", "beta", "p", "q")


@dataclass(frozen=True)
class SemiConcurrentConfig(DirectSimulationSettings):
    """Settings of the semi-concurrent demo (SI units; stresses as magnitudes).

    The DNS fields are those of :class:`~granular_ms.workflows.dem_multiscale.DirectSimulationSettings`
    (``seed`` is the packing seed of the DNS and of the cells); ``engine``, ``cell_particles``,
    ``cell_inertial_number``, ``compaction_friction`` set the live cells; ``first_step_mu`` the bricks' friction before
    their cell has answered.
    """

    engine: str = "builtin"
    cell_particles: int = 225
    cell_inertial_number: float = 1e-3
    compaction_friction: float = 0.02
    strain_measure: str = "small"
    beta_window: int = 5
    first_step_mu: float = 1.5

    label = "semi-concurrent"

    def __post_init__(self):
        super().__post_init__()
        if not 1 <= int(self.beta_window) <= 50:
            raise ValueError(f"semi-concurrent: beta_window must lie in 1..50, found {self.beta_window}")
        if self.strain_measure not in STRAIN_MEASURES:
            raise ValueError(f"semi-concurrent: strain_measure must be one of {STRAIN_MEASURES}, "
                             f"found {self.strain_measure!r}")
        if self.engine not in ENGINES:
            raise ValueError(f"semi-concurrent: engine must be one of {ENGINES}, found {self.engine!r}")
        if int(self.cell_particles) < 20:
            raise ValueError(f"semi-concurrent: cell_particles must be >= 20, found {self.cell_particles}")
        if not 0 < self.first_step_mu < 3:
            raise ValueError(f"semi-concurrent: first_step_mu must lie in (0, 3), found {self.first_step_mu}")
        if not 0 < self.cell_inertial_number <= 1e-2:
            raise ValueError("semi-concurrent: cell_inertial_number must lie in (0, 0.01], found "
                             f"{self.cell_inertial_number}")

    def hierarchical(self):
        """The DEM multiscale demo's settings of the DNS and of its 8-brick variant: the direct
        simulation's settings are these."""
        from granular_ms.workflows.dem_multiscale import DemMultiscaleConfig

        shared = (f.name for f in dataclasses.fields(DirectSimulationSettings))
        return DemMultiscaleConfig(cells=(8,), **{name: getattr(self, name) for name in shared})

    @property
    def d50(self) -> float:
        """The DNS's median diameter, the cells' too (m)."""
        return float(self.hierarchical().dem_config().d50)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


# ---------------------------------------------------------------------------- the live cells
class TrackedCell:
    """A grain cell that keeps its own path: per accepted increment its accumulated ε_s and
    ε_v, μ, β, p, q (the farm drives it through the :class:`GrainCell` protocol)."""

    def __init__(self, cell, initial: dict):
        self.cell = cell
        self.cost = cell.cost
        self.initial = initial
        self.history: list[tuple] = []
        self._pending: list = []
        self._eps = (0.0, 0.0)

    def advance(self, increment, mean_stress):
        answer = self.cell.advance(increment, mean_stress)
        if answer.converged:
            self._pending.append(answer)
        return answer

    def accept(self):
        self.cell.accept()
        es = sum(a.info.get("increment_eps_s", a.eps_s) for a in self._pending)
        ev = sum(a.info.get("increment_eps_v", a.eps_v) for a in self._pending)
        last = self._pending[-1]
        self._eps = (self._eps[0] + es, self._eps[1] + ev)
        answered_es = sum(a.eps_s for a in self._pending)  # β as the farm takes it
        beta = sum(a.eps_v for a in self._pending) / answered_es if answered_es > 0 else float("nan")
        self.history.append((self._eps[0], self._eps[1], float(last.mu), float(beta),
                             float(last.info.get("p", np.nan)), float(last.info.get("q", np.nan))))
        self._pending = []

    def revert(self):
        self.cell.revert()
        self._pending = []


def _initial_state(cell, engine: str) -> dict:
    from granular_ms.semiconcurrent.measure import SmallStrainCell, WindowedCell

    while isinstance(cell, (SmallStrainCell, WindowedCell)):
        cell = cell.cell
    if engine == "builtin":
        c = cell.cell
        from granular_ms import tensors

        p, q = tensors.stress_invariants(c.stress())
        return {"solid_fraction": c.solid_fraction(), "coordination": c.coordination_number(),
                "p": float(p), "q": float(q), "particles": int(c.n),
                "lengths": [float(w) for w in c.widths()]}
    report = cell.state_report() if hasattr(cell, "state_report") else {}
    return {"solid_fraction": float(cell.solid_fraction()), "coordination": float(cell.coordination_number()),
            "p": float(cell.mean_stress()), **{k: v for k, v in report.items() if isinstance(v, (int, float))}}


class SemiConcurrentField(LiveCellField):
    """The live provider of the demo: logs each load step's cells (rank 0) and times them."""

    def __init__(self, *args, steps: int = 0, **kwargs):
        super().__init__(*args, **kwargs)
        self.steps = steps
        self.cell_seconds = 0.0  # this rank's time in the cells
        self.queries = 0

    def __call__(self, query):
        t = time.perf_counter()
        mu, beta = super().__call__(query)
        dt = time.perf_counter() - t
        self.cell_seconds += dt
        self.queries += 1
        if self.comm is None or self.comm.rank == 0:
            mine = list(self.farm.answers.values())
            text = (f"mean mu {np.mean([m for m, _ in mine]):.3f}, beta {np.mean([b for _, b in mine]):+.3f} "
                    f"over rank 0's {len(mine)} cell(s)" if mine else "no cell has answered yet")
            log.info("semi-concurrent step %d/%d: cells %.1f s; %s", query.stage, self.steps, dt, text)
        return mu, beta


def live_field(cfg: SemiConcurrentConfig, steps: int) -> SemiConcurrentField:
    """The demo's live field: a tracked cell per brick, fallback μ = ``first_step_mu``, β = 0."""
    from granular_ms.providers import registry
    from granular_ms.semiconcurrent.engines import cell_maker
    from granular_ms.semiconcurrent.hot import HotElements

    make = cell_maker(cfg.engine, particles=cfg.cell_particles, d50=cfg.d50, seed=cfg.seed,
                      inertial_number=cfg.cell_inertial_number,
                      compaction_friction=cfg.compaction_friction, strain_measure=cfg.strain_measure,
                      beta_window=cfg.beta_window)

    def make_cell(element_id: int, mean_stress: float):
        t = time.perf_counter()
        cell = make(element_id, mean_stress)
        state = {**_initial_state(cell, cfg.engine), "seconds": time.perf_counter() - t}
        log.info("cell of element %d: %d spheres at p %.4g Pa, solid fraction %.4f, coordination "
                 "%.2f (%.1f s)", element_id, cfg.cell_particles, state["p"], state["solid_fraction"],
                 state["coordination"], state["seconds"])
        return TrackedCell(cell, state)

    fallback = registry.from_config(_fallback(cfg))
    return SemiConcurrentField(make_cell, fallback, HotElements("all"), steps=steps)


def _fallback(cfg: SemiConcurrentConfig) -> dict:
    return {"name": "constant", "mu": float(cfg.first_step_mu), "beta": 0.0}


def run_config(up, cfg: SemiConcurrentConfig) -> dict:
    """The semi-concurrent continuum's run configuration: the hierarchical one's mesh,
    material, loading and solver, with the ``live`` provider (a cell in every brick)."""
    from granular_ms.workflows import dem_multiscale

    data = dem_multiscale.run_config(up, 8, cfg.hierarchical(), Path("dem"))
    data["provider"] = {"name": "live", "engine": cfg.engine, "hot": "all",
                        "particles": int(cfg.cell_particles), "d50": cfg.d50, "seed": int(cfg.seed),
                        "compaction_friction": float(cfg.compaction_friction),
                        "inertial_number": float(cfg.cell_inertial_number),
                        "strain_measure": cfg.strain_measure, "beta_window": int(cfg.beta_window),
                        "fallback": _fallback(cfg)}
    return data


_TOML_HEADER = """The semi-concurrent continuum of `demo semi-concurrent`: the 8-brick triaxial with a live
grain cell in every brick. granular-ms triaxial on this file (with --out DIR) runs it again."""


def solve_semi(up, cfg: SemiConcurrentConfig, comm, out_dir: Path):
    """The 8-brick continuum with live cells (all ranks); returns (ContinuumRun, field)."""
    from granular_ms import config, tomlfile
    from granular_ms.atomic import atomic_write
    from granular_ms.multiscale import run_continuum

    data = run_config(up, cfg)
    text = tomlfile.dumps(data, _TOML_HEADER)

    def write():
        out_dir.mkdir(parents=True, exist_ok=True)
        atomic_write(out_dir / "run.toml", lambda fh: fh.write(text), text=True)
    on_root(comm, write, f"writing {out_dir / 'run.toml'}")
    run_cfg = config.from_dict(data, source=str(out_dir / "run.toml"))
    field = live_field(cfg, int(data["loading"]["steps"]))
    return run_continuum(run_cfg, comm, out_dir, field=field), field


# ---------------------------------------------------------------------------- the DNS's state
def core_solid_fraction(snapshot_path, margin: float, samples: int = 48) -> dict:
    """Solid fraction and coordination of the DNS's packing in the core ``margin`` (m) away
    from the walls: the share of a regular grid of ``samples³`` points inside a sphere, and
    the mean number of grain contacts of the spheres centred in the core."""
    from scipy.spatial import cKDTree

    with np.load(snapshot_path, allow_pickle=False) as z:
        x, r, box = z["positions"], z["radii"], z["box"]
        ids, wall = z["contact_ids"], z["contact_is_wall"]
    lo, hi = box[0::2] + margin, box[1::2] - margin
    axes = [lo[a] + (np.arange(samples) + 0.5) * (hi[a] - lo[a]) / samples for a in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    d, i = cKDTree(x).query(grid, k=8)
    inside = np.any(d < r[i], axis=1)
    core = np.all((x >= lo) & (x <= hi), axis=1)
    grains = ids[~wall]
    count = np.bincount(grains.reshape(-1), minlength=len(r))
    whole = box[1::2] - box[0::2]
    return {"margin": float(margin), "solid_fraction": float(inside.mean()),
            "coordination": float(count[core].mean()), "core_spheres": int(core.sum()),
            "box_solid_fraction": float(np.sum(4.0 / 3.0 * np.pi * r**3) / np.prod(whole))}


def dns_state(dem_dir: Path, dem_summary: dict, d50: float) -> dict:
    """The DNS's consolidated state: its run.json record and its core (:func:`core_solid_fraction`)."""
    import json

    info = json.loads((dem_dir / "run.json").read_text()).get("consolidated") or {}
    core = core_solid_fraction(dem_dir / "snapshot_0000.npz", CORE_MARGIN * d50)
    return {"p": info.get("p"), "q": info.get("q"), "solid_fraction_box": info.get("solid_fraction"),
            "coordination_with_walls": info.get("coordination"), "core": core}


def _cells_state(field: SemiConcurrentField, comm) -> tuple[dict, dict]:
    """(initial states, histories) of every cell, by element id, on every rank."""
    mine = {i: c.initial for i, c in field.farm.cells.items()}
    hist = {i: c.history for i, c in field.farm.cells.items()}
    centres = {}
    if field._grouped is not None:
        el = field._grouped[1]
        centres = {int(i): [float(v) for v in c] for i, c in zip(el.ids, el.centres)}
    if comm is not None and comm.size > 1:
        mine = {k: v for d in comm.allgather(mine) for k, v in d.items()}
        hist = {k: v for d in comm.allgather(hist) for k, v in d.items()}
        centres = {k: v for d in comm.allgather(centres) for k, v in d.items()}
    for i in mine:
        mine[i] = {**mine[i], "centre": centres.get(i)}
    return dict(sorted(mine.items())), dict(sorted(hist.items()))


#: ε_s up to which the curves are compared a second time: where the DNS's ε_v still grows as a
#: homogeneous cell's does (beyond, the DNS goes on dilating while the cells reach critical state).
EARLY_EPS_S = 0.10


def _relative(records, direct) -> dict:
    from granular_ms.workflows.compare import relative_l2
    from granular_ms.workflows.dem_multiscale import compare

    es = np.array([r.eps_s for r in records])
    early = {f"relative_l2_{name}": relative_l2(direct["eps_s"], direct[name], es,
                                                np.array([getattr(r, name) for r in records]),
                                                x_hi=EARLY_EPS_S).relative_l2
             for name in ("q", "eps_v")}
    return {**compare(direct, records), "up_to_eps_s": {"eps_s": EARLY_EPS_S, **early}}


def _curve_table(direct: dict, runs: dict) -> dict:
    xs = {name: np.array([r.eps_s for r in recs]) for name, recs in runs.items()}
    grid = common_axis(direct["eps_s"], np.concatenate(list(xs.values())))
    for x in xs.values():
        grid = grid[grid <= x.max() + 1e-15]
    table = {"eps_s": grid, "q_direct": np.interp(grid, direct["eps_s"], direct["q"]),
             "eps_v_direct": np.interp(grid, direct["eps_s"], direct["eps_v"])}
    for name, recs in runs.items():
        es = xs[name]
        order = np.argsort(es, kind="stable")
        table[f"q_{name}"] = np.interp(grid, es[order], np.array([r.q for r in recs])[order])
        table[f"eps_v_{name}"] = np.interp(grid, es[order], np.array([r.eps_v for r in recs])[order])
    return table


def _cell_table(states: dict, hist: dict) -> dict:
    rows = []
    for i, h in hist.items():
        c = states[i].get("centre") or [np.nan] * 3
        for k, row in enumerate(h, start=1):
            rows.append((i, k, *c, *row))
    arr = np.array(rows, float).reshape(-1, len(CELL_COLUMNS))
    return {name: arr[:, k] for k, name in enumerate(CELL_COLUMNS)}


def plot_cells(hist: dict, octants: dict, path: Path, title: str) -> Path:
    """μ and β per live cell against the cell's own ε_s; the DNS's octants (μ, β against their
    γ) dashed."""
    from granular_ms.atomic import atomic_write
    from granular_ms.plots import new_figure

    fig = new_figure(10.0, 4.2)
    ax_mu, ax_b = fig.subplots(1, 2, sharex=True)
    colours = [f"C{k}" for k in range(10)]
    for k, (i, h) in enumerate(hist.items()):
        if not h:
            continue
        a = np.array(h, float)
        ax_mu.plot(100 * a[:, 0], a[:, 2], color=colours[k % 10], lw=1.2, label=f"cell {i}")
        ax_b.plot(100 * a[:, 0], a[:, 3], color=colours[k % 10], lw=1.0)
    for k, (name, h) in enumerate(octants.items()):
        if name == "global":
            continue
        kw = dict(color="0.45", lw=0.7, ls="--", label="DNS octants" if k == 1 else None)
        ax_mu.plot(100 * h.gamma, h.mu, **kw)
        kw.pop("label")
        ax_b.plot(100 * h.gamma, h.beta, **kw)
    ax_mu.set_ylabel(r"friction $\mu = -q/p$")
    ax_b.set_ylabel(r"dilatancy $\beta = \Delta\varepsilon_v / \Delta\varepsilon_s$")
    ax_b.axhline(0.0, color="0.6", lw=0.6)
    ax_b.set_ylim(-1.0, 1.5)
    for ax in (ax_mu, ax_b):
        ax.set_xlabel(r"the cell's accumulated $\varepsilon_s$ (%)")
        ax.grid(True, lw=0.3, alpha=0.5)
    ax_mu.legend(fontsize="x-small", loc="lower right", ncol=2)
    fig.suptitle(title)
    return atomic_write(Path(path), lambda fh: fig.savefig(fh, format="png", dpi=110))


# ---------------------------------------------------------------------------- the whole job
def run(out: str | Path, cfg: SemiConcurrentConfig = SemiConcurrentConfig(), comm=None,
        final: str | Path | None = None) -> dict:
    """The whole demo into ``out`` (module docstring); returns ``summary.json``'s content.
    Collective over ``comm`` (default ``MPI.COMM_WORLD``)."""
    from mpi4py import MPI

    from granular_ms import plots
    from granular_ms.continuum import output
    from granular_ms.dem.runcache import ensure_run
    from granular_ms.workflows import dem_multiscale

    comm = MPI.COMM_WORLD if comm is None else comm

    def say(*args):  # the run's lines once, from rank 0
        if comm.rank == 0:
            log.info(*args)
    out = Path(out)
    final = Path(os.path.abspath(out if final is None else final))
    hcfg = cfg.hierarchical()
    t0 = time.perf_counter()
    on_root(comm, lambda: out.mkdir(parents=True, exist_ok=True), f"creating {out}")
    say("semi-concurrent demo: the DNS (%d spheres, seed %d) into %s", cfg.particles, cfg.seed, out / "dem")
    dem = ensure_run(out / "dem", hcfg.dem_config(), comm=comm, overwrite=True, option="the DEM run")
    t_dem = time.perf_counter() - t0
    up = on_root(comm, lambda: dem_multiscale.upscale(out / "dem", hcfg), "the PIV extraction")
    direct = dem_multiscale.direct_curves(up.global_history, up.axial_strain)
    state = on_root(comm, lambda: dns_state(out / "dem", dem, cfg.d50), "the DNS's consolidated state")
    say("DNS consolidated: p %.5g Pa, core solid fraction %.4f (box %.4f), core coordination %.2f",
             state["p"], state["core"]["solid_fraction"], state["core"]["box_solid_fraction"],
             state["core"]["coordination"])

    t = time.perf_counter()
    say("hierarchical 8-brick continuum (the DNS's octant PIVs)")
    hier = dem_multiscale.solve_continuum(up, 8, hcfg, comm, out / HIERARCHICAL, final / "dem")
    t_hier = time.perf_counter() - t
    t = time.perf_counter()
    say("semi-concurrent 8-brick continuum: a live %s cell of %d spheres per brick",
             cfg.engine, cfg.cell_particles)
    semi, field = solve_semi(up, cfg, comm, out / SEMI)
    t_semi = time.perf_counter() - t
    states, hist = _cells_state(field, comm)
    cell_seconds = comm.allgather(field.cell_seconds)

    variants = {}
    for name, done in ((HIERARCHICAL, hier), (SEMI, semi)):
        s = done.summary
        variants[name] = {**_relative(done.records, direct), "wall_time_s": s["wall_time_s"],
                          "steps": s["steps"], "newton_iterations": s["newton_iterations"],
                          "step_cuts": s["step_cuts"]}
        say("%s: relative L2 difference q %.4f, eps_v %.4f against the DNS", name,
                 variants[name]["relative_l2_q"], variants[name]["relative_l2_eps_v"])
    sf = np.array([c["solid_fraction"] for c in states.values()])
    pc = np.array([c["p"] for c in states.values()])
    zc = np.array([c["coordination"] for c in states.values()])
    initial = {"dns": state, "cells": states,
               "cells_solid_fraction": [float(sf.min()), float(sf.mean()), float(sf.max())],
               "cells_p": [float(pc.min()), float(pc.mean()), float(pc.max())],
               "cells_coordination": [float(zc.min()), float(zc.mean()), float(zc.max())],
               "solid_fraction_difference": float(sf.mean() / state["core"]["solid_fraction"] - 1.0),
               "p_difference": float(pc.mean() / state["p"] - 1.0)}
    figures = {}
    if comm.rank == 0:
        write_table(out / "direct.csv", direct)
        write_table(out / "comparison.csv", _curve_table(direct, {HIERARCHICAL: hier.records, SEMI: semi.records}))
        write_table(out / "cells.csv", _cell_table(states, hist))
        curves = [("direct simulation (DEM)", direct["eps_s"], direct["q"], direct["eps_v"])]
        for name, done, label in ((HIERARCHICAL, hier, "hierarchical, 8 octant PIVs"),
                                  (SEMI, semi, f"semi-concurrent, 8 live cells of {cfg.cell_particles}")):
            v = variants[name]
            curves.append((f"{label} (L2 q {100 * v['relative_l2_q']:.1f} %, "
                           f"eps_v {100 * v['relative_l2_eps_v']:.1f} %)",
                           [r.eps_s for r in done.records], [r.q for r in done.records],
                           [r.eps_v for r in done.records]))
        title = f"DEM triaxial, {cfg.particles} spheres, {cfg.confining / 1e3:g} kPa, seed {cfg.seed}"
        plots.plot_response(curves, out / "fig_response.png", title=title)
        plot_cells(hist, up.histories[8], out / "fig_cells.png",
                   f"Live cells ({cfg.engine}, {cfg.cell_particles} spheres each) and the DNS's octants")
        figures = {"response": "fig_response.png", "cells": "fig_cells.png"}
    summary = {
        "demo": "semi-concurrent",
        "config": cfg.to_dict(),
        "ranks": comm.size,
        "dem": {k: dem.get(k) for k in ("n_particles", "steps", "wall_time_s", "peak_q", "cached")},
        "elastic": {"bulk_modulus": up.elastic.bulk, "shear_modulus": up.elastic.shear,
                    "poisson": up.elastic.poisson, "method": up.elastic.method},
        "peak_q_direct": float(np.nanmax(direct["q"])),
        "variants": variants,
        "initial_state": initial,
        "cells": {"count": len(states), "reports": [r for d in comm.allgather(field.farm.reports) for r in d],
                  "seconds_per_rank": cell_seconds,
                  "increments": {str(i): len(h) for i, h in hist.items()}},
        "figures": figures,
        "wall_time_s": {"dem": t_dem, "hierarchical": t_hier, "semi_concurrent": t_semi,
                        "total": time.perf_counter() - t0},
    }
    output.write_json(out / "summary.json", summary, comm)
    return summary


__all__ = ["CELL_COLUMNS", "HIERARCHICAL", "SEMI", "SemiConcurrentConfig", "SemiConcurrentField",
           "TrackedCell", "core_solid_fraction", "dns_state", "live_field", "plot_cells", "run",
           "run_config", "solve_semi"]
