"""3D-DIC experiments: readers, the DIC grid and its cropping, element strains (Eq. 3.1), the
shear band and its β curve, the load-curve calibration, manufactured data sets. Pure numpy and
scipy; only :mod:`granular_ms.dic.xdmf` imports dolfinx (when it writes)."""

from granular_ms.dic.analysis import DicAnalysis, Options, analyse, analyse_dataset
from granular_ms.dic.dataset import Dataset, open_dataset
from granular_ms.dic.errors import DicError
from granular_ms.dic.grid import Cropping, RegularGrid, Specimen, crop, estimate_specimen
from granular_ms.dic.readers import NodeField, read_field

__all__ = [
    "Cropping",
    "Dataset",
    "DicAnalysis",
    "DicError",
    "NodeField",
    "Options",
    "RegularGrid",
    "Specimen",
    "analyse",
    "analyse_dataset",
    "crop",
    "estimate_specimen",
    "open_dataset",
    "read_field",
]
