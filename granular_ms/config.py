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

Unknown tables or keys are errors that name them (a typo must not silently fall back to a default).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from granular_ms.continuum.triaxial import Loading, Material, SolverOptions
from granular_ms.errors import InputError

TABLES = ("mesh", "material", "loading", "solver", "provider", "output")
OUTPUT_KEYS = ("dir", "xdmf")


class ConfigError(InputError):
    """A run configuration that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class RunConfig:
    mesh: dict[str, Any]
    material: Material
    loading: Loading
    solver: SolverOptions
    provider: dict[str, Any]
    output_dir: Path
    write_xdmf: bool = True
    source: str = "<dict>"


def _build(cls, table: dict, section: str, source: str):
    allowed = {f.name for f in fields(cls)}
    unknown = set(table) - allowed
    if unknown:
        raise ConfigError(f"{source}: unknown key(s) {sorted(unknown)} in [{section}]; allowed: {sorted(allowed)}")
    try:
        return cls(**table)
    except TypeError as exc:
        raise ConfigError(f"{source}: [{section}] {exc}") from None
    except ValueError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def from_dict(data: dict[str, Any], source: str = "<dict>") -> RunConfig:
    """Validate a parsed configuration."""
    unknown = set(data) - set(TABLES)
    if unknown:
        raise ConfigError(f"{source}: unknown table(s) {sorted(unknown)}; allowed: {list(TABLES)}")
    for required in ("mesh", "material", "loading", "provider"):
        if required not in data:
            raise ConfigError(f"{source}: missing table [{required}]")
    output = dict(data.get("output", {}))
    bad = set(output) - set(OUTPUT_KEYS)
    if bad:
        raise ConfigError(f"{source}: unknown key(s) {sorted(bad)} in [output]; allowed: {list(OUTPUT_KEYS)}")
    if "name" not in data["provider"]:
        raise ConfigError(f"{source}: [provider] needs a 'name'")
    return RunConfig(
        mesh=dict(data["mesh"]),
        material=_build(Material, data["material"], "material", source),
        loading=_build(Loading, data["loading"], "loading", source),
        solver=_build(SolverOptions, data.get("solver", {}), "solver", source),
        provider=dict(data["provider"]),
        output_dir=Path(output.get("dir", "out")),
        write_xdmf=bool(output.get("xdmf", True)),
        source=source,
    )


def load(path: str | Path) -> RunConfig:
    """Read and validate a TOML run configuration."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such configuration file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    return from_dict(data, source=str(path))
