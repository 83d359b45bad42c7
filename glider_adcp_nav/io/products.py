"""Products of the post-dive estimators: CF-1.8 + ACDD-1.3 netCDF files and summaries.

- `write_solution_netcdf`: one dive (``featureType = "profile"``): dimensions
  ``profile`` (1 combined, or 2 = descent, ascent), ``depth``, ``time``; ``u``, ``v``,
  ``u_std``, ``v_std``, ``observation_count`` (profile x depth) with the coordinates
  ``profile_time``, ``profile_latitude``, ``profile_longitude`` and ``depth``; the track
  on ``time`` with ``latitude``, ``longitude``; global attributes naming the platform,
  dive, coverage, history, the estimator settings (``setting_*``), diagnostics
  (``diagnostic_*``), the reader's choices and rejections (``rejected_*``).
- `read_solution_netcdf` reads one back into a `DiveSolution`; `read_product_summary`
  gives its mission-summary fields.
- `write_mission_netcdf`: every dive's profiles of a mission on one depth grid.
- `solution_summary`, `write_summary_json`: the one-dive summary (with a truth, the
  profile and position RMSE and coverage, `glider_adcp_nav.estimators.skill`).
Layout and attributes: docs/seaglider.md ("A mission in one command").
"""

from __future__ import annotations

import json
import math
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import DataFileError
from ..estimators.result import DiveSolution, SolutionStatus, Track
from ..geodesy import LocalTangentPlane
from ..types import CurrentProfile, iso_utc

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


def write_solution_netcdf(solution: DiveSolution, path, *, source: str = "",
                          dive_metadata=None, rejected=None, history: str = "",
                          extra_attributes=None, processing_settings: str = "",
                          tuned_settings: str = "") -> None:
    """Write `solution` as CF-1.8 + ACDD-1.3 netCDF (module docstring).

    `dive_metadata`: the dive record's metadata (glider, dive, ADCP orientation and its
    source, magnetic variation); `rejected`: the reader's rejection Counter; `history`:
    the command line; `extra_attributes`: further figures ({name: float}, e.g. the
    dive-averaged current ``dac_east_m_s``); `processing_settings`: JSON of everything
    the product was made with (``processing_settings``: `batch.processing_settings`);
    `tuned_settings`: JSON of the settings `--tune` chose (they are the ``setting_*``
    attributes; processing_settings holds what was asked for). Raises DataFileError."""
    import netCDF4

    path = Path(path)
    meta = dict(dive_metadata or {})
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
        _depth_variable(ds, depth)
        v = ds.createVariable("profile", "i1", ("profile",))
        v.long_name = "profile leg (0 descent, 1 ascent; 0 for the combined profile)"
        v.cf_role = "profile_id"
        v.units = "1"
        v[:] = [_PROFILE_CODES[p.label] for p in profiles]
        v = ds.createVariable("profile_leg", "i1", ("profile",))
        v.long_name = "which part of the dive the profile describes"
        if len(profiles) == 1:
            v.flag_values = np.array([0], dtype=np.int8)
            v.flag_meanings = "descent_and_ascent_combined"
        else:
            v.flag_values = np.array([0, 1], dtype=np.int8)
            v.flag_meanings = "descent ascent"
        v[:] = [_PROFILE_CODES[p.label] for p in profiles]
        lat, lon = _geodetic(solution)
        ptime = np.array([p.time_s for p in profiles], float)
        plat = np.interp(ptime, track.time_s, lat) if track.time_s.size else ptime * np.nan
        plon = np.interp(ptime, track.time_s, lon) if track.time_s.size else ptime * np.nan
        _profile_coordinates(ds, ("profile",), ptime, plat, plon,
                             "time of the newest ensemble used by the profile (one "
                             "without any: the dive's newest ensemble)")
        for name, attr, std_name, long_name in _PROFILE_VARS:
            var = ds.createVariable(name, "f8", ("profile", "depth"), fill_value=_FILL)
            var.units, var.long_name = "m s-1", long_name
            var.standard_name = std_name
            var.coordinates = _PROFILE_COORDINATES
            if name in ("u", "v"):
                var.ancillary_variables = f"{name}_std observation_count"
            var[:] = np.vstack([getattr(p, attr) for p in profiles])
        var = ds.createVariable("observation_count", "i4", ("profile", "depth"))
        var.long_name = ("ADCP cell observations nearest to the node"
                         if solution.method.startswith("inverse") else
                         "ADCP cell observations interpolated onto the node (a cell "
                         "counts for both nodes around it)")
        var.units = "1"
        var.coordinates = _PROFILE_COORDINATES
        var[:] = np.vstack([p.observation_count for p in profiles])

        var = ds.createVariable("time", "f8", ("time",))
        var.units = _TIME_UNITS
        var.standard_name, var.calendar, var.axis = "time", "standard", "T"
        var.long_name = "time of the estimator's track node"
        var[:] = track.time_s
        for name, (attr, units, std_name, long_name) in _TRACK_VARS.items():
            var = ds.createVariable(name, "f8", ("time",), fill_value=_FILL)
            var.units, var.long_name = units, long_name
            var.coordinates = "time latitude longitude"
            if std_name:
                var.standard_name = std_name
            var[:] = getattr(track, attr)
        var = ds.createVariable("latitude", "f8", ("time",), fill_value=_FILL)
        var.units, var.standard_name = "degrees_north", "latitude"
        var.long_name = "glider latitude along the track"
        var[:] = lat
        var = ds.createVariable("longitude", "f8", ("time",), fill_value=_FILL)
        var.units, var.standard_name = "degrees_east", "longitude"
        var.long_name = "glider longitude along the track"
        var[:] = lon

        _global_attributes(ds, solution, meta, source, history, ptime, plat, plon, depth,
                           lat, lon)
        for key, value in sorted((rejected or {}).items()):
            ds.setncattr(f"rejected_{_attr_name(key)}", int(value))
        for key, value in (extra_attributes or {}).items():
            if value is not None and math.isfinite(float(value)):
                ds.setncattr(_attr_name(key), float(value))
        if processing_settings:
            ds.processing_settings = processing_settings
        if tuned_settings:
            ds.tuned_settings = tuned_settings
    finally:
        ds.close()


_TIME_UNITS = "seconds since 1970-01-01 00:00:00 UTC"
_PROFILE_COORDINATES = "profile_time profile_latitude profile_longitude depth"

#: Profile variable -> (CurrentProfile attribute, standard_name, long_name).
_PROFILE_VARS = (
    ("u", "velocity_east_m_s", "eastward_sea_water_velocity", "eastward ocean current"),
    ("v", "velocity_north_m_s", "northward_sea_water_velocity", "northward ocean current"),
    ("u_std", "std_east_m_s", "eastward_sea_water_velocity standard_error",
     "one-sigma uncertainty of u"),
    ("v_std", "std_north_m_s", "northward_sea_water_velocity standard_error",
     "one-sigma uncertainty of v"))


def _attr_name(key: str) -> str:
    return "".join(c if c.isalnum() or c == "_" else "_" for c in str(key))


def _depth_variable(ds, depth) -> None:
    v = ds.createVariable("depth", "f8", ("depth",))
    v.units, v.standard_name, v.positive, v.axis = "m", "depth", "down", "Z"
    v.long_name = "depth of the profile node"
    v[:] = depth


def _profile_coordinates(ds, dims, ptime, plat, plon, time_long_name) -> None:
    var = ds.createVariable("profile_time", "f8", dims, fill_value=_FILL)
    var.units, var.standard_name, var.calendar = _TIME_UNITS, "time", "standard"
    var.long_name = time_long_name
    var[:] = ptime
    var = ds.createVariable("profile_latitude", "f8", dims, fill_value=_FILL)
    var.units, var.standard_name = "degrees_north", "latitude"
    var.long_name = "glider latitude at profile_time"
    var[:] = plat
    var = ds.createVariable("profile_longitude", "f8", dims, fill_value=_FILL)
    var.units, var.standard_name = "degrees_east", "longitude"
    var.long_name = "glider longitude at profile_time"
    var[:] = plon


def _finite_range(*arrays):
    values = np.concatenate([np.ravel(np.asarray(a, float)) for a in arrays])
    values = values[np.isfinite(values)]
    return (float(values.min()), float(values.max())) if values.size else (math.nan,
                                                                           math.nan)


def _coverage_attributes(ds, times, lats, lons, depths) -> None:
    """ACDD time and geospatial coverage (attributes left out where unknown)."""
    t0, t1 = _finite_range(*times)
    if math.isfinite(t0):
        ds.time_coverage_start, ds.time_coverage_end = iso_utc(t0), iso_utc(t1)
    for name, values, units in (("lat", lats, "degrees_north"),
                                ("lon", lons, "degrees_east")):
        lo, hi = _finite_range(*values)
        if math.isfinite(lo):
            ds.setncattr(f"geospatial_{name}_min", lo)
            ds.setncattr(f"geospatial_{name}_max", hi)
            ds.setncattr(f"geospatial_{name}_units", units)
    lo, hi = _finite_range(*depths)
    if math.isfinite(lo):
        ds.geospatial_vertical_min, ds.geospatial_vertical_max = lo, hi
        ds.geospatial_vertical_units, ds.geospatial_vertical_positive = "m", "down"


def _common_attributes(ds, meta, history: str) -> None:
    """The attributes a dive product and a mission file share (CF, ACDD, platform)."""
    from datetime import datetime, timezone

    now = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    ds.Conventions = "CF-1.8, ACDD-1.3"
    ds.featureType = "profile"
    ds.date_created = now
    ds.history = f"{now} {history or 'glider_adcp_nav'}"
    ds.software_version = f"glider_adcp_nav {__version__}"
    ds.package_version = __version__
    ds.platform = "underwater glider"
    glider = str(meta.get("glider", ""))
    ds.glider_id = glider
    ds.platform_id = str(meta.get("platform_id", "")) or (f"SG{glider}" if glider else "")
    ds.keywords = "ocean currents, ADCP, underwater glider, Doppler-aided navigation"
    ds.standard_name_vocabulary = "CF Standard Name Table v84"


def _global_attributes(ds, solution, meta, source, history, ptime, plat, plon, depth,
                       lat, lon) -> None:
    _common_attributes(ds, meta, history)
    dive = str(meta.get("dive", meta.get("dive_number", "")))
    glider = str(meta.get("glider", ""))
    who = f"glider {glider} dive {dive}" if glider or dive else "one dive"
    ds.title = (f"Ocean current profile(s) and track of {who} "
                f"(glider_adcp_nav {solution.method})")
    ds.summary = ("Absolute ocean velocity profiles (descent/ascent or combined) and the "
                  "glider's underwater track estimated from ADCP cells, attitude, depth, "
                  "the flight model's through-the-water velocity and surface GPS fixes "
                  f"by the {solution.method} estimator of glider_adcp_nav.")
    ds.source = source or "glider_adcp_nav"
    ds.dive_number = dive
    for key in ("adcp_orientation", "adcp_orientation_source", "magnetic_variation_deg",
                "magnetic_variation_source", "heading_reference", "source_file", "mission",
                "project", "scenario", "seed"):
        if key in meta:
            ds.setncattr(key, str(meta[key]))
    # the vertical coverage: the bins some profile resolves and the glider's depths (a
    # pressure reading a few cm above the surface is the surface)
    resolved = np.zeros(np.shape(depth), bool)
    for p in solution.profiles:
        resolved |= np.isfinite(np.asarray(p.velocity_east_m_s, float))
    _coverage_attributes(ds, (ptime, solution.track.time_s), (plat, lat), (plon, lon),
                         (np.asarray(depth)[resolved],
                          np.maximum(solution.track.glider_depth_m, 0.0)))
    ds.method = solution.method
    ds.status = solution.status.value
    ds.profile_labels = " ".join(p.label for p in solution.profiles)
    for name in ("datum_latitude_deg", "datum_longitude_deg", "ttw_scale",
                 "ttw_heading_offset_rad", "adcp_residual_rms_m_s", "solve_seconds"):
        ds.setncattr(name, float(getattr(solution, name)))
    ds.datum = "pre-dive GPS fix (east/north origin)"
    ds.n_ensembles = int(solution.n_ensembles)
    ds.n_observations = int(solution.n_observations)
    for key, value in solution.settings.items():
        ds.setncattr(f"setting_{key}", _attr_value(value))
    for key, value in solution.diagnostics.items():
        ds.setncattr(f"diagnostic_{key}", float(value))


def _geodetic(solution: DiveSolution):
    lat0, lon0 = solution.datum_latitude_deg, solution.datum_longitude_deg
    n = solution.track.time_s.size
    if not (math.isfinite(lat0) and math.isfinite(lon0)):
        return np.full(n, math.nan), np.full(n, math.nan)
    plane = LocalTangentPlane(lat0, lon0)
    return plane.to_geodetic(solution.track.east_m, solution.track.north_m)


@contextmanager
def _open_product(path):
    """(dataset, arr) of a product file: arr(name) its variable as floats, NaN for
    fill; DataFileError naming the path when it cannot be opened or lacks a variable."""
    import netCDF4

    path = Path(path)
    try:
        ds = netCDF4.Dataset(path, "r")
    except OSError as exc:
        raise DataFileError(path, f"cannot open the product file: {exc}") from exc

    def arr(name):
        if name not in ds.variables:
            raise DataFileError(path, f"not a glider_adcp_nav product: no variable {name!r}")
        return np.ma.filled(ds.variables[name][:].astype(float), np.nan)

    try:
        yield ds, arr
    finally:
        ds.close()


def read_solution_netcdf(path) -> DiveSolution:
    """Read a product written by `write_solution_netcdf`. Raises DataFileError."""
    path = Path(path)
    try:
        with _open_product(path) as (ds, arr):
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


#: Product attributes a mission summary row takes back (`read_product_summary`).
_SUMMARY_ATTRIBUTES = {"status": "status", "method": "method", "glider": "glider_id",
                       "dive": "dive_number", "orientation": "adcp_orientation",
                       "orientation_source": "adcp_orientation_source",
                       "n_ensembles": "n_ensembles", "n_observations": "n_observations",
                       "ttw_scale": "ttw_scale",
                       "adcp_residual_rms_m_s": "adcp_residual_rms_m_s",
                       "solve_seconds": "solve_seconds", "latitude_deg": "datum_latitude_deg",
                       "longitude_deg": "datum_longitude_deg",
                       "start_time": "time_coverage_start",
                       "dac_east_m_s": "dac_east_m_s", "dac_north_m_s": "dac_north_m_s",
                       "estimated_dac_east_m_s": "estimated_dac_east_m_s",
                       "estimated_dac_north_m_s": "estimated_dac_north_m_s",
                       "basestation_dac_east_m_s": "basestation_dac_east_m_s",
                       "basestation_dac_north_m_s": "basestation_dac_north_m_s",
                       "processing_settings": "processing_settings",
                       "tuned_settings": "tuned_settings",
                       "tuned_cv_adcp_rms_m_s": "tuned_cv_adcp_rms_m_s"}


def read_product_summary(path) -> dict:
    """The mission-summary fields of a dive product (see `glider_adcp_nav.batch`):
    its attributes plus ``rejected``/``rejected_total`` from the ``rejected_*`` ones."""
    path = Path(path)
    with _open_product(path) as (ds, _arr):
        attrs = {k: _from_attr(ds.getncattr(k)) for k in ds.ncattrs()}
    if "method" not in attrs:
        raise DataFileError(path, "not a glider_adcp_nav product (no method attribute)")
    row = {key: attrs[name] for key, name in _SUMMARY_ATTRIBUTES.items() if name in attrs}
    rejected = {k[len("rejected_"):]: int(v) for k, v in attrs.items()
                if k.startswith("rejected_")}
    row["rejected_total"] = sum(rejected.values())
    row["rejected"] = "; ".join(f"{k} {v}" for k, v in sorted(rejected.items()))
    return row


def write_mission_netcdf(products, path, *, history: str = "") -> int:
    """One CF-1.8/ACDD file of a mission from its dive products (paths, or what
    `read_product_arrays` read of them), in time order:
    every dive's profiles on one depth grid (``profile`` x ``depth``: u, v, u_std,
    v_std, with profile_time/latitude/longitude), and per profile its dive's input,
    dive number, leg, DAC from the GPS fixes, TTW scale, ADCP residual, status and
    rejection count. Returns the number of profiles. Raises DataFileError."""
    import netCDF4

    path = Path(path)
    dives = [p if isinstance(p, dict) else read_product_arrays(p) for p in products]
    dives = [d for d in dives if d["u"].size]
    if not dives:
        raise DataFileError(path, "no dive product to gather into a mission file")
    dives.sort(key=lambda d: np.nanmin(d["profile_time"]) if np.isfinite(
        d["profile_time"]).any() else math.inf)
    depth = np.unique(np.round(np.concatenate([d["depth"] for d in dives]), 6))
    n = sum(d["u"].shape[0] for d in dives)
    grid = {name: np.full((n, depth.size), np.nan) for name in ("u", "v", "u_std", "v_std")}
    per_profile: dict[str, list] = {k: [] for k in (
        "profile_time", "profile_latitude", "profile_longitude", "leg", "dive_index",
        "ttw_scale", "adcp_residual_rms_m_s", "dac_east", "dac_north", "rejected_total",
        "n_ensembles")}
    row = 0
    for k, d in enumerate(dives):
        cols = np.searchsorted(depth, np.round(d["depth"], 6))
        for i in range(d["u"].shape[0]):
            for name in grid:
                grid[name][row, cols] = d[name][i]
            for name in ("profile_time", "profile_latitude", "profile_longitude", "leg"):
                per_profile[name].append(d[name][i])
            per_profile["dive_index"].append(k)
            for name in ("ttw_scale", "adcp_residual_rms_m_s", "dac_east", "dac_north",
                         "rejected_total", "n_ensembles"):
                per_profile[name].append(d[name])
            row += 1
    try:
        ds = netCDF4.Dataset(path, "w", format="NETCDF4")
    except OSError as exc:
        raise DataFileError(path, f"cannot create the mission file: {exc}") from exc
    try:
        ds.createDimension("profile", n)
        ds.createDimension("depth", depth.size)
        ds.createDimension("dive", len(dives))
        _depth_variable(ds, depth)
        v = ds.createVariable("profile", "i4", ("profile",))
        v.long_name, v.cf_role, v.units = "profile number in the mission", "profile_id", "1"
        v[:] = np.arange(n)
        _profile_coordinates(ds, ("profile",), np.array(per_profile["profile_time"]),
                             np.array(per_profile["profile_latitude"]),
                             np.array(per_profile["profile_longitude"]),
                             "time of the newest ensemble used by the profile (one "
                             "without any: the dive's newest ensemble)")
        for name, _attr, std_name, long_name in _PROFILE_VARS:
            var = ds.createVariable(name, "f8", ("profile", "depth"), fill_value=_FILL)
            var.units, var.standard_name, var.long_name = "m s-1", std_name, long_name
            var.coordinates = _PROFILE_COORDINATES
            var[:] = grid[name]
        var = ds.createVariable("profile_leg", "i1", ("profile",))
        var.long_name = "which part of the dive the profile describes"
        var.flag_values = np.array([0, 1, 2], dtype=np.int8)
        var.flag_meanings = "descent ascent descent_and_ascent_combined"
        var[:] = per_profile["leg"]
        var = ds.createVariable("dive_index", "i4", ("profile",))
        var.long_name, var.units = "index of the profile's dive on the dive dimension", "1"
        var[:] = per_profile["dive_index"]
        for name, units, long_name in (
                ("dac_east", "m s-1", "dive-averaged eastward current from the GPS fixes "
                                      "and the flight model"),
                ("dac_north", "m s-1", "dive-averaged northward current from the GPS fixes "
                                       "and the flight model"),
                ("ttw_scale", "1", "estimated scale of the flight model's TTW speed"),
                ("adcp_residual_rms_m_s", "m s-1", "RMS of the ADCP residuals of the fit"),
                ("rejected_total", "1", "input samples and ADCP cells the reader rejected"),
                ("n_ensembles", "1", "ADCP ensembles used")):
            var = ds.createVariable(name, "f8", ("profile",), fill_value=_FILL)
            var.units, var.long_name = units, long_name + " (of the profile's dive)"
            var.coordinates = "profile_time profile_latitude profile_longitude"
            var[:] = np.asarray(per_profile[name], float)
        _char_variable(ds, "dive_number", "dive", [d["dive_number"] for d in dives],
                       "dive number of the basestation or bag")
        _char_variable(ds, "dive_source", "dive", [d["source"] for d in dives],
                       "input the dive was processed from")
        gliders = sorted({str(d["attrs"].get("glider_id", "")) for d in dives} - {""})
        platforms = sorted({str(d["attrs"].get("platform_id", "")) for d in dives} - {""})
        _common_attributes(ds, {"glider": ",".join(gliders),
                                "platform_id": ",".join(platforms)}, history)
        who = f" (glider{'s' if len(gliders) > 1 else ''} {', '.join(gliders)})" \
            if gliders else ""
        ds.title = f"Ocean current profiles of a glider mission{who}, glider_adcp_nav"
        ds.summary = (f"Absolute ocean velocity profiles of {len(dives)} dives "
                      f"({n} profiles) gathered from the per-dive products of "
                      "glider_adcp_nav, on one depth grid, with each dive's "
                      "dive-averaged current, TTW scale, fit and QC statistics.")
        ds.source = "glider_adcp_nav per-dive products"
        ds.method = ",".join(sorted({str(d["attrs"].get("method", "")) for d in dives}))
        for key in ("adcp_orientation", "magnetic_variation_source", "heading_reference"):
            values = sorted({str(d["attrs"].get(key, "")) for d in dives} - {""})
            if values:
                ds.setncattr(key, ",".join(values))
        _coverage_attributes(ds, (per_profile["profile_time"],),
                             (per_profile["profile_latitude"],),
                             (per_profile["profile_longitude"],), (depth,))
        # the time covered is the dives' data, not only their profiles' stamps
        for key, pick in (("time_coverage_start", min), ("time_coverage_end", max)):
            stamps = [str(d["attrs"][key]) for d in dives if d["attrs"].get(key)]
            if stamps:  # (ISO 8601 UTC, one format: ordered as text)
                ds.setncattr(key, pick(stamps + ([ds.getncattr(key)] if key in
                                                 ds.ncattrs() else [])))
    finally:
        ds.close()
    return n


def _char_variable(ds, name, dim, strings, long_name) -> None:
    """Strings as a CF char array (``<dim> x <name>_strlen``; CF-1.8 has no vlen)."""
    import netCDF4

    width = max([1] + [len(x.encode()) for x in strings])
    ds.createDimension(f"{name}_strlen", width)
    var = ds.createVariable(name, "S1", (dim, f"{name}_strlen"))
    var.long_name = long_name
    var[:] = netCDF4.stringtochar(np.array(strings, dtype=f"S{width}"))


def read_product_arrays(path) -> dict:
    """What `write_mission_netcdf` takes from one dive product (a picklable dict)."""
    path = Path(path)
    with _open_product(path) as (ds, arr):
        attrs = {k: _from_attr(ds.getncattr(k)) for k in ds.ncattrs()}
        labels = str(attrs.get("profile_labels", "")).split()
        out = {name: arr(name) for name in ("depth", "u", "v", "u_std", "v_std",
                                            "profile_time")}
        for name in ("profile_latitude", "profile_longitude"):
            out[name] = arr(name) if name in ds.variables else np.full(len(labels), np.nan)
    out["leg"] = [{"descent": 0, "ascent": 1}.get(label, 2) for label in labels]
    rejected = sum(int(v) for k, v in attrs.items() if k.startswith("rejected_"))
    out.update(attrs=attrs, rejected_total=rejected, source=str(attrs.get("source", path)),
               dive_number=str(attrs.get("dive_number", "")),
               ttw_scale=float(attrs.get("ttw_scale", math.nan)),
               adcp_residual_rms_m_s=float(attrs.get("adcp_residual_rms_m_s", math.nan)),
               n_ensembles=float(attrs.get("n_ensembles", math.nan)),
               dac_east=float(attrs.get("dac_east_m_s", math.nan)),
               dac_north=float(attrs.get("dac_north_m_s", math.nan)))
    return out
