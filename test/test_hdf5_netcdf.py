"""glider_adcp_nav.io.hdf5_netcdf: h5py reads a netCDF-4 file's plain variables with the
netCDF4 library's values, refuses (NotPlain) what only the library reads right, and the
Seaglider reader gives the same dives through it as through netCDF4 alone."""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import netCDF4
import numpy as np
import pytest
from test_bag_fast_path import assert_identical

from glider_adcp_nav.io import seaglider
from glider_adcp_nav.io.hdf5_netcdf import NotPlain, open_hdf5_netcdf

pytest.importorskip("h5py")

DATA = Path(os.environ.get("GLIDER_ADCP_NAV_SEAGLIDER_DATA",
                           Path(__file__).resolve().parents[2] / "shared" / "data" / "seaglider"))
REAL = sorted(DATA.glob("*/p*.nc"))


@pytest.fixture()
def sample_file(tmp_path):
    path = tmp_path / "sample.nc"
    with netCDF4.Dataset(path, "w", format="NETCDF4") as ds:
        ds.createDimension("n", 6)
        ds.createDimension("time", 6)
        ds.createDimension("strlen", 3)
        filled = ds.createVariable("filled", "f4", ("n",), fill_value=np.float32(-999.0))
        filled[:] = [1.5, -999.0, 2.5, np.nan, 9.96921e36, 4.0]
        plain = ds.createVariable("plain", "f8", ("n",))
        plain[:] = [0.1, 9.969209968386869e36, -3.0, np.nan, 1e300, 7.0]
        time = ds.createVariable("time", "f8", ("time",))  # a coordinate variable
        time[:] = np.arange(6) * 10.0
        # a variable named like a dimension it is not on: HDF5 calls it _nc4_non_coord_n
        ds.createVariable("n", "f8", ("time",))[:] = np.ones(6)
        scalar = ds.createVariable("scalar", "f8", ())
        scalar.assignValue(42.0)
        scaled = ds.createVariable("scaled", "i2", ("n",))
        scaled.scale_factor = 0.5
        scaled[:] = np.arange(6)
        ranged = ds.createVariable("ranged", "f8", ("n",))
        ranged.valid_range = np.array([0.0, 3.0])
        ranged[:] = np.arange(6.0)
        ds.createVariable("integers", "i4", ("n",))[:] = np.arange(6)
        chars = ds.createVariable("chars", "S1", ("n", "strlen"))
        chars[:] = netCDF4.stringtochar(np.array(["a", "bc", "", "def", "1", "22"], "S3"))
        ds.glider, ds.dive_number, ds.project = 171, np.int32(2), "Shilshole"
        ds.heading_offset, ds.pair = 1.25, np.array([1.0, 2.0])
    return path


def _both(path):
    fast = open_hdf5_netcdf(path)
    ds = netCDF4.Dataset(path)
    return fast, seaglider._File(ds), ds


def test_plain_variables_read_as_netcdf4_does(sample_file):
    fast, slow, ds = _both(sample_file)
    try:
        for name in ("filled", "plain", "time", "n", "scalar"):
            assert fast.has(name)
            got, want = fast.array(name), slow.array(name)
            assert got.dtype == want.dtype == np.float64
            assert np.array_equal(got, want, equal_nan=True), name
        assert np.isnan(fast.array("filled")[[1, 3]]).all()  # fill and NaN masked
        assert fast.scalar("scalar") == slow.scalar("scalar") == 42.0
        assert math.isnan(fast.scalar("absent"))
        assert fast.chars("chars").tolist() == slow.chars("chars").tolist()
        for name in ("glider", "dive_number", "project", "heading_offset", "absent"):
            assert str(fast.attribute(name)) == str(slow.attribute(name)), name
        assert np.array_equal(fast.attribute("pair"), slow.attribute("pair"))
        # dimensions that are not variables are not variables here either
        assert not fast.has("strlen") and not slow.has("strlen")
    finally:
        fast.close()
        ds.close()


def test_what_only_the_library_reads_right_is_refused(sample_file, tmp_path):
    fast = open_hdf5_netcdf(sample_file)
    try:
        for name in ("scaled", "ranged", "integers"):
            with pytest.raises(NotPlain):
                fast.array(name)
    finally:
        fast.close()
    classic = tmp_path / "classic.nc"
    with netCDF4.Dataset(classic, "w", format="NETCDF3_CLASSIC") as ds:
        ds.createDimension("n", 2)
        ds.createVariable("x", "f8", ("n",))[:] = [1.0, 2.0]
    with pytest.raises(NotPlain):
        open_hdf5_netcdf(classic)
    with pytest.raises(NotPlain):
        open_hdf5_netcdf(tmp_path / "missing.nc")


def _assert_same_dive(a, b):
    assert_identical(a.record, b.record)
    assert a.qc_report == b.qc_report and dict(a.metadata) == dict(b.metadata)
    assert a.missing == b.missing
    assert all(a.summary[k] == b.summary[k] or (math.isnan(a.summary[k])
                                                 and math.isnan(b.summary[k]))
               for k in b.summary)
    for field in dataclasses.fields(b.reference) if b.reference else ():
        assert np.array_equal(getattr(a.reference, field.name),
                              getattr(b.reference, field.name), equal_nan=True)


@pytest.mark.skipif(not REAL, reason="shared Seaglider dives not found")
@pytest.mark.parametrize("path", REAL, ids=[p.name for p in REAL])
def test_real_dives_read_the_same_through_h5py_and_netcdf4(path, monkeypatch):
    def no_fallback(*_args):
        raise AssertionError("the h5py read fell back to netCDF4")

    with monkeypatch.context() as m:
        m.setattr(seaglider, "_with_netcdf4", no_fallback)
        fast = seaglider.read_seaglider_dive(path)

    def no_h5py(_path):
        raise NotPlain("netCDF4 only")

    monkeypatch.setattr(seaglider, "open_hdf5_netcdf", no_h5py)
    _assert_same_dive(fast, seaglider.read_seaglider_dive(path))
