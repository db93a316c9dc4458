"""Sets of files written once per accepted load step, as the checkpoints keep them.

A checkpoint directory holds ``step_<n>/`` directories, ``n`` the step (six digits), and
``latest.json`` (``{"step": n, "directory": "step_<n>"}``) naming the last complete one. It is
written last and atomically, so a run killed while writing a set keeps the previous one. The
continuum's checkpoints (:mod:`granular_ms.continuum.checkpoint`) and the grain cells'
(:meth:`granular_ms.semiconcurrent.farm.Farm.save`) are laid out so.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterable
from pathlib import Path

from granular_ms.atomic import atomic_write

#: The file naming the last complete set.
LATEST = "latest.json"


def set_name(step: int) -> str:
    """The directory of the set of ``step``."""
    return f"step_{int(step):06d}"


def name_latest(directory: Path, step: int) -> None:
    """Name the set of ``step`` in ``directory/latest.json`` (atomically; raises OSError)."""
    text = json.dumps({"step": int(step), "directory": set_name(step)})
    atomic_write(Path(directory) / LATEST, lambda fh: fh.write(text), text=True)


def remove_sets(directory: Path, keep: Iterable[int]) -> None:
    """Remove the sets in ``directory`` but those of the steps ``keep`` (call on one process)."""
    kept = {set_name(k) for k in keep}
    for old in Path(directory).glob("step_*"):
        if old.name not in kept and old.is_dir():
            shutil.rmtree(old, ignore_errors=True)


__all__ = ["LATEST", "name_latest", "remove_sets", "set_name"]
