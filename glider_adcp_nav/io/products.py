"""Products of the post-dive estimators: a CF-1.8 netCDF file and a summary JSON.

netCDF layout (`write_solution_netcdf`), NaN = _FillValue:

- dimensions ``profile`` (1 for the single-profile method, 2 = descent, ascent),
  ``depth``, ``time``;
- profile variables: ``depth`` (m, positive down), ``profile`` (0 descent, 1 ascent; 0 =
  descent and ascent combined for the single profile, see its flag_meanings), ``u``,
  ``v`` (profile x depth, eastward/northward sea water velocity, m s-1), ``u_std``,
  ``v_std`` (one-sigma), ``observation_count``;
- track variables on ``time`` (s since 1970-01-01 UTC): ``glider_depth`` (m), ``east``,
  ``north`` (m from the datum, the pre-dive GPS fix), ``east_std``, ``north_std``,
  ``latitude``, ``longitude``, ``u_otg``, ``v_otg`` (over-ground glider velocity),
  ``u_ttw``, ``v_ttw`` (through-the-water glider velocity);
- global attributes: Conventions, title, method, status, package_version, datum,
  ttw_scale, ttw_heading_offset_rad, adcp_residual_rms_m_s, n_ensembles,
  n_observations, solve_seconds, ``setting_<name>`` for every estimator setting and
  ``diagnostic_<name>`` for every diagnostic.

`read_solution_netcdf` reads such a file back into a `DiveSolution`. The summary
(`solution_summary`, `write_summary_json`) holds method, n_ensembles, n_observations,
solve_seconds, adcp_residual_rms_m_s, ttw_scale, status and, with a truth, the profile
and position RMSE and coverage (`glider_adcp_nav.estimators.skill`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import DataFileError
from ..estimators.result import DiveSolution, SolutionStatus, Track
from ..geodesy import LocalTangentPlane
from ..types import CurrentProfile

_FILL = np.nan

#: Track variable -> (Track attribute, units, standard_name or None, long_name).
_TRACK_VARS = {
    "glider_depth": ("glider_depth_m", "m", "depth", "glider depth (positive down)"),
    "east": ("east_m", "m", None, "glider position east of the datum (pre-dive GPS fix)"),
    "north": ("north_m", "m", None, "glider position north of the datum (pre-dive GPS fix)"),
    "east_std": ("east_std_m", "m", None, "one-sigma uncertainty of east"),
    "north_std": ("north_std_m", "m", None, "one-sigma uncertainty of north"),
    "u_otg": ("velocity_otg_east_m_s", "m s-1", None,
              "eastward glider velocity over the ground"),
    "v_otg": ("velocity_otg_north_m_s", "m s-1", None,
              "northward glider velocity over the ground"),
    "u_ttw": ("velocity_ttw_east_m_s", "m s-1", None,
              "eastward glider velocity through the water"),
    "v_ttw": ("velocity_ttw_north_m_s", "m s-1", None,
              "northward glider velocity through the water"),
}

_PROFILE_CODES = {"descent": 0, "ascent": 1, "combined": 0}


def _attr_value(value):
    """netCDF-storable form of a setting value (bools as 0/1 ints, None as '')."""
    if isinstance(value, bool):
        return np.int8(value)
    if value is None:
        return ""
    if isinstance(value, (int, float, str, np.integer, np.floating)):
        return value
    return json.dumps(value)


def write_solution_netcdf(solution: DiveSolution, path, *, source: str = "") -> None:
    """Write `solution` as CF-1.8 netCDF (module docstring). Raises DataFileError."""
    import netCDF4

    path = Path(path)
    profiles = solution.profiles
    depth = profiles[0].depth_m
    for p in profiles[1:]:
        if p.depth_m.shape != depth.shape or not np.allclose(p.depth_m, depth):
            raise ValueError("all profiles of a solution must share one depth grid")
    track = solution.track
    try:
        ds = netCDF4.Dataset(path, "w", format="NETCDF4")
    except OSError as exc:
        raise DataFileError(path, f"cannot create the product file: {exc}") from exc
    try:
        ds.createDimension("profile", len(profiles))
        ds.createDimension("depth", depth.size)
        ds.createDimension("time", track.time_s.size)

        v = ds.createVariable("depth", "f8", ("depth",))
        v.units, v.standard_name, v.positive, v.axis = "m", "depth", "down", "Z"
        v.long_name = "depth of the profile node"
        v[:] = depth

        v = ds.createVariable("profile", "i1", ("profile",))
        v.long_name = "profile index"
        if len(profiles) == 1:
            v.flag_values = np.array([0], dtype=np.int8)
            v.flag_meanings = "descent_and_ascent_combined"
        else:
            v.flag_values = np.array([0, 1], dtype=np.int8)
            v.flag_meanings = "descent ascent"
        v[:] = [_PROFILE_CODES[p.label] for p in profiles]

        for name, attr, std_name, long_name in (
                ("u", "velocity_east_m_s", "eastward_sea_water_velocity",
                 "eastward ocean current"),
                ("v", "velocity_north_m_s", "northward_sea_water_velocity",
                 "northward ocean current"),
                ("u_std", "std_east_m_s", "eastward_sea_water_velocity standard_error",
                 "one-sigma uncertainty of u"),
                ("v_std", "std_north_m_s", "northward_sea_water_velocity standard_error",
                 "one-sigma uncertainty of v")):
            var = ds.createVariable(name, "f8", ("profile", "depth"), fill_value=_FILL)
            var.units, var.standard_name, var.long_name = "m s-1", std_name, long_name
            var.coordinates = "depth profile"
            if name in ("u", "v"):
                var.ancillary_variables = f"{name}_std observation_count"
            var[:] = np.vstack([getattr(p, attr) for p in profiles])
        var = ds.createVariable("observation_count", "i4", ("profile", "depth"))
        var.long_name = "ADCP cell observations nearest to the node"
        var.units = "1"
        var[:] = np.vstack([p.observation_count for p in profiles])
        var = ds.createVariable("profile_time", "f8", ("profile",))
        var.units = "seconds since 1970-01-01 00:00:00 UTC"
        var.long_name = "time of the newest ensemble used by the profile"
        var[:] = [p.time_s for p in profiles]

        var = ds.createVariable("time", "f8", ("time",))
        var.units = "seconds since 1970-01-01 00:00:00 UTC"
        var.standard_name, var.calendar, var.axis = "time", "standard", "T"
        var.long_name = "time of the estimator's node"
        var[:] = track.time_s
        for name, (attr, units, std_name, long_name) in _TRACK_VARS.items():
            var = ds.createVariable(name, "f8", ("time",), fill_value=_FILL)
            var.units, var.long_name = units, long_name
            if std_name:
                var.standard_name = std_name
            if name == "glider_depth":
                var.positive = "down"
            var[:] = getattr(track, attr)
        lat, lon = _geodetic(solution)
        var = ds.createVariable("latitude", "f8", ("time",), fill_value=_FILL)
        var.units, var.standard_name = "degrees_north", "latitude"
        var[:] = lat
        var = ds.createVariable("longitude", "f8", ("time",), fill_value=_FILL)
        var.units, var.standard_name = "degrees_east", "longitude"
        var[:] = lon

        ds.Conventions = "CF-1.8"
        ds.title = f"glider_adcp_nav {solution.method}: ocean current profile(s) and track"
        ds.source = source or "glider_adcp_nav"
        ds.method = solution.method
        ds.status = solution.status.value
        ds.package_version = __version__
        ds.profile_labels = " ".join(p.label for p in profiles)
        for name in ("datum_latitude_deg", "datum_longitude_deg", "ttw_scale",
                     "ttw_heading_offset_rad", "adcp_residual_rms_m_s", "solve_seconds"):
            ds.setncattr(name, float(getattr(solution, name)))
        ds.n_ensembles = int(solution.n_ensembles)
        ds.n_observations = int(solution.n_observations)
        for key, value in solution.settings.items():
            ds.setncattr(f"setting_{key}", _attr_value(value))
        for key, value in solution.diagnostics.items():
            ds.setncattr(f"diagnostic_{key}", float(value))
    finally:
        ds.close()


def _geodetic(solution: DiveSolution):
    lat0, lon0 = solution.datum_latitude_deg, solution.datum_longitude_deg
    n = solution.track.time_s.size
    if not (math.isfinite(lat0) and math.isfinite(lon0)):
        return np.full(n, math.nan), np.full(n, math.nan)
    plane = LocalTangentPlane(lat0, lon0)
    return plane.to_geodetic(solution.track.east_m, solution.track.north_m)


def read_solution_netcdf(path) -> DiveSolution:
    """Read a product written by `write_solution_netcdf`. Raises DataFileError."""
    import netCDF4

    path = Path(path)
    try:
        ds = netCDF4.Dataset(path, "r")
    except OSError as exc:
        raise DataFileError(path, f"cannot open the product file: {exc}") from exc
    try:
        def arr(name):
            if name not in ds.variables:
                raise DataFileError(path, f"missing variable {name!r}")
            return np.ma.filled(ds.variables[name][:].astype(float), np.nan)

        def attr(name):
            if name not in ds.ncattrs():
                raise DataFileError(path, f"missing global attribute {name!r}")
            return ds.getncattr(name)

        labels = str(attr("profile_labels")).split()
        depth = arr("depth")
        u, v, us, vs = arr("u"), arr("v"), arr("u_std"), arr("v_std")
        count = arr("observation_count").astype(np.int64)
        ptime = arr("profile_time")
        profiles = tuple(CurrentProfile(time_s=ptime[i], depth_m=depth,
                                        velocity_east_m_s=u[i], velocity_north_m_s=v[i],
                                        std_east_m_s=us[i], std_north_m_s=vs[i],
                                        observation_count=count[i], label=label)
                         for i, label in enumerate(labels))
        track = Track(time_s=arr("time"),
                      **{a: arr(name) for name, (a, *_rest) in _TRACK_VARS.items()})
        settings = {k[len("setting_"):]: _from_attr(ds.getncattr(k))
                    for k in ds.ncattrs() if k.startswith("setting_")}
        diagnostics = {k[len("diagnostic_"):]: float(ds.getncattr(k))
                       for k in ds.ncattrs() if k.startswith("diagnostic_")}
        return DiveSolution(
            method=str(attr("method")), profiles=profiles, track=track,
            datum_latitude_deg=float(attr("datum_latitude_deg")),
            datum_longitude_deg=float(attr("datum_longitude_deg")),
            ttw_scale=float(attr("ttw_scale")),
            ttw_heading_offset_rad=float(attr("ttw_heading_offset_rad")),
            adcp_residual_rms_m_s=float(attr("adcp_residual_rms_m_s")),
            n_ensembles=int(attr("n_ensembles")), n_observations=int(attr("n_observations")),
            solve_seconds=float(attr("solve_seconds")),
            status=SolutionStatus(str(attr("status"))), settings=settings,
            diagnostics=diagnostics)
    except (KeyError, ValueError, IndexError) as exc:
        raise DataFileError(path, f"not a glider_adcp_nav product: {exc}") from exc
    finally:
        ds.close()


def _from_attr(value):
    if isinstance(value, np.generic):
        return value.item()
    return value


def solution_summary(solution: DiveSolution, truth=None) -> dict:
    """The summary dict (module docstring); `truth` a DiveTruth or None."""
    summary = {
        "method": solution.method,
        "status": solution.status.value,
        "n_ensembles": int(solution.n_ensembles),
        "n_observations": int(solution.n_observations),
        "solve_seconds": float(solution.solve_seconds),
        "adcp_residual_rms_m_s": _json_float(solution.adcp_residual_rms_m_s),
        "ttw_scale": _json_float(solution.ttw_scale),
        "ttw_heading_offset_rad": _json_float(solution.ttw_heading_offset_rad),
        "profiles": [p.label for p in solution.profiles],
        "package_version": __version__,
    }
    if truth is not None:
        from ..estimators.skill import solution_skill

        summary.update({k: _json_float(v) for k, v in solution_skill(solution, truth).items()})
        summary["true_ttw_scale"] = float(truth.ttw_scale)
    return summary


def _json_float(x):
    x = float(x)
    return x if math.isfinite(x) else None


def write_summary_json(summary: dict, path) -> None:
    path = Path(path)
    try:
        path.write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
    except OSError as exc:
        raise DataFileError(path, f"cannot write the summary: {exc}") from exc
