"""Fast read-only access to a netCDF-4 (HDF5) file's plain variables, through h5py.

The netCDF4 library builds a Python object for every variable when it opens a file: a
basestation dive file has ~700 of them, and opening it costs more than solving the dive
(bench/bench_mission.py). h5py opens lazily and reads only what is asked for.
`Hdf5NetcdfFile` offers the accessor interface of `seaglider._File` (``has``, ``array``,
``scalar``, ``chars``, ``attribute``) with the netCDF4 library's values: float arrays
with NaN where the library masks (``_FillValue``, else the netCDF default fill).
Anything it does not read the library's way (a variable with scale_factor, add_offset,
missing_value, valid_min/max/range or _Unsigned, a non-float type, a file that is not
HDF5) raises `NotPlain`, and the caller reads the file with netCDF4 instead.
"""

from __future__ import annotations

import math

import numpy as np

#: Attributes by which netCDF4 would scale or mask values beyond _FillValue.
_LIBRARY_ATTRIBUTES = ("scale_factor", "add_offset", "missing_value", "valid_min",
                       "valid_max", "valid_range", "_Unsigned")
#: netCDF default fill values (netcdf.h NC_FILL_FLOAT / NC_FILL_DOUBLE), masked by the
#: library when a variable has no _FillValue.
_DEFAULT_FILL = {np.dtype("<f4"): np.float32(9.9692099683868690e36),
                 np.dtype("<f8"): np.float64(9.9692099683868690e36)}
#: HDF5 NAME of a netCDF dimension that is not a variable (netCDF-4 format).
_DIMENSION_ONLY = b"This is a netCDF dimension but not a netCDF variable"
#: Prefix netCDF-4 gives a variable that shares its name with a dimension it is not on.
_NON_COORD = "_nc4_non_coord_"


class NotPlain(Exception):
    """The file or a variable needs the netCDF4 library (module docstring)."""


def open_hdf5_netcdf(path) -> Hdf5NetcdfFile:
    """The file opened with h5py; NotPlain if h5py is missing or the file is not HDF5."""
    try:
        import h5py
    except ImportError as exc:  # an optional accelerator: netCDF4 reads everything
        raise NotPlain("h5py is not installed") from exc
    try:
        h5 = h5py.File(path, "r")
    except OSError as exc:  # netCDF-3, truncated, not a file: the library says what
        raise NotPlain(str(exc)) from exc
    try:
        return Hdf5NetcdfFile(h5)
    except Exception as exc:  # corrupt metadata (h5py raises RuntimeError, KeyError ...)
        h5.close()
        raise NotPlain(f"{type(exc).__name__}: {exc}") from exc


class VariableAccess:
    """What both accessors share: a scalar variable's first value."""

    def scalar(self, name, default=math.nan) -> float:
        if not self.has(name):
            return default
        a = self.array(name).ravel()
        return float(a[0]) if a.size else default


class Hdf5NetcdfFile(VariableAccess):
    """Variables of the root group (netCDF names) as numpy arrays, netCDF4's values."""

    def __init__(self, h5):
        self.h5 = h5
        self._keys = set(h5.keys())
        self._known: dict = {}  # netCDF name -> its h5py Dataset, or None (looked up once)

    def close(self) -> None:
        self.h5.close()

    def _dataset(self, name: str):
        if name not in self._known:
            key = _NON_COORD + name if _NON_COORD + name in self._keys else name
            found = None
            if key in self._keys:
                obj = self.h5.get(key)
                label = obj.attrs.get("NAME") if hasattr(obj, "dtype") else None
                if not (isinstance(label, bytes) and label.startswith(_DIMENSION_ONLY)) \
                        and hasattr(obj, "dtype"):
                    found = obj
            self._known[name] = found
        return self._known[name]

    def has(self, *names) -> bool:
        return all(self._dataset(n) is not None for n in names)

    def array(self, name) -> np.ndarray:
        """Float64 values, NaN where netCDF4 would mask them."""
        var = self._dataset(name)
        if var is None:
            raise KeyError(name)
        if var.dtype not in _DEFAULT_FILL or any(a in var.attrs for a in _LIBRARY_ATTRIBUTES):
            raise NotPlain(f"{name}: read by the netCDF4 library")
        data = np.asarray(var[()])
        fill = var.attrs.get("_FillValue")
        fill = _DEFAULT_FILL[var.dtype] if fill is None \
            else var.dtype.type(np.asarray(fill).reshape(-1)[0])
        return np.where(data == fill, np.nan, data.astype(np.float64))

    def chars(self, name) -> np.ndarray:
        """A char variable as strings (netCDF4.chartostring of its values)."""
        import netCDF4

        var = self._dataset(name)
        if var is None:
            raise KeyError(name)
        if var.dtype != np.dtype("S1") or "_FillValue" in var.attrs:
            raise NotPlain(f"{name}: read by the netCDF4 library")
        return np.atleast_1d(netCDF4.chartostring(np.asarray(var[()])))

    def attribute(self, name):
        """A global attribute as netCDF4 gives it (str, numpy scalar or array), or None."""
        if name not in self.h5.attrs:
            return None
        value = self.h5.attrs[name]
        if isinstance(value, bytes):
            return value.decode("utf-8")
        if isinstance(value, np.ndarray) and value.dtype.kind in "SO":
            raise NotPlain(f"attribute {name}: read by the netCDF4 library")
        if isinstance(value, np.ndarray) and value.size == 1:
            return value.reshape(-1)[0]
        return value
