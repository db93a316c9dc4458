"""Named provider factories: built-in ones, plus third-party ones from entry points.

A factory takes the ``[provider]`` table of a run configuration (without ``name``) as keyword
arguments and returns a :class:`~granular_ms.providers.base.PIVField`. Third-party packages
register factories under the entry-point group ``granular_ms.providers``.
"""

from __future__ import annotations

import logging
from importlib.metadata import entry_points
from typing import Any, Callable

from granular_ms.errors import GranularMSError
from granular_ms.providers.base import PIVField, renamed

logger = logging.getLogger(__name__)

ENTRY_POINT_GROUP = "granular_ms.providers"

Factory = Callable[..., PIVField]
_FACTORIES: dict[str, Factory] = {}


def register(name: str, factory: Factory) -> None:
    """Register ``factory`` under ``name`` (an existing name is replaced, with a warning)."""
    if name in _FACTORIES and _FACTORIES[name] is not factory:
        logger.warning("provider %r re-registered by %r", name, factory)
    _FACTORIES[name] = factory


def _constant(mu: float, beta: float, drive: str = "global") -> PIVField:
    from granular_ms.providers.constant import ConstantField

    return ConstantField(float(mu), float(beta), drive)


def _table(gamma=None, mu=None, beta=None, file: str | None = None, drive: str = "local") -> PIVField:
    from granular_ms.providers.table import TableField

    if file is not None:
        if gamma is not None or mu is not None or beta is not None:
            raise ValueError("provider 'table': give either 'file' or the 'gamma', 'mu', 'beta' lists, not both")
        return TableField.from_csv(file, drive=drive)
    if gamma is None or mu is None or beta is None:
        raise ValueError("provider 'table': needs 'file' or all of 'gamma', 'mu', 'beta'")
    return TableField(gamma, mu, beta, drive=drive)


def _dem(**options) -> PIVField:
    from granular_ms.providers.dem import dem_field

    return dem_field(**options)


def _liggghts(**options) -> PIVField:
    from granular_ms.providers.liggghts import liggghts_field

    return liggghts_field(**options)


def _dic(analysis: str, frame: str = "specimen", drive: str = "global") -> PIVField:
    from granular_ms.providers.dic import DicField

    return DicField.from_directory(analysis, frame=frame, drive=drive)


def _live(fallback: dict, engine: str = "builtin", hot: str = "all", region_min=None, region_max=None,
          threshold=None, particles: int = 300, d50: float = 1e-3, seed: int = 0,
          compaction_friction: float = 0.0, inertial_number: float = 1e-3, strain_measure: str = "log",
          beta_window: int = 1, max_halvings: int = 3, ranks_per_cell: int = 1, checkpoint=None,
          pair_damping: str | None = None) -> PIVField:
    from granular_ms.providers.live_cells import LiveCellField
    from granular_ms.semiconcurrent.engines import ENGINES, cell_loader, cell_maker
    from granular_ms.semiconcurrent.hot import HotElements

    if engine not in ENGINES:
        raise ValueError(f"provider 'live': engine = {engine!r}; expected 'builtin' or 'lammps'")
    if isinstance(ranks_per_cell, bool) or int(ranks_per_cell) != ranks_per_cell or ranks_per_cell < 1:
        raise ValueError(f"provider 'live': ranks_per_cell = {ranks_per_cell!r}; expected an integer >= 1")
    if ranks_per_cell > 1 and engine != "lammps":
        raise ValueError(f"provider 'live': ranks_per_cell = {ranks_per_cell} needs engine = 'lammps' "
                         "(a built-in cell runs on one rank)")

    if pair_damping not in (None, "reference") and engine != "lammps":
        raise ValueError(f"provider 'live': pair_damping = {pair_damping!r} needs engine = 'lammps'")

    options = {"strain_measure": strain_measure, "beta_window": int(beta_window)}
    lammps = {"pair_damping": str(pair_damping)} if engine == "lammps" and pair_damping is not None else {}
    make_cell = cell_maker(engine, particles=int(particles), d50=float(d50), seed=int(seed),
                           compaction_friction=float(compaction_friction),
                           inertial_number=float(inertial_number), **options, **lammps)
    load_cell = cell_loader(engine, **options)

    region = None if region_min is None else [region_min, region_max]
    return LiveCellField(make_cell, from_config(fallback), HotElements(hot, region, threshold),
                         max_halvings=int(max_halvings), checkpoint=checkpoint, load_cell=load_cell,
                         ranks_per_cell=int(ranks_per_cell))


register("constant", _constant)
register("table", _table)
register("dic", _dic)
register("dem", _dem)
register("liggghts", _liggghts)
register("live", _live)


def _load_entry_points() -> None:
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name not in _FACTORIES:
            try:
                _FACTORIES[ep.name] = ep.load()
            except Exception as exc:  # a broken plug-in must not hide the others
                logger.error("provider %r from entry point %s could not be loaded: %s", ep.name, ep.value, exc)


def available() -> list[str]:
    """Sorted names of all providers (built-in and installed plug-ins)."""
    _load_entry_points()
    return sorted(_FACTORIES)


def create(name: str, **options: Any) -> PIVField:
    """Build the provider ``name`` from its configuration table."""
    if name not in _FACTORIES:
        _load_entry_points()
    if name not in _FACTORIES:
        raise KeyError(f"unknown provider {name!r}; known providers: {', '.join(available())}")
    try:
        field = _FACTORIES[name](**options)
    except TypeError as exc:
        raise ValueError(f"provider {name!r}: bad options {sorted(options)}: {exc}") from None
    except GranularMSError as exc:  # e.g. a PIV history of the provider's data: say whose
        if f"provider {name!r}" in str(exc):
            raise
        raise renamed(exc, f"provider {name!r}") from None
    _name(field, name)
    return field


def _name(field: PIVField, name: str) -> None:
    """Remember the registered name on the field, for messages about its answers."""
    try:
        object.__setattr__(field, "_provider_name", name)
    except (AttributeError, TypeError):  # a field with __slots__ keeps its class name
        pass


def from_config(table: dict[str, Any]) -> PIVField:
    """Build a provider from a ``[provider]`` table, e.g. ``{"name": "constant", "mu": 1.2, "beta": 0.2}``."""
    table = dict(table)
    try:
        name = table.pop("name")
    except KeyError:
        raise ValueError(f"[provider] needs a 'name'; known providers: {', '.join(available())}") from None
    return create(name, **table)
