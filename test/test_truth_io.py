"""Ground-truth netCDF: round trip, CF attributes, and the reader's error paths."""

import netCDF4
import numpy as np
import pytest

from glider_adcp_nav.errors import DataFileError
from glider_adcp_nav.io.truth import read_truth_netcdf, write_truth_netcdf
from glider_adcp_nav.simulation import TRUTH_ARRAYS, DiveTruth, load_scenario, simulate_dive


@pytest.fixture(scope="module")
def dive():
    return simulate_dive(load_scenario("downlooking_shallow"), seed=2)


@pytest.fixture()
def truth_file(dive, tmp_path):
    path = tmp_path / "truth.nc"
    write_truth_netcdf(dive.truth, path, scenario=dive.scenario)
    return path


def test_round_trip_is_exact_and_the_field_survives(dive, truth_file):
    back = read_truth_netcdf(truth_file)
    for name in TRUTH_ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(dive.truth, name), name)
    for name in DiveTruth.scalar_names():
        assert getattr(back, name) == getattr(dive.truth, name), name
    z = np.linspace(0, 150, 31)
    t = dive.truth.time_s[::500][:, None]
    for a, b in zip(back.ocean_velocity(z, t), dive.truth.ocean_velocity(z, t)):
        np.testing.assert_array_equal(a, b)


def test_cf_attributes(truth_file):
    with netCDF4.Dataset(truth_file) as ds:
        assert ds.Conventions == "CF-1.8"
        assert "downlooking_shallow" in ds.scenario_settings
        for name, (_units, _) in TRUTH_ARRAYS.items():
            var = ds.variables[name]
            assert var.units and var.long_name, name
        assert ds["time_s"].standard_name == "time"
        assert ds["time_s"].units == "seconds since 1970-01-01T00:00:00Z"
        assert ds["depth_m"].positive == "down"
        assert ds["descent_velocity_east_m_s"].standard_name == "eastward_sea_water_velocity"
        assert ds["datum_latitude_deg"].units == "degrees_north"


def test_reader_errors(truth_file, tmp_path):
    with pytest.raises(DataFileError, match="not found") as info:
        read_truth_netcdf(tmp_path / "absent.nc")
    assert info.value.path.endswith("absent.nc")
    junk = tmp_path / "junk.nc"
    junk.write_bytes(b"not a netCDF file at all")
    with pytest.raises(DataFileError, match="not a readable netCDF"):
        read_truth_netcdf(junk)
    truncated = tmp_path / "truncated.nc"
    truncated.write_bytes(truth_file.read_bytes()[:2000])
    with pytest.raises(DataFileError, match="truncated.nc"):
        read_truth_netcdf(truncated)
    other = tmp_path / "other.nc"
    with netCDF4.Dataset(other, "w") as ds:
        ds.createDimension("x", 2)
        ds.createVariable("time_s", "f8", ("x",))[:] = [1.0, 2.0]
    with pytest.raises(DataFileError, match="missing variable 'east_m'"):
        read_truth_netcdf(other)


def test_reader_rejects_missing_field_attribute(truth_file):
    with netCDF4.Dataset(truth_file, "a") as ds:
        ds["current_field"].delncattr("slow_period_s")
    with pytest.raises(DataFileError, match="current field"):
        read_truth_netcdf(truth_file)


def test_writer_error_names_path(dive, tmp_path):
    with pytest.raises(DataFileError, match="cannot create") as info:
        write_truth_netcdf(dive.truth, tmp_path / "no" / "such" / "dir.nc")
    assert "dir.nc" in info.value.path


def test_truth_rejects_inconsistent_shapes(dive):
    import dataclasses

    from glider_adcp_nav.errors import ValidationError

    with pytest.raises(ValidationError, match="DiveTruth.east_m"):
        dataclasses.replace(dive.truth, east_m=dive.truth.east_m[:-1])
    with pytest.raises(ValidationError, match="DiveTruth.ascent_time_s"):
        dataclasses.replace(dive.truth, ascent_time_s=dive.truth.ascent_time_s[:3])
    with pytest.raises(ValidationError, match="adcp_noise_up_m_s"):
        dataclasses.replace(dive.truth, adcp_noise_up_m_s=dive.truth.adcp_noise_up_m_s[1:])
    with pytest.raises(ValidationError, match="CurrentField"):
        dataclasses.replace(dive.truth, current_field=None)


def test_inconsistent_truth_file_is_a_data_file_error(truth_file):
    with netCDF4.Dataset(truth_file, "a") as ds:
        ds.createDimension("other", 3)
        ds.renameVariable("east_m", "east_m_old")
        ds.createVariable("east_m", "f8", ("other",))[:] = [1.0, 2.0, 3.0]
    with pytest.raises(DataFileError, match="inconsistent truth file"):
        read_truth_netcdf(truth_file)
