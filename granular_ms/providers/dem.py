"""The ``dem`` provider: PIVs per unit cell of the built-in DEM's triaxial test.

Configuration (the ``[provider]`` table)::

    [provider]
    name = "dem"
    run = "results/dem"        # directory of a DEM run (snapshot_NNNN.npz, run.json)
    cells = "octants"          # or "grid:NX,NY,NZ" / "labels:FILE"
    mapping = "cell"           # cell | nearest | sets (see providers.cells_field)
    drive = "local"            # local | global γ
    # optional: by = "cell_centre" | "point", reference_stage, increments, mu_cv, smooth,
    # smooth_mu, elastic_range = "raw" | "hold", elastic_fraction,
    # sets = {0 = [[x, y, z], ...], ...}
    [provider.triaxial]        # optional: run the DEM into `run` when it holds no finished run
    n_particles = 200
    axial_strain = 0.03

With a ``[provider.triaxial]`` table (fields of :class:`granular_ms.dem.triaxial.TriaxialConfig`)
``run`` is made to hold the run of those settings (:func:`granular_ms.dem.runcache.ensure_run`:
a finished run is reused, an interrupted one continued, none is run, on rank 0 under MPI while
the others wait), then the snapshots are read. A run of other settings there is an error
rather than silently reused or replaced.

The snapshots go through the upscaling pipeline (:func:`granular_ms.micro.upscale.cell_histories`,
the keys ``cells``, ``reference_stage``, ``increments``, ``mu_cv``, ``smooth``, ``smooth_mu``,
``elastic_range`` and ``elastic_fraction``), the same as ``granular-ms pivs`` and the DEM
multiscale demo.

Cells of the sample map to the FE mesh by position: with ``mapping = "cell"`` octant ``k`` of
the DEM sample ↔ the elements whose centres lie in octant ``k`` of the FE box.

The continuum's elastic constants K, G come from the same run: :func:`dem_elastic_constants`
reads the small-strain probes of the consolidated packing that the DEM recorded in
``run.json`` (``elastic_probe``, see :mod:`granular_ms.dem.probe` and
``docs/dem-elastic-constants.md``).
"""

from __future__ import annotations

from pathlib import Path

from granular_ms.errors import InputError
from granular_ms.providers.cells_field import CellPIVField, field_from_snapshots


def dem_field(run: str, triaxial: dict | None = None, cells: str = "octants",
              mapping: str = "cell", drive: str = "local", **options) -> CellPIVField:
    """Factory of the ``dem`` provider (see the module docstring)."""
    from granular_ms.micro.snapshot import load_snapshots

    path = Path(run)
    if triaxial is not None:
        from granular_ms.dem.runcache import ensure_run
        from granular_ms.dem.triaxial import TriaxialConfig
        from granular_ms.workflows.parallel import world

        ensure_run(path, TriaxialConfig.from_dict(dict(triaxial)), comm=world(),
                   option="[provider] run", hint="remove it or change 'run'")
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
    from granular_ms.jsonfile import read_json
    from granular_ms.pivs import ElasticConstants

    info = Path(run) / "run.json"
    probe = read_json(info).get("elastic_probe")  # a missing or edited run.json is named
    if not probe:
        raise InputError(f"DEM run {info}: no elastic_probe (run the DEM with probe_strain > 0, "
                         "or take K, G from the fit of the linear part)")
    return ElasticConstants(bulk=float(probe["bulk_modulus"]), shear=float(probe["shear_modulus"]),
                            method=f"probe, amplitude {probe['amplitude']:g}")


__all__ = ["dem_elastic_constants", "dem_field"]
