"""The ``dem`` provider: PIVs per unit cell of the built-in DEM's triaxial test.

Configuration (the ``[provider]`` table)::

    [provider]
    name = "dem"
    run = "results/dem"        # directory of a DEM run (snapshot_NNNN.npz, run.json)
    cells = "octants"          # or "grid:NX,NY,NZ" / "labels:FILE"
    mapping = "cell"           # cell | nearest | sets (see providers.cells_field)
    drive = "local"            # local | global γ
    # optional: by = "cell_centre" | "point", reference_stage, increments, mu_cv, smooth,
    # smooth_mu, sets = {0 = [[x, y, z], ...], ...}
    [provider.triaxial]        # optional: run the DEM into `run` when it holds no finished run
    n_particles = 200
    axial_strain = 0.03

With a ``[provider.triaxial]`` table (fields of :class:`granular_ms.dem.triaxial.TriaxialConfig`)
and no finished run in ``run``, the DEM is run there first (on rank 0 under MPI; the others
wait), then the snapshots are read. A finished run with a different configuration is an error
rather than silently reused.

Cells of the sample map to the FE mesh by position: with ``mapping = "cell"`` octant ``k`` of
the DEM sample ↔ the elements whose centres lie in octant ``k`` of the FE box.

The continuum's elastic constants K, G come from the same run: :func:`dem_elastic_constants`
reads the small-strain probes of the consolidated packing that the DEM recorded in
``run.json`` (``elastic_probe``, see :mod:`granular_ms.dem.probe` and
``docs/dem-elastic-constants.md``).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

from granular_ms.errors import InputError
from granular_ms.providers.cells_field import CellPIVField, field_from_snapshots

log = logging.getLogger(__name__)


def _finished(run: Path) -> dict | None:
    info = run / "run.json"
    if not info.exists():
        return None
    data = json.loads(info.read_text())
    return data if data.get("completed") else None


def _run_dem(run: Path, triaxial: dict) -> None:
    from granular_ms.dem.triaxial import TriaxialConfig, TriaxialRun

    cfg = TriaxialConfig.from_dict(dict(triaxial))
    done = _finished(run)
    if done is not None:
        wanted = cfg.to_dict()
        differ = sorted(k for k, v in wanted.items() if done["config"].get(k) != v)
        if differ:
            raise ValueError(f"provider 'dem': {run} holds a finished run with other settings "
                             f"({', '.join(differ)}); remove it or change 'run'")
        return
    run.mkdir(parents=True, exist_ok=True)
    for old in run.glob("snapshot_*.npz"):
        old.unlink()
    log.info("provider 'dem': running the built-in DEM triaxial (%d particles) into %s",
             cfg.n_particles, run)
    TriaxialRun(cfg, run).run()


def _on_rank_zero(fn) -> None:
    try:
        from mpi4py import MPI
    except ImportError:  # pragma: no cover - mpi4py is a dependency of the continuum
        fn()
        return
    comm = MPI.COMM_WORLD
    error = None
    if comm.rank == 0:
        try:
            fn()
        except Exception as exc:  # re-raised on every rank
            error = f"{type(exc).__name__}: {exc}"
    error = comm.bcast(error, root=0)
    if error is not None:
        raise RuntimeError(f"provider 'dem': the DEM run failed on rank 0: {error}")


def dem_field(run: str, triaxial: dict | None = None, cells: str = "octants",
              mapping: str = "cell", drive: str = "local", **options) -> CellPIVField:
    """Factory of the ``dem`` provider (see the module docstring)."""
    from granular_ms.micro.snapshot import load_snapshots

    path = Path(run)
    if triaxial is not None:
        _on_rank_zero(lambda: _run_dem(path, triaxial))
    elif not path.exists():
        raise ValueError(f"provider 'dem': run directory {path} does not exist (give a finished "
                         "run, or a [provider.triaxial] table to run the DEM)")
    snaps = load_snapshots(path)
    return field_from_snapshots(snaps, cells=cells, mapping=mapping, drive=drive,
                                source=f"dem {path}", **options)


def dem_elastic_constants(run: str | Path):
    """K and G (Pa) of the DEM run in directory ``run``, from its elastic probe in ``run.json``.

    Returns a :class:`granular_ms.pivs.ElasticConstants` (``method`` names the probe
    amplitude). A run without a probe (made with ``probe_strain = 0`` or by an older version)
    is an :class:`~granular_ms.errors.InputError` that says so.
    """
    from granular_ms.pivs import ElasticConstants

    info = Path(run) / "run.json"
    try:
        probe = json.loads(info.read_text()).get("elastic_probe")
    except OSError as exc:
        raise InputError(f"DEM run {info}: {exc.strerror}") from None
    except json.JSONDecodeError:
        raise InputError(f"DEM run {info}: not valid JSON") from None
    if not probe:
        raise InputError(f"DEM run {info}: no elastic_probe (run the DEM with probe_strain > 0, "
                         "or take K, G from the fit of the linear part)")
    return ElasticConstants(bulk=float(probe["bulk_modulus"]), shear=float(probe["shear_modulus"]),
                            method=f"probe, amplitude {probe['amplitude']:g}")


__all__ = ["dem_elastic_constants", "dem_field"]
