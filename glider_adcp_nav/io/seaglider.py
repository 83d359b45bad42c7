"""Reader of Seaglider basestation per-dive netCDF files (``p<glider><dive>.nc``) with
real-time Nortek AD2CP data, into a `DiveRecord` of the package's core types.

How the file maps (the full story, with the reasons, is docs/seaglider.md):

- **Ensembles** (``ad2cp_data_data_point`` x ``ad2cp_cell_data_point``): ``ad2cp_velX/Y/Z``
  are water velocity relative to the glider. ``ad2cp_coordinateSystem`` absent or 0:
  already East/North/Up, computed by the instrument with its own *magnetic* heading.
  1: instrument X forward, Y port, Z up, rotated here with Nortek's heading-pitch-roll
  matrix ``H(heading - 90) P(pitch, roll)``, which is `frames.rotation_matrix_from_attitude`
  (yaw = ENU yaw of the heading, nose-up pitch, starboard-down roll). 2 (beam) is refused.
- **Heading reference** (`heading_reference`): the velocities are put on the heading
  that also orients the flight model's TTW velocity, so the ADCP and TTW rows of an
  estimator agree. ``"glider"`` (default): the glider compass, ``eng_head`` + magnetic
  variation, at the ensemble time; ENU files are rotated by that minus ``ad2cp_heading``
  (exact: the instrument's ENU = Rz(heading) P xyz, so changing the heading is a
  rotation about the vertical). ``"adcp"``: the instrument compass corrected for the
  magnetic variation only. ``"file"``: as in the file (magnetic, uncorrected; what the
  APL-UW real-time processing uses).
- **Magnetic variation** (`magnetic_variation_deg`): ``"auto"`` reads the
  ``magnetic_variation`` variable (degrees, east positive), else ``log_gps_magvar``;
  a number overrides it. True heading = magnetic heading + variation.
- **Sound speed**: ``ad2cp_soundspeed`` is labelled m/s but holds dm/s; velocities are
  scaled by ``sound_velocity`` (CTD, interpolated to the ensemble) / instrument value.
- **Cell geometry**: range of cell n (1-based) = n * cellSize + blanking (mm and cm in
  the file); depth = glider depth - s * range * cos(pitch) cos(roll), s = +1 for an
  up-looking, -1 for a down-looking instrument, pitch/roll the instrument's own. The
  glider depth is ``depth`` (pressure sensor) interpolated to the ensemble time;
  ``ad2cp_pressure`` reads metres shallow and is not used.
- **Orientation** (`adcp_orientation`): the files do not record it. ``"auto"`` asks
  two witnesses (`glider_adcp_nav.io.orientation`): the cells' self-consistency under
  each geometry and the surface echo; ``"up"``/``"down"`` override them, and
  `glider_adcp_nav.io.load` lets an undecided dive inherit its mission's orientation.
- **TTW** (``ctd_data_point``): ``horz_speed`` (cm/s) towards ``eng_head`` + variation
  (interpolated on the circle to ``ctd_time``), ``vert_speed`` (cm/s, up positive).
- **Attitude** (``sg_data_point``): ``eng_head`` + variation -> ENU yaw, ``eng_pitchAng``,
  ``eng_rollAng`` in radians. **Depth**: ``time``, ``depth``.
- **GPS**: ``log_gps_time/lat/lon`` (3 fixes); fixes with NaN or a bad QC flag are
  dropped (counted). ``horizontal_std_m`` = ``log_gps_hpe`` when positive, else
  max(GPS_MIN_STD_M, GPS_UERE_M * HDOP), else GPS_FALLBACK_STD_M when HDOP is unknown.
- **QC**: `glider_adcp_nav.qc.qc_cells`; rejected cells become NaN, empty ensembles
  are dropped; `SeagliderDive.qc_report` counts everything removed, by reason.

The file is read through h5py where it can (`glider_adcp_nav.io.hdf5_netcdf`: the
netCDF4 library's values, without building its ~700 variable objects), else by netCDF4.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..dive import DiveRecord
from ..errors import DataFileError, GliderAdcpNavError, ValidationError
from ..frames import heading_deg_to_yaw_rad
from ..qc import AdcpQcConfig, qc_cells
from ..types import (
    MIN_PLAUSIBLE_DEPTH_M,
    AdcpEnsemble,
    Attitude,
    DepthSample,
    GpsFix,
    TtwSample,
    samples_from_columns,
)
from .hdf5_netcdf import NotPlain, VariableAccess, open_hdf5_netcdf
from .orientation import OrientationDecision, cell_depths_m, decide_orientation, infer_orientation

__all__ = ["SeagliderDive", "SeagliderReference", "read_seaglider_dive",
           "read_adcp_orientation", "instrument_to_earth", "rotate_heading",
           "cell_ranges_m", "cell_depths_m", "infer_orientation"]

#: GPS user-equivalent range error (m): horizontal std = UERE * HDOP.
GPS_UERE_M = 5.0
#: Floor of the GPS horizontal std (m): HDOP below 0.5 does not make a fix better than this.
GPS_MIN_STD_M = 2.5
#: GPS horizontal std (m) when neither HPE nor HDOP is known.
GPS_FALLBACK_STD_M = 25.0
#: ``log_gps_qc`` flags meaning "do not use" (probably bad, bad, missing).
GPS_BAD_QC_FLAGS = frozenset({3, 4, 9})

HEADING_REFERENCES = ("glider", "adcp", "file")
ORIENTATIONS = ("auto", "up", "down")

ADCP_REQUIRED = ("ad2cp_time", "ad2cp_velX", "ad2cp_velY", "ad2cp_velZ", "ad2cp_pitch",
                 "ad2cp_roll", "ad2cp_heading", "ad2cp_cellSize", "ad2cp_blanking")
GLIDER_REQUIRED = ("time", "depth")


class OrientationUndecided(DataFileError):
    """Neither witness decides the ADCP orientation of this dive (`decision` holds
    the evidence); a mission directory lets the dive inherit its glider's."""

    def __init__(self, path, decision: OrientationDecision):
        super().__init__(path, f"cannot tell whether the ADCP looks up or down "
                               f"({decision.evidence}); pass --adcp-orientation up|down "
                               f"or process the dive with the rest of its mission")
        self.decision = decision


@dataclass(frozen=True, eq=False)
class SeagliderReference:
    """The APL-UW inverse's own products stored in the file (``ad2cp_inv_*``).

    Profiles on their depth grid (k depths), the glider track on their time grid (n):
        profile_depth_m: (k,) m.
        descent_velocity_east_m_s, descent_velocity_north_m_s,
        ascent_velocity_east_m_s, ascent_velocity_north_m_s: (k,) ocean velocity, m/s
            (NaN where they have none).
        glider_time_s, glider_depth_m: (n,) s since epoch, m.
        glider_ocean_velocity_east_m_s, glider_ocean_velocity_north_m_s: (n,) ocean
            velocity at the glider, m/s.
        glider_ttw_velocity_east_m_s, glider_ttw_velocity_north_m_s: (n,) glider
            through-the-water velocity, m/s.
    """

    profile_depth_m: np.ndarray
    descent_velocity_east_m_s: np.ndarray
    descent_velocity_north_m_s: np.ndarray
    ascent_velocity_east_m_s: np.ndarray
    ascent_velocity_north_m_s: np.ndarray
    glider_time_s: np.ndarray
    glider_depth_m: np.ndarray
    glider_ocean_velocity_east_m_s: np.ndarray
    glider_ocean_velocity_north_m_s: np.ndarray
    glider_ttw_velocity_east_m_s: np.ndarray
    glider_ttw_velocity_north_m_s: np.ndarray

    def profile(self, label: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(depth_m, east_m_s, north_m_s) of the "descent" or "ascent" profile."""
        if label == "descent":
            return (self.profile_depth_m, self.descent_velocity_east_m_s,
                    self.descent_velocity_north_m_s)
        if label == "ascent":
            return (self.profile_depth_m, self.ascent_velocity_east_m_s,
                    self.ascent_velocity_north_m_s)
        raise KeyError(f"no {label!r} reference profile (descent, ascent)")


@dataclass(frozen=True, eq=False)
class SeagliderDive:
    """One dive read from a basestation file.

    Attributes:
        record: the measurements as core types.
        qc_report: Counter of everything removed, by reason (ADCP cells by QC reason,
            ``empty_ensemble``, ``ttw_missing``, ``depth_missing``, ``attitude_missing``,
            ``gps_fix_missing``, ``gps_fix_bad_qc``, ``duplicate_<stream>``).
        reference: the APL-UW ``ad2cp_inv_*`` products, or None if the file has none.
        missing: what the file could not provide (readable sentences).
        metadata: the choices made and file facts, as strings (also in record.metadata).
        summary: the basestation's dive summary figures (float; NaN when absent):
            ``depth_avg_curr_east/north`` (m/s), ``flight_avg_speed_east/north`` (m/s),
            ``gps_east/north_displacement_m`` (m), ``magnetic_variation_deg``.
        path: the file read.
    """

    record: DiveRecord
    qc_report: Counter
    reference: SeagliderReference | None
    missing: list[str]
    metadata: Mapping[str, str]
    summary: Mapping[str, float] = field(default_factory=dict)
    path: str = ""


# --- geometry helpers (pure numpy, tested on synthetic data) --------------------------------

def instrument_to_earth(vel_x, vel_y, vel_z, heading_deg, pitch_deg, roll_deg):
    """Rotate (m, c) instrument-frame velocities (X forward, Y port, Z up) into ENU.

    Nortek's transform ``xyz2enu = H P`` with ``H`` the rotation of ``heading - 90`` deg
    and ``P`` the tilt matrix of pitch (nose up +) and roll (starboard down +); it equals
    ``Rz(yaw) Ry(-pitch) Rx(roll)`` of `frames`, written out here vectorised per ensemble.
    """
    yaw = heading_deg_to_yaw_rad(np.asarray(heading_deg, float))[:, None]
    p = np.radians(np.asarray(pitch_deg, float))[:, None]
    r = np.radians(np.asarray(roll_deg, float))[:, None]
    cy, sy, cp, sp, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(p), np.sin(p), np.cos(r), np.sin(r)
    # body -> level frame (tilt), then level -> ENU (yaw)
    fx = cp * vel_x - sp * sr * vel_y - sp * cr * vel_z
    fy = cr * vel_y - sr * vel_z
    up = sp * vel_x + cp * sr * vel_y + cp * cr * vel_z
    east = cy * fx - sy * fy
    north = sy * fx + cy * fy
    return east, north, up


def rotate_heading(east, north, delta_deg):
    """Rotate horizontal vectors so that every compass bearing grows by `delta_deg`
    (clockwise); `delta_deg` is (m,) per ensemble, the vectors (m, c)."""
    d = np.radians(np.asarray(delta_deg, float))[:, None]
    c, s = np.cos(d), np.sin(d)
    return east * c + north * s, -east * s + north * c


def cell_ranges_m(n_cells: int, cell_size_mm: float, blanking_cm: float) -> np.ndarray:
    """(n,) range of each cell centre from the transducer, m: n * cellSize + blanking."""
    return np.arange(1, n_cells + 1) * cell_size_mm / 1000.0 + blanking_cm / 100.0


def _interp_angle_deg(t_new, t, angle_deg):
    """Interpolate compass angles on the circle (no jump at 0/360)."""
    a = np.radians(angle_deg)
    c = np.interp(t_new, t, np.cos(a))
    s = np.interp(t_new, t, np.sin(a))
    return np.degrees(np.arctan2(s, c)) % 360.0


def _interp_finite(t_new, t, x):
    """Linear interpolation through the finite samples only (NaN if there are none)."""
    ok = np.isfinite(t) & np.isfinite(x)
    if not ok.any():
        return np.full(np.shape(t_new), np.nan)
    order = np.argsort(t[ok], kind="stable")
    return np.interp(t_new, t[ok][order], x[ok][order])


def _samples(kind, *columns) -> list:
    """``kind(*row)`` for the rows of the columns (`types.samples_from_columns`); a row the
    type refuses raises its ValidationError, as constructing it one by one would."""
    out = samples_from_columns(kind, *columns)
    if any(sample is None for sample in out):
        return [kind(*row) for row in zip(*columns)]  # raises the refused row's error
    return out


# --- netCDF access --------------------------------------------------------------------------

class _File(VariableAccess):
    """Thin accessor over a netCDF4 Dataset: float arrays with NaN for fill/masked values
    (`hdf5_netcdf.Hdf5NetcdfFile` gives the same values faster where it can)."""

    def __init__(self, ds):
        self.ds = ds
        self.names = set(ds.variables)

    def has(self, *names) -> bool:
        return all(n in self.names for n in names)

    def array(self, name) -> np.ndarray:
        v = self.ds.variables[name][...]
        return np.ma.filled(np.ma.asarray(v).astype(float), np.nan)

    def chars(self, name) -> np.ndarray:
        import netCDF4

        v = self.ds.variables[name][...]
        return np.atleast_1d(netCDF4.chartostring(np.ma.filled(v, b"")))

    def attribute(self, name):
        """A global attribute, or None."""
        return self.ds.getncattr(name) if name in self.ds.ncattrs() else None


def read_seaglider_dive(path, qc: AdcpQcConfig | None = None, *,
                        magnetic_variation_deg: float | str = "auto",
                        heading_reference: str = "glider",
                        adcp_orientation: str = "auto",
                        adcp_orientation_source: str = "") -> SeagliderDive:
    """Read one basestation dive file into core types (see the module docstring).

    Args:
        path: the ``p*.nc`` file.
        qc: ADCP quality-control thresholds (default `AdcpQcConfig()`).
        magnetic_variation_deg: "auto" (from the file) or degrees east.
        heading_reference: "glider" (default), "adcp" or "file": which heading orients
            the ADCP velocities (module docstring).
        adcp_orientation: "auto" (the dive's own witnesses, `io.orientation`), "up" or
            "down".
        adcp_orientation_source: why "up"/"down" was chosen (e.g. the mission rule of
            `io.load`), stored as the ``adcp_orientation_source`` metadata.

    Raises:
        DataFileError naming the path: unreadable, truncated or corrupt file, no ADCP
        variables, values outside plausible ranges; `OrientationUndecided` (a
        DataFileError) when "auto" cannot decide.
    """
    qc = qc or AdcpQcConfig()
    if heading_reference not in HEADING_REFERENCES:
        raise ValueError(f"heading_reference must be one of {HEADING_REFERENCES}, "
                         f"got {heading_reference!r}")
    if adcp_orientation not in ORIENTATIONS:
        raise ValueError(f"adcp_orientation must be one of {ORIENTATIONS}, "
                         f"got {adcp_orientation!r}")
    if not (magnetic_variation_deg == "auto" or (
            isinstance(magnetic_variation_deg, (int, float))
            and math.isfinite(magnetic_variation_deg)
            and abs(magnetic_variation_deg) <= 180)):
        raise ValueError(f"magnetic_variation_deg must be 'auto' or degrees in "
                         f"[-180, 180], got {magnetic_variation_deg!r}")
    return _with_file(path, lambda f, p: _read(
        f, p, qc, magnetic_variation_deg, heading_reference, adcp_orientation,
        adcp_orientation_source))


def _with_file(path, read):
    """`read(accessor, path)` on the opened file; every failure a DataFileError naming it.

    The file is read through h5py first (`hdf5_netcdf`: the same values, a tenth of the
    time); when that cannot read it, or the read fails in any way, the netCDF4 library
    reads it again and decides (so errors are the library's, as they always were)."""
    path = Path(path)
    try:
        fast = open_hdf5_netcdf(path)
    except NotPlain:
        fast = None
    if fast is not None:
        try:
            return read(fast, path)
        except Exception:  # NotPlain, or a bad file: netCDF4 reads it and says what
            pass
        finally:
            fast.close()
    return _with_netcdf4(path, read)


def _with_netcdf4(path: Path, read):
    import netCDF4

    try:
        ds = netCDF4.Dataset(str(path), "r")
    except FileNotFoundError as exc:
        raise DataFileError(path, "no such file") from exc
    except (OSError, RuntimeError, ValueError) as exc:
        raise DataFileError(path, f"cannot open as netCDF (truncated or corrupt?): "
                                  f"{exc}") from exc
    try:
        return read(_File(ds), path)
    except GliderAdcpNavError as exc:
        if isinstance(exc, DataFileError):
            raise
        raise DataFileError(path, f"implausible data: {exc}") from exc
    except (OSError, RuntimeError, KeyError, IndexError, ValueError, TypeError) as exc:
        raise DataFileError(path, f"cannot read (truncated or corrupt?): "
                                  f"{type(exc).__name__}: {exc}") from exc
    finally:
        ds.close()


def _read(f: _File, path: Path, qc: AdcpQcConfig, magvar_opt, heading_reference,
          orientation_opt, orientation_source) -> SeagliderDive:
    _check_required(f, path)
    report: Counter = Counter()
    missing: list[str] = []
    meta: dict[str, str] = {"source_file": path.name, "source_format": "seaglider_netcdf"}
    for attr, key in (("glider", "glider"), ("dive_number", "dive"), ("mission", "mission"),
                      ("project", "project"), ("platform_id", "platform_id")):
        value = f.attribute(attr)
        if value is not None:
            meta[key] = str(value)

    # --- magnetic variation -------------------------------------------------------------
    if magvar_opt == "auto":
        magvar = f.scalar("magnetic_variation")
        source = "magnetic_variation"
        if not math.isfinite(magvar) and f.has("log_gps_magvar"):
            vals = f.array("log_gps_magvar")
            vals = vals[np.isfinite(vals)]
            magvar, source = (float(np.median(vals)), "log_gps_magvar") if vals.size \
                else (math.nan, "")
        if not math.isfinite(magvar):
            magvar, source = 0.0, "none"
            missing.append("magnetic variation (not in the file; 0 deg assumed: pass "
                           "--magnetic-variation)")
    else:
        magvar, source = float(magvar_opt), "given (--magnetic-variation)"
    meta["magnetic_variation_deg"] = f"{magvar:g}"
    meta["magnetic_variation_source"] = source

    # --- glider streams -----------------------------------------------------------------
    t_sg = f.array("time")
    t_depth, z_depth = _depth_series(f, path, report)
    depths = _samples(DepthSample, t_depth, z_depth)

    attitudes = []
    have_head = f.has("eng_head")
    if have_head:
        head = f.array("eng_head")
        pitch = f.array("eng_pitchAng") if f.has("eng_pitchAng") else np.full_like(head, np.nan)
        roll = f.array("eng_rollAng") if f.has("eng_rollAng") else np.full_like(head, np.nan)
        good = np.isfinite(t_sg) & np.isfinite(head) & np.isfinite(pitch) & np.isfinite(roll)
        report["attitude_missing"] += int((~good).sum())
        yaw = heading_deg_to_yaw_rad(head[good] + magvar)
        attitudes = _samples(Attitude, t_sg[good], yaw, np.radians(pitch[good]),
                             np.radians(roll[good]))
        hgood = np.isfinite(t_sg) & np.isfinite(head)
        order = np.argsort(t_sg[hgood], kind="stable")
        t_head, head_deg = t_sg[hgood][order], head[hgood][order]
        if t_head.size < 2:
            have_head = False
    if not have_head:
        missing.append("glider heading eng_head (no attitude, no TTW direction)")

    ttw = []
    if have_head and f.has("ctd_time", "horz_speed"):
        t_ctd = f.array("ctd_time")
        horz = f.array("horz_speed") / 100.0
        vert = f.array("vert_speed") / 100.0 if f.has("vert_speed") \
            else np.full_like(horz, np.nan)
        good = np.isfinite(t_ctd) & np.isfinite(horz)
        report["ttw_missing"] += int((~good).sum())
        bearing = np.radians(_interp_angle_deg(t_ctd[good], t_head, head_deg) + magvar)
        east, north = horz[good] * np.sin(bearing), horz[good] * np.cos(bearing)
        ttw = _samples(TtwSample, t_ctd[good], east, north, vert[good])
        if not ttw:
            missing.append("flight-model TTW velocity (horz_speed all NaN)")
    elif have_head:
        missing.append("flight-model TTW velocity (no ctd_time/horz_speed)")

    gps = _gps_fixes(f, report)

    # --- ADCP ----------------------------------------------------------------------------
    t_ens, vx, vy, vz, a_pitch, a_roll, a_head, cs, rng = _adcp_arrays(f, path, t_depth,
                                                                       report)
    meta["adcp_coordinate_system"] = "enu" if cs == 0 else "xyz"

    if heading_reference == "glider":
        if not have_head:
            raise DataFileError(path, "--heading-reference glider needs eng_head (try adcp)")
        ref_heading = _interp_angle_deg(t_ens, t_head, head_deg) + magvar
    elif heading_reference == "adcp":
        ref_heading = a_head + magvar
    else:
        ref_heading = a_head
    meta["heading_reference"] = heading_reference
    if cs == 1:
        ve, vn, vu = instrument_to_earth(vx, vy, vz, ref_heading, a_pitch, a_roll)
    else:
        ve, vn = rotate_heading(vx, vy, ref_heading - a_head)
        vu = vz

    # sound speed: instrument value in dm/s (labelled m/s)
    c_instr = f.scalar("ad2cp_soundspeed")
    if math.isfinite(c_instr) and 13000.0 <= c_instr <= 17500.0:
        c_instr /= 10.0
    elif math.isfinite(c_instr) and 1300.0 <= c_instr <= 1750.0:
        meta["adcp_soundspeed_note"] = "ad2cp_soundspeed read as m/s (value in m/s range)"
    elif math.isfinite(c_instr):
        raise DataFileError(path, f"ad2cp_soundspeed {c_instr!r} is neither dm/s nor m/s "
                                  "of seawater")
    c_ctd = (_interp_finite(t_ens, f.array("ctd_time"), f.array("sound_velocity"))
             if f.has("ctd_time", "sound_velocity") else np.full(t_ens.shape, np.nan))
    if math.isfinite(c_instr) and np.all(np.isfinite(c_ctd)):
        ratio = c_ctd / c_instr
        ve, vn, vu = ve * ratio[:, None], vn * ratio[:, None], vu * ratio[:, None]
        meta["sound_speed_correction"] = (f"CTD/instrument ratio {ratio.min():.5f}.."
                                          f"{ratio.max():.5f} (instrument {c_instr:g} m/s)")
    else:
        missing.append("sound-speed correction (no instrument or CTD sound speed)")
        meta["sound_speed_correction"] = "none"

    zg = np.interp(t_ens, t_depth, z_depth)
    if orientation_opt == "auto":
        decision = _decide(zg, rng, a_pitch, a_roll, a_head, vx, vy, vz, cs, qc)
        if decision.up_looking is None:
            raise OrientationUndecided(path, decision)
        up, orientation_source = decision.up_looking, decision.evidence
    else:
        up = orientation_opt == "up"
    meta["adcp_orientation_source"] = orientation_source or "given (--adcp-orientation)"
    meta["adcp_orientation"] = "up" if up else "down"
    cell_depth = cell_depths_m(zg, rng, a_pitch, a_roll, up)

    if qc.vertical_reference == "flight_model":
        w_glider = (_interp_finite(t_ens, f.array("ctd_time"), f.array("vert_speed") / 100.0)
                    if f.has("ctd_time", "vert_speed") else np.full(t_ens.shape, np.nan))
    else:
        w_glider = -np.interp(t_ens, t_depth, np.gradient(z_depth, t_depth))
    keep, rejected = qc_cells(
        qc, cell_depth_m=cell_depth, cell_range_m=rng, velocity_east_m_s=ve,
        velocity_north_m_s=vn, velocity_up_m_s=vu, pitch_rad=np.radians(a_pitch),
        roll_rad=np.radians(a_roll), glider_depth_m=zg, glider_up_velocity_m_s=w_glider,
        up_looking=up)
    report.update(rejected)
    ensembles = []
    for i in np.flatnonzero(keep.any(axis=1)):
        # Cells far above the sea surface (rejected by the surface test already) have
        # no meaningful depth: the ensemble ends before them. Depth decreases along
        # range for an up-looking instrument, so they are the last cells.
        c = cell_depth[i] >= MIN_PLAUSIBLE_DEPTH_M
        k = keep[i][c]
        ensembles.append(AdcpEnsemble(
            time_s=t_ens[i], cell_depth_m=cell_depth[i][c], cell_range_m=rng[c],
            velocity_east_m_s=np.where(k, ve[i][c], np.nan),
            velocity_north_m_s=np.where(k, vn[i][c], np.nan),
            velocity_up_m_s=np.where(k, vu[i][c], np.nan),
            quality=np.full(int(c.sum()), np.nan)))
    meta["qc"] = ", ".join(f"{k}={v}" for k, v in qc.to_dict().items())
    for axis in ("east", "north"):  # carried into a bag (convert), for its products
        value = f.scalar(f"depth_avg_curr_{axis}")
        if math.isfinite(value):
            meta[f"basestation_dac_{axis}_m_s"] = repr(value)

    record, dup = DiveRecord.from_unsorted(ensembles=ensembles, depths=depths,
                                           attitudes=attitudes, ttw=ttw, gps_fixes=gps,
                                           metadata=meta)
    report.update(dup)
    if record.pre_dive_fix is None:
        missing.append("pre-dive GPS fix (no valid fix before the glider submerged)")
    if record.post_dive_fix is None:
        missing.append("post-dive GPS fix (no valid fix after the glider surfaced)")
    if not ensembles:
        missing.append("ADCP ensembles (none passed quality control)")
    report = Counter({k: v for k, v in report.items() if v})
    # what was removed travels with the record (into a bag: io.load.removed_before)
    removed = "; ".join(f"{k} {v}" for k, v in sorted(report.items()))
    record = replace(record, metadata=dict(record.metadata, reader_removed=removed))
    summary = {
        "depth_avg_curr_east": f.scalar("depth_avg_curr_east"),
        "depth_avg_curr_north": f.scalar("depth_avg_curr_north"),
        "flight_avg_speed_east": f.scalar("flight_avg_speed_east"),
        "flight_avg_speed_north": f.scalar("flight_avg_speed_north"),
        "gps_east_displacement_m": f.scalar("GPS_east_displacement_m"),
        "gps_north_displacement_m": f.scalar("GPS_north_displacement_m"),
        "magnetic_variation_deg": magvar,
    }
    return SeagliderDive(record=record, qc_report=report, reference=_reference(f),
                         missing=missing, metadata=dict(record.metadata), summary=summary,
                         path=str(path))


def _check_required(f: _File, path: Path) -> None:
    absent = [n for n in ADCP_REQUIRED if not f.has(n)]
    if absent:
        raise DataFileError(path, f"no ADCP data: missing variable(s) {', '.join(absent)}")
    absent = [n for n in GLIDER_REQUIRED if not f.has(n)]
    if absent:
        raise DataFileError(path, f"no glider depth record: missing {', '.join(absent)}")


def _depth_series(f: _File, path: Path, report: Counter):
    """(time_s, depth_m) of the valid glider depth samples, in increasing time."""
    t_sg, depth = f.array("time"), f.array("depth")
    ok = np.isfinite(t_sg) & np.isfinite(depth)
    report["depth_missing"] += int((~ok).sum())
    if ok.sum() < 2:
        raise DataFileError(path, "fewer than two valid glider depth samples")
    order = np.argsort(t_sg[ok], kind="stable")  # interpolation needs increasing times
    return t_sg[ok][order], depth[ok][order]


def _adcp_arrays(f: _File, path: Path, t_depth, report: Counter):
    """The ensembles inside the depth record: time, velX/Y/Z (m, c), pitch, roll,
    heading (deg), coordinate system (0 ENU, 1 XYZ) and cell ranges (m)."""
    t_ens = f.array("ad2cp_time")
    vx, vy, vz = (f.array(n) for n in ("ad2cp_velX", "ad2cp_velY", "ad2cp_velZ"))
    if vx.ndim != 2 or vx.shape != vy.shape or vx.shape != vz.shape \
            or vx.shape[0] != t_ens.size:
        raise DataFileError(path, f"ADCP velocity arrays have inconsistent shapes "
                                  f"{vx.shape}, {vy.shape}, {vz.shape} for {t_ens.size} times")
    a_pitch, a_roll, a_head = (f.array(n) for n in ("ad2cp_pitch", "ad2cp_roll",
                                                    "ad2cp_heading"))
    good = np.isfinite(t_ens) & np.isfinite(a_pitch) & np.isfinite(a_roll) \
        & np.isfinite(a_head) & (t_ens >= t_depth[0]) & (t_ens <= t_depth[-1])
    report["ensemble_no_attitude_or_depth"] += int((~good).sum())
    if not good.any():
        raise DataFileError(path, "no ADCP ensemble inside the glider's depth record")
    cs = f.scalar("ad2cp_coordinateSystem", 0.0)
    if not math.isfinite(cs):
        cs = 0.0
    if cs not in (0.0, 1.0):
        raise DataFileError(path, f"ad2cp_coordinateSystem {cs:g} not supported (0 = ENU, "
                                  "1 = instrument XYZ; beam coordinates are not)")
    rng = cell_ranges_m(vx.shape[1], f.scalar("ad2cp_cellSize"), f.scalar("ad2cp_blanking"))
    if not np.all(np.isfinite(rng)) or rng[0] <= 0:
        raise DataFileError(path, "ad2cp_cellSize/ad2cp_blanking missing or invalid")
    return (t_ens[good], vx[good], vy[good], vz[good], a_pitch[good], a_roll[good],
            a_head[good], cs, rng)


def _decide(zg, rng, a_pitch, a_roll, a_head, vx, vy, vz, cs, qc) -> OrientationDecision:
    """The orientation witnesses on the file's own earth frame (both tests are blind
    to a per-ensemble heading change, so the heading reference does not matter)."""
    if cs == 1:
        vx, vy, vz = instrument_to_earth(vx, vy, vz, a_head, a_pitch, a_roll)
    return decide_orientation(zg, rng, a_pitch, a_roll, vx, vy, vz, qc)


def read_adcp_orientation(path, qc: AdcpQcConfig | None = None) -> OrientationDecision:
    """The orientation witnesses of one ``p*.nc`` file, read without the rest of it
    (`glider_adcp_nav.io.load` decides a mission's dives with it). Raises DataFileError."""
    def decide(f, path):
        _check_required(f, path)
        report: Counter = Counter()
        t_depth, z_depth = _depth_series(f, path, report)
        t_ens, vx, vy, vz, pitch, roll, head, cs, rng = _adcp_arrays(f, path, t_depth,
                                                                     report)
        return _decide(np.interp(t_ens, t_depth, z_depth), rng, pitch, roll, head, vx, vy,
                       vz, cs, qc or AdcpQcConfig())

    return _with_file(path, decide)


def _gps_fixes(f: _File, report: Counter) -> list[GpsFix]:
    if not f.has("log_gps_time", "log_gps_lat", "log_gps_lon"):
        return []
    t, lat, lon = (f.array(n) for n in ("log_gps_time", "log_gps_lat", "log_gps_lon"))
    n = t.size
    hdop = f.array("log_gps_hdop") if f.has("log_gps_hdop") else np.full(n, np.nan)
    hpe = f.array("log_gps_hpe") if f.has("log_gps_hpe") else np.full(n, np.nan)
    flags = np.full(n, 1)
    if f.has("log_gps_qc"):
        raw = f.chars("log_gps_qc")
        if raw.size == 1 and n > 1 and len(str(raw[0])) == n:  # stored as one string
            raw = np.array(list(str(raw[0])))
        for i, s in enumerate(raw[:n]):
            s = s.decode() if isinstance(s, bytes) else str(s)
            flags[i] = int(s) if s.strip().isdigit() else 1
    fixes = []
    for i in range(n):
        if not (np.isfinite(t[i]) and np.isfinite(lat[i]) and np.isfinite(lon[i])):
            report["gps_fix_missing"] += 1
            continue
        if flags[i] in GPS_BAD_QC_FLAGS:
            report["gps_fix_bad_qc"] += 1
            continue
        if np.isfinite(hpe[i]) and hpe[i] > 0:
            std = float(hpe[i])
        elif np.isfinite(hdop[i]) and hdop[i] > 0:
            std = max(GPS_MIN_STD_M, GPS_UERE_M * float(hdop[i]))
        else:
            std = GPS_FALLBACK_STD_M
        fixes.append(GpsFix(t[i], lat[i], lon[i], std))
    return fixes


def _reference(f: _File) -> SeagliderReference | None:
    need = ("ad2cp_inv_profile_depth", "ad2cp_inv_profile_uocn", "ad2cp_inv_profile_vocn")
    if not f.has(*need):
        return None
    z = f.array("ad2cp_inv_profile_depth")
    u, v = f.array("ad2cp_inv_profile_uocn"), f.array("ad2cp_inv_profile_vocn")
    if u.ndim != 2 or u.shape != (z.size, 2) or v.shape != u.shape:
        raise ValidationError("ad2cp_inv_profile_uocn",
                              f"expected shape ({z.size}, 2), got {u.shape}")

    def glider(name):
        return f.array(name) if f.has(name) else np.empty(0)

    t = glider("ad2cp_inv_glider_time")
    arrays = [glider(n) for n in ("ad2cp_inv_glider_depth", "ad2cp_inv_glider_uocn",
                                  "ad2cp_inv_glider_vocn", "ad2cp_inv_glider_uttw",
                                  "ad2cp_inv_glider_vttw")]
    arrays = [a if a.shape == t.shape else np.full(t.shape, np.nan) for a in arrays]
    return SeagliderReference(
        profile_depth_m=z, descent_velocity_east_m_s=u[:, 0],
        descent_velocity_north_m_s=v[:, 0], ascent_velocity_east_m_s=u[:, 1],
        ascent_velocity_north_m_s=v[:, 1], glider_time_s=t, glider_depth_m=arrays[0],
        glider_ocean_velocity_east_m_s=arrays[1], glider_ocean_velocity_north_m_s=arrays[2],
        glider_ttw_velocity_east_m_s=arrays[3], glider_ttw_velocity_north_m_s=arrays[4])
