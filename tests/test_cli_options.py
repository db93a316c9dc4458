"""Options built from dataclasses (granular_ms.commands.options)."""

import argparse
import dataclasses

import pytest

from granular_ms.commands import options as O
from granular_ms.validation import Choice, Flag, Integer, Key, Real


@dataclasses.dataclass(frozen=True)
class Settings:
    length: float = 0.5
    count: int = 3
    style: str = "si"
    smooth_mu: bool = False
    other: str = "kept"


KEYS = [
    Key("length", Real("m", gt=0.0, le=1.0), 0.5, "edge length"),
    Key("count", Integer(ge=1), 3, "number of things"),
    Key("style", Choice(("si", "cgs")), "si", "unit style"),
    Key("smooth_mu", Flag(), False, "also smooth"),
]

OPTIONS = (O.Option("length"), O.Option("count", flag="--n"),
           O.Option("style", flag="--units", deprecated=("--dump-units",)),
           O.Option("smooth_mu", deprecated=("--smoothmu",)))


def parser():
    p = argparse.ArgumentParser(prog="prog")
    O.add_options(p, Settings, KEYS, OPTIONS)
    return p


def test_defaults_come_from_the_dataclass():
    args = parser().parse_args([])
    assert O.from_args(Settings, args) == Settings()


def test_values_types_and_choices():
    args = parser().parse_args(["--length", "0.25", "--n", "7", "--units", "cgs", "--smooth-mu"])
    s = O.from_args(Settings, args, other="given")
    assert s == Settings(length=0.25, count=7, style="cgs", smooth_mu=True, other="given")
    assert isinstance(s.count, int)


@pytest.mark.parametrize("argv, needle", [
    (["--length", "2"], "argument --length: length = 2: must be <= 1 (m)"),
    (["--n", "1.5"], "argument --n: '1.5' is not an integer"),
    (["--units", "mks"], "argument --units: invalid choice: 'mks'"),
])
def test_a_bad_value_is_one_usage_line(argv, needle, capsys):
    with pytest.raises(SystemExit) as exc:
        parser().parse_args(argv)
    assert exc.value.code == 2
    assert needle in capsys.readouterr().err


def test_help_shows_units_and_defaults():
    text = parser().format_help()
    assert "edge length, m (default 0.5)" in text
    assert "number of things (default 3)" in text
    assert "--dump-units" not in text


def test_a_deprecated_spelling_works_and_says_so_once(capsys):
    O._warned.clear()
    args = parser().parse_args(["--dump-units", "cgs", "--dump-units", "cgs", "--smoothmu"])
    assert O.from_args(Settings, args).style == "cgs"
    assert args.smooth_mu is True
    err = capsys.readouterr().err
    assert err.count("--dump-units is deprecated, use --units") == 1
    assert "--smoothmu is deprecated, use --smooth-mu" in err


def test_a_deprecated_spelling_is_checked_as_the_new_one(capsys):
    with pytest.raises(SystemExit):
        parser().parse_args(["--dump-units", "mks"])
    assert "argument --dump-units: invalid choice: 'mks'" in capsys.readouterr().err


def test_dem_triaxial_defaults_are_the_dataclass_and_key_defaults():
    from granular_ms.cli import build_parser
    from granular_ms.config_keys import DEM_TRIAXIAL
    from granular_ms.dem.triaxial import TriaxialConfig

    args = build_parser().parse_args(["dem", "triaxial", "--out", "x"])
    assert O.from_args(TriaxialConfig, args) == TriaxialConfig()
    defaults = {k.name: k.default for k in DEM_TRIAXIAL}
    assert all(defaults[f.name] == f.default for f in dataclasses.fields(TriaxialConfig))


@pytest.mark.parametrize("argv, make", [
    (["pivs", "--out", "x"], "granular_ms.micro.upscale:UpscaleOptions"),
    (["demo", "dem-multiscale", "--out", "x"], "granular_ms.workflows.dem_multiscale:DemMultiscaleConfig"),
    (["demo", "experiment-multiscale", "--out", "x"],
     "granular_ms.workflows.experiment_multiscale:ExperimentConfig"),
    (["dic", "synthesize", "x"], "granular_ms.dic.synthesize:Spec"),
    (["dic", "analyse", "x", "--out", "y"], "granular_ms.dic.analysis:Options"),
])
def test_every_command_defaults_to_its_dataclass(argv, make):
    import importlib

    from granular_ms.cli import build_parser

    module, name = make.split(":")
    cls = getattr(importlib.import_module(module), name)
    args = build_parser().parse_args(argv)
    if name == "DemMultiscaleConfig":
        from granular_ms.commands.demo import dem_config as build
    elif name == "ExperimentConfig":
        from granular_ms.commands.demo import experiment_config as build
    else:
        def build(args):
            return O.from_args(cls, args)
    assert build(args) == cls()


def test_pivs_units_replaces_dump_units(capsys):
    from granular_ms.cli import build_parser

    O._warned.clear()
    args = build_parser().parse_args(["pivs", "--from", "liggghts", "--dump-units", "cgs", "--out", "x"])
    assert args.units == "cgs"
    assert "--dump-units is deprecated, use --units" in capsys.readouterr().err
    assert build_parser().parse_args(["pivs", "--units", "cgs", "--out", "x"]).units == "cgs"


@pytest.mark.parametrize("argv, dest, value, old, new", [
    (["pivs", "--reference", "2", "--out", "x"], "reference_stage", 2, "--reference", "--reference-stage"),
    (["dem", "triaxial", "--local-damping", "0.2", "--out", "x"], "local_damping_shear", 0.2,
     "--local-damping", "--local-damping-shear"),
    (["demo", "dem-multiscale", "--linear-solver", "gamg", "--out", "x"], "linear_solver", "gamg",
     "--linear-solver", "--linear"),
    (["demo", "experiment-multiscale", "--linear-solver", "gamg", "--out", "x"], "linear_solver",
     "gamg", "--linear-solver", "--linear"),
])
def test_renamed_options_keep_their_old_spelling(argv, dest, value, old, new, capsys):
    from granular_ms.cli import build_parser

    O._warned.clear()
    assert getattr(build_parser().parse_args(argv), dest) == value
    assert f"{old} is deprecated, use {new}" in capsys.readouterr().err
    renamed = [new if a == old else a for a in argv]
    assert getattr(build_parser().parse_args(renamed), dest) == value
    assert "deprecated" not in capsys.readouterr().err
