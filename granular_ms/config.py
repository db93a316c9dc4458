"""Run configuration: a TOML file with the tables ``[mesh]``, ``[material]``, ``[loading]``,
``[solver]``, ``[provider]`` and ``[output]``.

Example (units SI; stresses given as positive magnitudes here)::

    [mesh]
    kind = "cylinder"        # cylinder | box | grid
    diameter = 0.011         # m
    height = 0.022           # m
    cell = "hexahedron"      # hexahedron | tetrahedron
    size = 0.0015            # characteristic element size, m
    [material]
    shear_modulus = 2.6e6    # Pa
    poisson = 0.3
    [loading]
    confining = 100e3        # Pa, magnitude of the confining pressure
    axial_strain = 0.05      # magnitude of the final axial strain
    steps = 50
    [provider]
    name = "constant"
    mu = 1.2
    beta = 0.2
    [output]
    dir = "out"

Every key has a type, a unit and a range (:mod:`granular_ms.config_keys`, documented in
``docs/configuration.md``). Unknown tables or keys are errors that name them (a typo must not
silently fall back to a default), and every error is one :class:`ConfigError` line
``"FILE: [table] key = value: reason"``. :func:`check_size` refuses a problem too large for
the machine's memory before anything is built.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from granular_ms import config_keys as keys
from granular_ms.errors import InputError
from granular_ms.settings import Loading, Material, SolverOptions
from granular_ms.validation import check_table, first_non_finite, toml_repr, where

TABLES = ("mesh", "material", "loading", "solver", "provider", "output")
OUTPUT_KEYS = tuple(k.name for k in keys.OUTPUT)


class ConfigError(InputError):
    """A run configuration that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class RunConfig:
    mesh: dict[str, Any]
    material: Any
    loading: Any
    solver: Any
    provider: dict[str, Any]
    output_dir: Path
    write_xdmf: bool = True
    source: str = "<dict>"
    checkpoint: bool = False


def _mesh(table: Any, source: str) -> dict:
    if not isinstance(table, dict) or "kind" not in table:
        check_table(table, [keys.MESH_KIND], source, "mesh", ConfigError)  # names what is missing
    kind = check_table({"kind": table["kind"]}, [keys.MESH_KIND], source, "mesh", ConfigError)["kind"]
    mesh = check_table(table, keys.MESH[kind], source, "mesh", ConfigError)
    if kind == "cylinder":
        smallest = min(mesh["diameter"], mesh["height"])
        if not mesh["size"] < smallest:
            raise ConfigError(f"{where(source, 'mesh', 'size', table['size'])}: must be < {smallest:g} (m), "
                              "the smaller of the specimen's diameter and height")
    return mesh


def _provider(table: Any, source: str, section: str = "provider") -> dict:
    if not isinstance(table, dict) or "name" not in table:
        check_table(table, [keys.PROVIDER_NAME], source, section, ConfigError)
    name = table["name"]
    spec = keys.PROVIDERS.get(name) if isinstance(name, str) else None
    if spec is None:  # a plug-in: its factory checks its keys; numbers must still be finite
        check_table({"name": name}, [keys.PROVIDER_NAME], source, section, ConfigError)
        bad = first_non_finite(table)
        if bad:
            raise ConfigError(f"{where(source, section, bad)}: must be a finite number")
        return dict(table)
    provider = check_table(table, spec, source, section, ConfigError)
    if name == "table":
        inline = [k for k in ("gamma", "mu", "beta") if k in provider]
        if "file" in provider and inline:
            raise ConfigError(f"{where(source, section, 'file')}: give either 'file' or the "
                              "'gamma', 'mu', 'beta' lists, not both")
        if "file" not in provider:
            if len(inline) < 3:
                missing = next(k for k in ("gamma", "mu", "beta") if k not in provider)
                raise ConfigError(f"{where(source, section, missing)}: missing (the table "
                                  "provider needs 'file' or all of 'gamma', 'mu', 'beta')")
            lengths = {k: len(provider[k]) for k in inline}
            if len(set(lengths.values())) > 1:
                raise ConfigError(f"{where(source, section)}: gamma, mu and beta must have the "
                                  f"same length, found {lengths}")
    if name == "dem" and "triaxial" in provider:
        check_table(provider["triaxial"], keys.DEM_TRIAXIAL, source, f"{section}.triaxial", ConfigError)
    if name == "live":
        _live_provider(provider, source, section)
    return dict(table)  # as written: the factories keep their own defaults


def _live_provider(provider: dict, source: str, section: str) -> None:
    fallback = provider["fallback"]
    if isinstance(fallback, dict) and fallback.get("name") == "live":
        raise ConfigError(f"{where(source, f'{section}.fallback', 'name')}: the fallback cannot be live itself")
    _provider(fallback, source, f"{section}.fallback")
    hot = provider.get("hot", "all")
    needs = {"region": ("region_min", "region_max"), "gamma": ("threshold",)}.get(hot, ())
    for key in needs:
        if key not in provider:
            raise ConfigError(f"{where(source, section, key)}: missing (hot = {hot!r} needs it)")
    if hot == "region" and any(lo > hi for lo, hi in zip(provider["region_min"], provider["region_max"])):
        raise ConfigError(f"{where(source, section, 'region_max')}: below region_min")
    if provider.get("pair_damping", "reference") != "reference" and provider.get("engine", "builtin") != "lammps":
        raise ConfigError(f"{where(source, section, 'pair_damping')}: needs engine = \"lammps\" (the "
                          "built-in cell damps every pair at the contact law's fraction of critical)")
    if provider.get("ranks_per_cell", 1) > 1 and provider.get("engine", "builtin") != "lammps":
        raise ConfigError(f"{where(source, section, 'ranks_per_cell')}: = {provider['ranks_per_cell']} needs "
                          "engine = \"lammps\" (a built-in cell runs on one rank)")


def well_posed(shear: float, bulk: float, mu, beta) -> bool:
    """3G + Kμβ > 0 for every pair: the denominator of the cone return map (Δλ = F/(3G + Kμβ))."""
    import numpy as np

    return bool(np.all(3.0 * shear + bulk * np.asarray(mu, float) * np.asarray(beta, float) > 0))


def _check_well_posed(material, provider: dict, source: str) -> None:
    name = provider.get("name")
    if name not in ("constant", "table") or "mu" not in provider:
        return
    G, K = material.shear_modulus, material.bulk_modulus
    mu, beta = provider["mu"], provider["beta"]
    if not well_posed(G, K, mu, beta):
        raise ConfigError(f"{where(source, 'provider', 'beta', beta)}: the return map needs "
                          f"3G + K mu beta > 0, i.e. beta > {-3.0 * G / (K * max(_as_max(mu), 1e-300)):.4g} "
                          f"with G = {G:g} Pa, K = {K:g} Pa and mu = {toml_repr(mu)}")


def _as_max(values) -> float:
    return max(values) if isinstance(values, (list, tuple)) else float(values)


def _dataclass(cls, table: dict, source: str):
    """``cls(**table)``, a cross-key error of the dataclass naming ``source``."""
    try:
        return cls(**table)
    except InputError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def from_dict(data: dict[str, Any], source: str = "<dict>") -> RunConfig:
    """Validate a parsed configuration; every error names ``source``, the table and the key."""
    unknown = sorted(t for t in data if t not in TABLES)
    if unknown:
        raise ConfigError(f"{source}: unknown table(s) {unknown}; allowed: {', '.join(TABLES)}")
    for required in ("mesh", "material", "loading", "provider"):
        if required not in data:
            raise ConfigError(f"{source}: missing table [{required}]")
    mesh = _mesh(data["mesh"], source)
    material = check_table(data["material"], keys.MATERIAL, source, "material", ConfigError)
    loading = check_table(data["loading"], keys.LOADING, source, "loading", ConfigError)
    solver = check_table(data.get("solver", {}), keys.SOLVER, source, "solver", ConfigError)
    output = check_table(data.get("output", {}), keys.OUTPUT, source, "output", ConfigError)
    provider = _provider(data["provider"], source)
    material_obj = _dataclass(Material, material, source)
    _check_well_posed(material_obj, provider, source)
    return RunConfig(
        mesh=mesh,
        material=material_obj,
        loading=_dataclass(Loading, loading, source),
        solver=_dataclass(SolverOptions, solver, source),
        provider=provider,
        output_dir=Path(output["dir"]),
        write_xdmf=output["xdmf"],
        source=source,
        checkpoint=output["checkpoint"],
    )


def load(path: str | Path) -> RunConfig:
    """Read and validate a TOML run configuration."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such configuration file") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a directory, not a configuration file") from None
    except PermissionError:
        raise ConfigError(f"{path}: permission denied") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    return from_dict(data, source=str(path))


def check_size(config: RunConfig, ranks: int = 1, available_mb: float | None = None) -> None:
    """Refuse a run whose estimated memory exceeds the available memory, before anything is
    built (:mod:`granular_ms.estimate`; ``available_mb`` defaults to MemAvailable)."""
    from granular_ms import estimate

    size = estimate.continuum_size(config.mesh, config.solver.displacement_degree)
    need = estimate.continuum_resources(size, config.loading.steps, config.solver.linear, ranks)
    key = "size" if config.mesh["kind"] == "cylinder" else ("cells" if config.mesh["kind"] == "box" else "x")
    estimate.check_resources(need, where(config.source, "mesh", key, config.mesh.get(key)), available_mb)


__all__ = ["ConfigError", "RunConfig", "check_size", "from_dict", "load", "well_posed"]
