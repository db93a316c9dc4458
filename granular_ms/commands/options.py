"""Command-line options made from the dataclasses they fill.

An option is named after the field it sets (``--elastic-fraction`` sets ``elastic_fraction``),
and its type, range, unit and default come from the configuration key of that name
(:mod:`granular_ms.config_keys`) and from the dataclass, so a default or a range is written once
and an option has the name of its TOML key in every command::

    OPTIONS = (Option("cells", metavar="SPEC"), Option("smooth", type=T.odd_positive_int), ...)
    add_options(parser, UpscaleOptions, UPSCALE, OPTIONS)
    ...
    options = from_args(UpscaleOptions, args)

The type of a number option is :func:`granular_ms.commands.types.of` (a bad value is argparse's
one-line error, exit 2, ``argument --opt: key = value: reason``); a choice key gives
``choices=``, a boolean key that defaults to false gives a flag. ``--help`` shows the meaning,
the unit and the default of each option. A renamed option keeps its old spelling as a
deprecated alias (:attr:`Option.deprecated`): it still works, is hidden from ``--help``, and
says once which name replaced it.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from collections.abc import Callable, Sequence
from typing import Any

from granular_ms.validation import REQUIRED, Choice, Flag, Integer, Key, Real


@dataclasses.dataclass(frozen=True)
class Option:
    """An option setting the dataclass field ``field``; everything else is optional.

    ``key``: the configuration key it is checked as (default: ``field``); ``type``,
    ``choices``, ``help``, ``metavar``: override what the key gives (a field without a key
    needs ``type`` or ``choices``, and ``help``); ``flag``: the option string (default
    ``--field-name``); ``unset``: what a default of None means (``--help`` shows
    ``(default: unset)``); ``deprecated``: old spellings that still work and warn once.
    """

    field: str
    key: str | None = None
    type: Callable[[str], Any] | None = None
    choices: tuple | None = None
    help: str | None = None
    metavar: str | None = None
    flag: str | None = None
    unset: str | None = None
    deprecated: tuple[str, ...] = ()

    @property
    def option(self) -> str:
        return self.flag or "--" + self.field.replace("_", "-")


#: Deprecated spellings already reported in this process.
_warned: set[str] = set()


def _rank() -> str:
    """The MPI rank from the launcher's environment (the options are parsed before MPI starts),
    so that only rank 0 repeats a warning."""
    return os.environ.get("OMPI_COMM_WORLD_RANK") or os.environ.get("PMI_RANK") or "0"


class Deprecated(argparse.Action):
    """The action of a deprecated spelling (``replacement``: the option's name now): stores
    the value as the option does, and says once per process that the spelling is deprecated."""

    def __init__(self, option_strings, dest, replacement: str = "", **kwargs):
        self.replacement = replacement
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        if option_string not in _warned and _rank() == "0":
            _warned.add(option_string)
            print(f"{parser.prog}: warning: {option_string} is deprecated, use {self.replacement}",
                  file=sys.stderr)
        setattr(namespace, self.dest, self.const if self.nargs == 0 else values)


def _default(cls, name: str) -> Any:
    for f in dataclasses.fields(cls):
        if f.name == name:
            if f.default is not dataclasses.MISSING:
                return f.default
            if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
                return f.default_factory()  # type: ignore[misc]
            return None
    raise KeyError(f"{cls.__name__} has no field {name!r}")


def _shown(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def help_text(text: str, unit: str = "", default: Any = None, unset: str | None = None) -> str:
    """``text`` with its unit and default, as ``--help`` shows them (``%`` escaped);
    ``unset`` says what a default of None means."""
    out = text + (f", {unit}" if unit else "")
    if default is None and unset:
        out += f" (default: {unset})"
    elif default is not None and default is not False:
        out += f" (default {_shown(default)})"
    return out.replace("%", "%%")


def add_options(parser, cls, keys: Sequence[Key], options: Sequence[Option]) -> None:
    """Add an option per :class:`Option` to ``parser`` (a parser or a group), with the default
    of the field of ``cls`` and the key's type, range, unit and meaning. ``cls`` None: the
    keys' defaults (for a dataclass whose module is slow to import, when the fields' defaults
    are the keys' defaults)."""
    from granular_ms.commands.types import checked

    by_name = {k.name: k for k in keys}
    for opt in options:
        key = by_name.get(opt.key or opt.field)
        kind = key.kind if key is not None else None
        if cls is not None:
            default = _default(cls, opt.field)
        else:
            default = None if key.default is REQUIRED else key.default
        kwargs: dict[str, Any] = {"dest": opt.field, "default": default}
        flag = isinstance(kind, Flag) or (kind is None and isinstance(default, bool))
        if flag and default is False and opt.type is None:
            kwargs["action"] = "store_true"
        elif opt.choices is not None or (isinstance(kind, Choice) and opt.type is None):
            kwargs["choices"] = opt.choices if opt.choices is not None else kind.values
        else:
            if opt.type is not None:
                kwargs["type"] = opt.type
            elif isinstance(kind, (Real, Integer)):
                kwargs["type"] = checked(kind, key.name, key=key.name)
        if opt.metavar is not None:
            kwargs["metavar"] = opt.metavar
        elif "choices" not in kwargs and "action" not in kwargs:
            kwargs["metavar"] = opt.option.lstrip("-").upper().replace("-", "_")
        unit = getattr(getattr(opt.type, "kind", kind), "unit", "")
        text = opt.help if opt.help is not None else (key.doc if key is not None else "")
        kwargs["help"] = help_text(text, unit, default, opt.unset)
        parser.add_argument(opt.option, **kwargs)
        for old in opt.deprecated:
            alias = dict(kwargs, help=argparse.SUPPRESS, default=argparse.SUPPRESS)
            if alias.pop("action", None) == "store_true":
                alias.update(nargs=0, const=True)
            parser.add_argument(old, action=Deprecated, replacement=opt.option, **alias)


def fields_from_args(cls, args: argparse.Namespace, **values) -> dict[str, Any]:
    """The parsed options that have the names of fields of ``cls``, with ``values`` (fields
    computed from other options) on top, as keyword arguments."""
    given = vars(args)
    kwargs = {f.name: given[f.name] for f in dataclasses.fields(cls) if f.name in given}
    kwargs.update(values)
    return kwargs


def from_args(cls, args: argparse.Namespace, **values):
    """The dataclass ``cls`` from the parsed options (:func:`fields_from_args`)."""
    return cls(**fields_from_args(cls, args, **values))


__all__ = ["Deprecated", "Option", "add_options", "fields_from_args", "from_args", "help_text"]
