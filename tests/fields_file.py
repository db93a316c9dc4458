"""The data of a ``fields.xdmf`` / ``fields.h5`` pair, to compare two runs' fields.

Two HDF5 files of the same data are not byte-identical: every object header holds its
modification time. The XDMF file names every data set it uses (``fields.h5:/Function/u/0``);
:func:`datasets` reads each one's raw bytes through the HDF5 library dolfinx has loaded (no
h5py on Debian's stack), so equal XDMF text and equal data sets mean equal fields.
"""

from __future__ import annotations

import ctypes
import re
from pathlib import Path

import dolfinx  # noqa: F401 - loads the HDF5 library

from granular_ms.continuum.output import _loaded_hdf5

H5F_ACC_RDONLY = 0
H5P_DEFAULT = 0
H5S_ALL = 0


def _library():
    path = _loaded_hdf5()
    assert path is not None, "no HDF5 library loaded"
    lib = ctypes.CDLL(path)
    hid = ctypes.c_int64
    for name, args, res in (("H5Fopen", [ctypes.c_char_p, ctypes.c_uint, hid], hid),
                            ("H5Fclose", [hid], ctypes.c_int),
                            ("H5Dopen2", [hid, ctypes.c_char_p, hid], hid),
                            ("H5Dclose", [hid], ctypes.c_int),
                            ("H5Dget_type", [hid], hid),
                            ("H5Tclose", [hid], ctypes.c_int),
                            ("H5Dget_storage_size", [hid], ctypes.c_uint64),
                            ("H5Dread", [hid, hid, hid, hid, hid, ctypes.c_void_p], ctypes.c_int)):
        fn = getattr(lib, name)
        fn.argtypes, fn.restype = args, res
    return lib


def datasets(xdmf: str | Path) -> dict[str, bytes]:
    """Raw bytes of every HDF5 data set ``xdmf`` refers to, by path."""
    xdmf = Path(xdmf)
    refs = sorted(set(re.findall(r"([\w.]+\.h5):(/[^\s<]+)", xdmf.read_text())))
    lib = _library()
    out = {}
    files = {}
    try:
        for name, path in refs:
            if name not in files:
                files[name] = lib.H5Fopen(str(xdmf.parent / name).encode(), H5F_ACC_RDONLY, H5P_DEFAULT)
                assert files[name] >= 0, f"cannot open {name}"
            d = lib.H5Dopen2(files[name], path.encode(), H5P_DEFAULT)
            assert d >= 0, f"{name}: no data set {path}"
            t = lib.H5Dget_type(d)
            buf = ctypes.create_string_buffer(int(lib.H5Dget_storage_size(d)))
            assert lib.H5Dread(d, t, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf) >= 0, f"{name}:{path}"
            out[f"{name}:{path}"] = buf.raw
            lib.H5Tclose(t)
            lib.H5Dclose(d)
    finally:
        for f in files.values():
            lib.H5Fclose(f)
    return out


def assert_same_fields(a: str | Path, b: str | Path) -> None:
    """``a`` and ``b`` (two ``fields.xdmf``) hold the same steps, functions and values."""
    assert Path(a).read_bytes() == Path(b).read_bytes()
    da, db = datasets(a), datasets(b)
    assert sorted(da) == sorted(db) and len(da) > 0
    for key in da:
        assert da[key] == db[key], key


__all__ = ["assert_same_fields", "datasets"]
