"""Ground truth of a simulated dive <-> netCDF-4 (CF-1.8), with netCDF4.

Layout: dimensions ``time`` (truth grid), ``profile_depth``, ``ensemble`` and ``cell``
(the recorded ADCP ensembles, for the drawn noise) and ``finestructure_component``.
Every `DiveTruth` array is a variable of the same name with ``units``, ``long_name`` and,
where CF defines one, ``standard_name``; the scalars (datum, times, ``ttw_scale``...)
are scalar variables; the current field u_o(z, t) is the attributes of the scalar
variable ``current_field`` plus its ``finestructure_*`` arrays, so `read_truth_netcdf`
returns a `DiveTruth` whose `ocean_velocity` is the simulated field itself.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import DataFileError
from ..simulation.current_field import CurrentField
from ..simulation.ground_truth import (
    ENSEMBLE_ARRAYS,
    PROFILE_ARRAYS,
    TIME_ARRAYS,
    TRUTH_ARRAYS,
    DiveTruth,
)

_TIME_UNITS = "seconds since 1970-01-01T00:00:00Z"

_DIMS = {name: ("time",) for name in TIME_ARRAYS}
_DIMS.update({name: ("profile_depth",) for name in PROFILE_ARRAYS})
_DIMS["ensemble_time_s"] = ("ensemble",)
_DIMS.update({name: ("ensemble", "cell") for name in ENSEMBLE_ARRAYS[1:]})

_STANDARD_NAMES = {
    "time_s": "time", "depth_m": "depth", "profile_depth_m": "depth",
    "pitch_rad": "platform_pitch", "roll_rad": "platform_roll",
    "descent_velocity_east_m_s": "eastward_sea_water_velocity",
    "descent_velocity_north_m_s": "northward_sea_water_velocity",
    "ascent_velocity_east_m_s": "eastward_sea_water_velocity",
    "ascent_velocity_north_m_s": "northward_sea_water_velocity",
    "ensemble_time_s": "time", "descent_time_s": "time", "ascent_time_s": "time",
}

#: scalar variables: name -> (units, long_name, standard_name or None)
_SCALARS = {
    "datum_latitude_deg": ("degrees_north", "true latitude at the pre-dive GPS fix "
                           "(origin of east/north)", "latitude"),
    "datum_longitude_deg": ("degrees_east", "true longitude at the pre-dive GPS fix",
                            "longitude"),
    "submerge_time_s": (_TIME_UNITS, "time the glider leaves the surface", None),
    "bottom_time_s": (_TIME_UNITS, "time of the deepest point", None),
    "surface_time_s": (_TIME_UNITS, "time the glider is back at the surface", None),
    "ttw_scale": ("1", "true through-water speed / flight-model speed", None),
    "ttw_heading_offset_rad": ("rad", "flight-model TTW direction minus true "
                               "(ENU, counter-clockwise)", None),
    "adcp_rotation_rad": ("rad", "rotation applied to the ADCP velocities "
                          "(ENU, counter-clockwise)", None),
}


def write_truth_netcdf(truth: DiveTruth, path, *, scenario=None) -> None:
    """Write `truth` to a netCDF-4 file at `path` (overwritten). `scenario`, a
    DiveScenario, is stored as JSON in the global attribute ``scenario_settings``."""
    import netCDF4

    path = Path(path)
    try:
        ds = netCDF4.Dataset(path, "w", format="NETCDF4")
    except OSError as exc:
        raise DataFileError(path, f"cannot create truth file: {exc}") from exc
    try:
        ds.Conventions = "CF-1.8"
        ds.title = "Ground truth of a simulated Seaglider dive with an ADCP"
        ds.source = "glider_adcp_nav.simulation"
        # no wall-clock time in the file: the same truth gives the same bytes (golden files)
        ds.history = (f"simulated by glider_adcp_nav.simulation (scenario "
                      f"{truth.scenario_name!r}, seed {truth.seed}, dive {truth.dive_number})")
        ds.comment = ("east_m/north_m are metres from the datum (the true position at the "
                      "pre-dive GPS fix); over-ground velocity = ocean velocity at the "
                      "glider depth + through-water velocity; depth positive down")
        ds.featureType = "trajectory"
        ds.scenario_name = truth.scenario_name
        ds.seed = np.int64(truth.seed)
        ds.dive_number = np.int64(truth.dive_number)
        if scenario is not None:
            ds.scenario_settings = json.dumps(scenario.to_dict(), sort_keys=True)
        ds.createDimension("time", truth.time_s.size)
        ds.createDimension("profile_depth", truth.profile_depth_m.size)
        ds.createDimension("ensemble", truth.ensemble_time_s.size)
        ds.createDimension("cell", truth.adcp_noise_east_m_s.shape[1])
        ds.createDimension("finestructure_component",
                           truth.current_field.fine_wavenumber_rad_m.size)
        for name, (units, long_name) in TRUTH_ARRAYS.items():
            var = ds.createVariable(name, "f8", _DIMS[name], zlib=True, complevel=4)
            var.units = units
            var.long_name = long_name
            if name in _STANDARD_NAMES:
                var.standard_name = _STANDARD_NAMES[name]
            if units == _TIME_UNITS or name.endswith("time_s"):
                var.units, var.calendar = _TIME_UNITS, "standard"
            if name in ("depth_m", "profile_depth_m"):
                var.positive = "down"
            var[:] = getattr(truth, name)
        for name, (units, long_name, standard) in _SCALARS.items():
            var = ds.createVariable(name, "f8", ())
            var.units, var.long_name = units, long_name
            if standard:
                var.standard_name = standard
            var.assignValue(float(getattr(truth, name)))
        _write_field(ds, truth.current_field)
    finally:
        ds.close()


def _write_field(ds, field: CurrentField) -> None:
    var = ds.createVariable("current_field", "i4", ())
    var.long_name = "parameters of the true current field u_o(z, t)"
    var.comment = ("see glider_adcp_nav.simulation.current_field; angles in rad, speeds "
                   "m s-1, lengths m, times s")
    for name in CurrentField.SCALARS:
        var.setncattr(name, float(getattr(field, name)))
    var.setncattr("oscillation_barotropic", np.int32(field.oscillation_barotropic))
    var.assignValue(0)
    units = {"fine_wavenumber_rad_m": "rad m-1", "fine_amplitude_east_m_s": "m s-1",
             "fine_amplitude_north_m_s": "m s-1", "fine_phase_east_rad": "rad",
             "fine_phase_north_rad": "rad"}
    for name in CurrentField.ARRAYS:
        v = ds.createVariable("finestructure_" + name[len("fine_"):], "f8",
                              ("finestructure_component",))
        v.units = units[name]
        v.long_name = f"current field fine structure: {name}"
        v[:] = getattr(field, name)


def read_truth_netcdf(path) -> DiveTruth:
    """Read a file written by `write_truth_netcdf`; DataFileError names the path and the
    missing variable or attribute when the file is not such a file."""
    import netCDF4

    path = Path(path)
    if not path.is_file():
        raise DataFileError(path, "truth file not found")
    try:
        ds = netCDF4.Dataset(path, "r")
    except OSError as exc:
        raise DataFileError(path, f"not a readable netCDF file: {exc}") from exc
    try:
        ds.set_auto_mask(False)
        values = {}
        for name in list(TRUTH_ARRAYS) + list(_SCALARS):
            if name not in ds.variables:
                raise DataFileError(path, f"missing variable {name!r} (not a truth file?)")
            a = np.asarray(ds.variables[name][...], dtype=float)
            values[name] = float(a) if name in _SCALARS else a
        if "current_field" not in ds.variables:
            raise DataFileError(path, "missing variable 'current_field'")
        fv = ds.variables["current_field"]
        field = {}
        try:
            for name in CurrentField.SCALARS:
                field[name] = float(fv.getncattr(name))
            field["oscillation_barotropic"] = bool(fv.getncattr("oscillation_barotropic"))
            for name in CurrentField.ARRAYS:
                field[name] = np.asarray(
                    ds.variables["finestructure_" + name[len("fine_"):]][...], dtype=float)
            scenario_name = str(ds.getncattr("scenario_name"))
            seed = int(ds.getncattr("seed"))
            dive_number = int(ds.getncattr("dive_number"))
        except (AttributeError, KeyError) as exc:
            raise DataFileError(path, f"incomplete current field or attributes: {exc}") \
                from exc
    finally:
        ds.close()
    try:
        return DiveTruth(current_field=CurrentField.from_dict(field),
                         scenario_name=scenario_name, seed=seed, dive_number=dive_number,
                         **values)
    except ValueError as exc:  # ValidationError: inconsistent shapes
        raise DataFileError(path, f"inconsistent truth file: {exc}") from exc
