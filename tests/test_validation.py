"""The typed, ranged values of the configuration and the command line, and the documentation
generated from them."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import pytest

from granular_ms import config, config_keys
from granular_ms.commands import types
from granular_ms.errors import InputError
from granular_ms.validation import (Choice, Flag, Integer, Invalid, Key, REQUIRED, Real, Reals,
                                    check_table, toml_repr)

ROOT = Path(__file__).resolve().parents[1]


def test_real_refuses_booleans_strings_and_non_finite_values():
    r = Real("Pa", gt=0.0, le=1e10)
    assert r.check(5) == 5.0 and isinstance(r.check(5), float)
    assert r.check(np.float64(2.5)) == 2.5
    for bad, reason in ((True, "not the boolean true"), ("1e5", 'not the string "1e5"'),
                        (math.nan, "finite"), (math.inf, "finite"), (10**400, "finite"),
                        (0, "must be > 0 (Pa)"), (1e300, "must be <= 1e+10 (Pa)")):
        with pytest.raises(Invalid, match=reason.replace("(", r"\(").replace(")", r"\)").replace("+", r"\+")):
            r.check(bad)


def test_integer_refuses_floats_and_booleans():
    i = Integer(ge=1)
    assert i.check(3) == 3 and i.check(np.int64(4)) == 4
    for bad in (3.0, True, "3", None):
        with pytest.raises(Invalid, match="must be an integer"):
            i.check(bad)
    with pytest.raises(Invalid, match="must be >= 1"):
        i.check(0)


def test_flag_and_choice():
    assert Flag().check(False) is False
    for bad in ("no", "false", 0, 1):
        with pytest.raises(Invalid, match="true or false"):
            Flag().check(bad)
    with pytest.raises(Invalid, match='must be one of "a", "b"'):
        Choice(("a", "b")).check("c")


def test_reals_length_items_and_order():
    kind = Reals(Real("m", gt=0.0), length=3)
    assert kind.check([1, 2, 3.5]) == [1.0, 2.0, 3.5]
    with pytest.raises(Invalid, match="must hold 3 values, found 2"):
        kind.check([1, 2])
    with pytest.raises(Invalid, match=r"entry 2 \(-1\) must be > 0 \(m\)"):
        kind.check([1, -1, 2])
    with pytest.raises(Invalid, match="must increase strictly"):
        Reals(Real(), increasing=True).check([0.0, 1.0, 1.0])
    with pytest.raises(Invalid, match="list of numbers"):
        kind.check("1, 2, 3")


def test_check_table_names_file_table_and_key():
    keys = [Key("a", Real(gt=0.0), REQUIRED, ""), Key("b", Integer(ge=1), 2, "")]
    assert check_table({"a": 1.5}, keys, "f.toml", "t") == {"a": 1.5, "b": 2}
    with pytest.raises(InputError, match=r"^f\.toml: \[t\] a = 0: must be > 0$"):
        check_table({"a": 0}, keys, "f.toml", "t")
    with pytest.raises(InputError, match=r"^f\.toml: \[t\] unknown key\(s\) \['c'\]; allowed: a, b$"):
        check_table({"a": 1, "c": 1}, keys, "f.toml", "t")
    with pytest.raises(InputError, match=r"^f\.toml: \[t\] a: missing"):
        check_table({}, keys, "f.toml", "t")


def test_toml_repr():
    assert [toml_repr(v) for v in ("no", True, 0.5, [1, 2], math.nan)] == ['"no"', "true", "0.5", "[1, 2]", "nan"]


MESH = {"kind": "cylinder", "diameter": 0.011, "height": 0.022, "size": 0.004}
GOOD = {"mesh": MESH, "material": {"shear_modulus": 2.6e6}, "provider": {"name": "constant", "mu": 1.2, "beta": 0.2},
        "loading": {"confining": 1e5, "axial_strain": 0.01, "steps": 3}}


def _with(table: str, **changes) -> dict:
    data = {k: dict(v) for k, v in GOOD.items()}
    data[table].update(changes)
    return data


def test_the_dataclasses_check_what_the_file_would():
    from granular_ms.settings import Loading, Material, SolverOptions

    with pytest.raises(InputError, match=r"\[loading\] confining = 0: must be > 0 \(Pa\)"):
        Loading(0, 0.01, 3)
    with pytest.raises(InputError, match=r"\[loading\] steps = True|\[loading\] steps = true"):
        Loading(1e5, 0.01, True)
    with pytest.raises(InputError, match=r"\[material\] poisson = 0.5: must be < 0.5"):
        Material(1e6, 0.5)
    with pytest.raises(InputError, match=r"\[solver\] rtol = 0.0: must be > 0"):
        SolverOptions(rtol=0.0)
    assert Loading(1e5, 0.01, 2, schedule=np.array([0.005, 0.01])).schedule == (0.005, 0.01)


def test_cross_key_checks():
    assert config.from_dict(GOOD, "g.toml").loading.steps == 3
    with pytest.raises(config.ConfigError, match=r"g\.toml: \[mesh\] size = 0.03: must be < 0.011"):
        config.from_dict(_with("mesh", size=0.03), "g.toml")
    with pytest.raises(config.ConfigError, match=r"3G \+ K mu beta > 0, i\.e\. beta > -1\.154"):
        config.from_dict(_with("provider", beta=-1.2), "g.toml")
    config.from_dict(_with("provider", beta=-1.1), "g.toml")  # just inside the bound
    with pytest.raises(config.ConfigError, match=r"\[provider\] speed: must be a finite number"):
        config.from_dict(_with("provider", name="plug-in", speed=math.inf), "g.toml")
    with pytest.raises(config.ConfigError, match=r"\[provider.triaxial\] inertial_number = 1.0: must be <= 0.01"):
        config.from_dict({**GOOD, "provider": {"name": "dem", "run": "r", "triaxial": {"inertial_number": 1.0}}},
                         "g.toml")


def test_check_size_compares_with_the_memory_given():
    cfg = config.from_dict(GOOD, "g.toml")
    config.check_size(cfg, available_mb=10_000)
    with pytest.raises(InputError, match=r"g\.toml: \[mesh\] size = 0.004: .* but only 100 MB are available"):
        config.check_size(cfg, available_mb=100)


def test_option_types_give_argparse_errors():
    assert types.positive_int("3") == 3
    for convert, text, reason in ((types.positive_int, "3.0", "not an integer"),
                                  (types.positive_float, "nan", "finite"),
                                  (types.poisson, "0.5", "must be < 0.5"),
                                  (types.odd_positive_int, "4", "must be odd"),
                                  (types.of(config_keys.DEM_TRIAXIAL, "n_particles"), "3",
                                   "n_particles = 3: must be >= 64")):
        with pytest.raises(argparse.ArgumentTypeError, match=reason):
            convert(text)


def test_the_choices_match_the_solver_and_the_defaults_are_valid():
    from granular_ms.continuum import drucker_prager, linear_solver
    from granular_ms.dem.triaxial import TriaxialConfig

    solver = {k.name: k for k in config_keys.SOLVER}
    assert solver["linear"].kind.values == linear_solver.LINEAR_SOLVERS
    assert solver["tangent"].kind.values == drucker_prager.TANGENTS
    defaults = TriaxialConfig()
    for key in config_keys.DEM_TRIAXIAL:
        assert key.default == getattr(defaults, key.name), key.name
    for keys in [*config_keys.TABLES.values(), *config_keys.PROVIDERS.values(), *config_keys.MESH.values()]:
        for key in keys:
            if key.default is not REQUIRED and key.default is not None:
                key.kind.check(key.default)


def test_configuration_docs_are_generated_from_the_keys():
    """docs/configuration.md is the output of ``python -m granular_ms.config_keys``."""
    assert (ROOT / "docs" / "configuration.md").read_text(encoding="utf-8") == config_keys.markdown()
