"""A third-party provider, installed as a real package, is found through its entry point."""

from __future__ import annotations

import importlib
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from granular_ms import providers
from granular_ms.providers import registry
from granular_ms.providers.base import PIVField, PointQuery

EXAMPLE = Path(__file__).parent / "plugin_example"


@pytest.fixture
def installed(tmp_path):
    target = tmp_path / "site"
    source = tmp_path / "plugin_example"  # a copy: the build writes next to the sources
    shutil.copytree(EXAMPLE, source, ignore=shutil.ignore_patterns("build", "*.egg-info"))
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
         "--no-index", "--target", str(target), str(source)],
        capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert list(target.glob("gms_plugin_example-*.dist-info"))
    sys.path.insert(0, str(target))
    importlib.invalidate_caches()
    try:
        yield target
    finally:
        sys.path.remove(str(target))
        registry._FACTORIES.pop("layered", None)
        sys.modules.pop("gms_plugin_example", None)


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(KeyError, match="unknown provider 'layered'; known providers: .*constant.*"
                                       "dem.*liggghts.*table"):
        providers.create("layered", mu=[1.0], beta=[0.1])


def test_entry_point_provider_runs_by_name(installed):
    assert "layered" in providers.available()
    field = providers.from_config({"name": "layered", "mu": [1.2, 0.8], "beta": [0.3, 0.1]})
    assert isinstance(field, PIVField)
    assert type(field).__module__ == "gms_plugin_example"
    z = np.array([0.1, 0.4, 0.6, 0.9])
    pts = np.column_stack([np.zeros(4), np.zeros(4), z])
    q = PointQuery(pts, pts, np.zeros(4), 0.0, 1, np.array([[0, 0, 0], [1, 1, 1.0]]))
    mu, beta = field(q)
    np.testing.assert_array_equal(mu, [1.2, 1.2, 0.8, 0.8])
    np.testing.assert_array_equal(beta, [0.3, 0.3, 0.1, 0.1])
    with pytest.raises(ValueError, match="provider 'layered': bad options"):
        providers.create("layered", mu=[1.0], beta=[0.1], colour="red")
