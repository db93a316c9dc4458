"""A DIC data set on disk: one displacement file per stage, the load curve, a description.

Layout of a data-set directory ``DIR``:

- ``DIR/stage_K.tsv`` (or ``.csv``/``.txt``; ``K`` = 1, 2, ..., N, zero-padding allowed, e.g.
  ``stage_03.tsv``): the displacement field of stage K — for **incremental** data the increment
  from stage K−1 to stage K (nodes in the configuration of stage K−1, as an incremental DIC of
  scans K−1 and K gives it), for **total** data the displacement from stage 0 to stage K (nodes
  in the configuration of stage 0). Stage 0 is the reference scan and has no file. Any format
  of :mod:`granular_ms.dic.readers`; the stages must be consecutive.
- ``DIR/load_curve.csv``: the global curve, :mod:`granular_ms.dic.readers.loadcurve`.
- ``DIR/dic.json`` (optional): the description, with keys

  ``displacements`` ("incremental" or "total"), ``voxel_size`` (m per voxel; spam and
  TomoWarp2), ``confining`` (Pa, magnitude), ``format`` ("spam", "tomowarp2", "csv"; default:
  from each header), ``min_status``, ``min_cc`` (status filters, see the readers),
  ``specimen`` (``{"centre_x", "centre_y", "radius", "z_bottom", "z_top"}`` in m, in the frame
  of the DIC grid; default: estimated from the good nodes), ``description`` (free text).

  Options given on the command line or to :func:`open_dataset` override the file. Unknown keys
  are errors (a typo must not fall back to a default silently).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

from granular_ms.dic.errors import DicError

DESCRIPTION = "dic.json"
LOAD_CURVE = "load_curve.csv"
STAGE_PREFIX = "stage_"
EXTENSIONS = (".tsv", ".csv", ".txt")
KINDS = ("incremental", "total")
KEYS = ("displacements", "voxel_size", "confining", "format", "min_status", "min_cc",
        "specimen", "description")
_STAGE = re.compile(rf"^{STAGE_PREFIX}(\d+)$")


@dataclass(frozen=True)
class Dataset:
    """A located data set: ``files[k-1]`` is the file of stage k (k = 1..N)."""

    root: Path
    files: tuple[Path, ...]
    load_curve: Path
    kind: str
    voxel_size: float | None = None
    confining: float | None = None
    format: str | None = None
    min_status: float | None = None
    min_cc: float | None = None
    specimen: dict | None = None
    description: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def num_stages(self) -> int:
        """N, the last stage (stage 0 is the reference)."""
        return len(self.files)


def read_description(root: Path) -> dict:
    path = root / DESCRIPTION
    if not path.exists():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise DicError(f"{path} line {exc.lineno}: not valid JSON ({exc.msg})") from None
    except UnicodeDecodeError as exc:
        raise DicError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    if not isinstance(data, dict):
        raise DicError(f"{path}: expected a JSON object")
    unknown = sorted(set(data) - set(KEYS))
    if unknown:
        raise DicError(f"{path}: unknown key(s) {unknown}; allowed: {list(KEYS)}")
    return data


def stage_files(root: Path) -> tuple[Path, ...]:
    """The stage files of ``root``, checked to be stages 1..N without gaps or repeats."""
    found: dict[int, Path] = {}
    for path in sorted(root.iterdir()):
        if not path.is_file() or path.suffix.lower() not in EXTENSIONS:
            continue
        m = _STAGE.match(path.stem)
        if not m:
            continue
        k = int(m.group(1))
        if k in found:
            raise DicError(f"{root}: stage {k} is given twice ({found[k].name} and {path.name})")
        found[k] = path
    if not found:
        raise DicError(f"{root}: no stage files ({STAGE_PREFIX}K.tsv / .csv / .txt, K = 1..N)")
    if 0 in found:
        raise DicError(f"{root}: {found[0].name}: stage 0 is the reference scan and has no file; "
                       f"number the fields from 1 ({STAGE_PREFIX}1 holds stage 0 -> 1)")
    last = max(found)
    for k in range(1, last + 1):
        if k not in found:
            prev = found.get(k - 1)
            nxt = min(s for s in found if s > k)
            raise DicError(f"{root}: stage {k} is missing (expected {STAGE_PREFIX}{k}.tsv or "
                           f".csv between {prev.name if prev else 'the reference'} and "
                           f"{found[nxt].name})")
    return tuple(found[k] for k in range(1, last + 1))


def open_dataset(root: str | Path, **overrides) -> Dataset:
    """Locate the files of a data set; ``overrides`` (None values ignored) beat ``dic.json``."""
    root = Path(root)
    if not root.is_dir():
        raise DicError(f"{root}: not a directory")
    desc = read_description(root)
    for key, value in overrides.items():
        if key not in KEYS:
            raise DicError(f"data set option {key!r} is not known; allowed: {list(KEYS)}")
        if value is not None:
            desc[key] = value
    kind = desc.get("displacements")
    if kind is None:
        raise DicError(f"{root}: say whether the fields are incremental or total ('displacements' "
                       f"in {DESCRIPTION}, or --displacements)")
    if kind not in KINDS:
        raise DicError(f"{root}: displacements must be one of {KINDS}, found {kind!r}")
    curve = root / LOAD_CURVE
    if not curve.is_file():
        raise DicError(f"{root}: no load curve ({LOAD_CURVE}: stage, axial_strain, deviator_stress)")
    return Dataset(root=root, files=stage_files(root), load_curve=curve, kind=kind,
                   voxel_size=desc.get("voxel_size"), confining=desc.get("confining"),
                   format=desc.get("format"), min_status=desc.get("min_status"),
                   min_cc=desc.get("min_cc"), specimen=desc.get("specimen"),
                   description=str(desc.get("description", "")))
