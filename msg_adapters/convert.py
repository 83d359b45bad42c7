"""Stamps, headers and the INPUT conversions (ADCP, attitude, pressure, TTW, GPS).

Every ``*_to_msg`` takes a kit (`kits.RclpyKit` or `kits.RosbagsKit`) first and builds
the message through it, so one implementation serves rclpy and rosbags; the front ends
`msg_adapters.ros` and `msg_adapters.bag` bind the kit. Every ``*_from_msg`` reads
attributes common to both kinds of message and validates them, raising
`MessageAdapterError` (the core `ValidationError` chained when it is the cause).
Conventions: docs/topics.md.
"""

from __future__ import annotations

import functools
import math
from fractions import Fraction

import numpy as np

from glider_adcp_nav import frames, seawater
from glider_adcp_nav.errors import ValidationError
from glider_adcp_nav.types import AdcpEnsemble, Attitude, DepthSample, GpsFix, TtwSample

from . import fields as pc
from .errors import MessageAdapterError
from .kits import msgtype_of
from .topics import BASE_FRAME, GPS_FRAME, MAP_FRAME

NS_PER_S = 1_000_000_000
_INT32_MAX = 2**31 - 1

# Covariance conventions (docs/topics.md "Missing values").
#: element 0 of an input's covariance = -1: that quantity is not measured (the
#: sensor_msgs/Imu convention; our outputs use navigation.UNKNOWN_VARIANCE instead).
NOT_MEASURED = -1.0

ENSEMBLE_FIELDS = ("range_m", "depth_m", "u_east", "v_north", "w_up", "quality")

IMU = "sensor_msgs/msg/Imu"
FLUID_PRESSURE = "sensor_msgs/msg/FluidPressure"
TWIST_COV_STAMPED = "geometry_msgs/msg/TwistWithCovarianceStamped"
NAVSATFIX = "sensor_msgs/msg/NavSatFix"
NAVSAT_STATUS = "sensor_msgs/msg/NavSatStatus"
STATUS_NO_FIX, STATUS_FIX = -1, 0
SERVICE_UNKNOWN, SERVICE_GPS = 0, 1
COVARIANCE_TYPE_UNKNOWN, COVARIANCE_TYPE_APPROXIMATED = 0, 1
COVARIANCE_TYPE_DIAGONAL_KNOWN, COVARIANCE_TYPE_KNOWN = 2, 3
#: One standard atmosphere (Pa): FluidPressure carries absolute pressure; sea pressure
#: is it minus the surface pressure (the nodes' `pressure_offset_pa`, this by default).
STANDARD_ATMOSPHERE_PA = 101325.0
#: Horizontal std (m) assumed for a NavSatFix whose covariance type is UNKNOWN:
#: the core GpsFix default.
DEFAULT_GPS_STD_M = GpsFix.__dataclass_fields__["horizontal_std_m"].default


# --- time ------------------------------------------------------------------------------

def time_ns_from_time_s(time_s: float) -> int:
    """Float epoch seconds -> integer ns, the nearest ns exactly (no float rounding).

    `time_s_from_time_ns(time_ns_from_time_s(t)) == t` for every float t after 1970.
    """
    t = float(time_s)
    if not math.isfinite(t) or t <= 0:
        raise MessageAdapterError(f"time {time_s!r} s is not a positive finite epoch time",
                                  reason="bad_stamp")
    return round(Fraction(t) * NS_PER_S)


def time_s_from_time_ns(time_ns: int) -> float:
    """Integer ns -> float epoch seconds (correctly rounded: Python int true division)."""
    return int(time_ns) / NS_PER_S


def stamp_from_time_s(kit, time_s: float):
    """builtin_interfaces/Time of a float epoch time (nearest ns)."""
    return stamp_from_time_ns(kit, time_ns_from_time_s(time_s))


def stamp_from_time_ns(kit, time_ns: int):
    sec, nanosec = divmod(int(time_ns), NS_PER_S)
    if time_ns <= 0 or sec > _INT32_MAX:
        raise MessageAdapterError(f"time {time_ns} ns does not fit a ROS stamp "
                                  "(int32 seconds, positive)", reason="bad_stamp")
    return kit.make("builtin_interfaces/msg/Time", sec=sec, nanosec=nanosec)


def time_ns_from_stamp(stamp) -> int:
    """Integer ns of a builtin_interfaces/Time; zero/negative/malformed stamps raise."""
    try:
        sec, nanosec = int(stamp.sec), int(stamp.nanosec)
    except (AttributeError, TypeError, ValueError) as exc:
        raise MessageAdapterError(f"malformed stamp {stamp!r}", reason="bad_stamp") from exc
    if not 0 <= nanosec < NS_PER_S:
        raise MessageAdapterError(f"stamp nanosec {nanosec} outside [0, 1e9)",
                                  reason="bad_stamp")
    ns = sec * NS_PER_S + nanosec
    if ns <= 0:
        raise MessageAdapterError(f"stamp {sec}.{nanosec:09d} s is zero or negative "
                                  "(an unset header?)", reason="bad_stamp")
    return ns


def time_s_from_stamp(stamp) -> float:
    """Float epoch seconds of a builtin_interfaces/Time (validated, see time_ns_from_stamp)."""
    return time_s_from_time_ns(time_ns_from_stamp(stamp))


def header(kit, time_s: float, frame_id: str):
    return kit.make("std_msgs/msg/Header", stamp=stamp_from_time_s(kit, time_s),
                    frame_id=frame_id)


# --- validation helpers ------------------------------------------------------------------

def expect_type(msg, msgtype: str) -> None:
    got = msgtype_of(msg)
    if got != msgtype:
        raise MessageAdapterError(f"expected a {msgtype}, got {got}", reason="wrong_type",
                                  msgtype=msgtype)


def header_time_s(msg, msgtype: str, frame_id: str | None) -> float:
    """Stamp of `msg.header` as float s, after checking the frame (None: any frame)."""
    try:
        hdr = msg.header
        got_frame = str(hdr.frame_id)
        stamp = hdr.stamp
    except AttributeError as exc:
        raise MessageAdapterError(f"no header ({exc})", reason="missing_field",
                                  msgtype=msgtype) from exc
    if frame_id is not None and got_frame != frame_id:
        raise MessageAdapterError(f"frame_id {got_frame!r}, expected {frame_id!r}",
                                  reason="wrong_frame_id", msgtype=msgtype)
    try:
        return time_s_from_stamp(stamp)
    except MessageAdapterError as exc:
        raise MessageAdapterError(f"header.stamp: {exc}", reason="bad_stamp",
                                  msgtype=msgtype) from exc


def finite(msgtype: str, name: str, value, *, allow_nan: bool = False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise MessageAdapterError(f"{name} {value!r} is not a number", reason="invalid_value",
                                  msgtype=msgtype) from exc
    if math.isnan(x) and allow_nan:
        return x
    if not math.isfinite(x):
        raise MessageAdapterError(f"{name} is {x!r}, must be finite", reason="invalid_value",
                                  msgtype=msgtype)
    return x


def float_array(msgtype: str, name: str, value, size: int) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise MessageAdapterError(f"{name} is not numeric ({exc})", reason="invalid_value",
                                  msgtype=msgtype) from exc
    if a.size != size:
        raise MessageAdapterError(f"{name} has {a.size} values, expected {size}",
                                  reason="length_mismatch", msgtype=msgtype)
    return a


def adapts(msgtype: str):
    """Decorator of a ``*_from_msg``: core ValidationError -> MessageAdapterError (chained);
    a message lacking an attribute -> MessageAdapterError("missing_field"); a field of
    the wrong Python type (rosbags objects accept anything) -> "invalid_value". The
    explicit checks inside come first; this is the backstop so that a malformed message
    never escapes as a TypeError/IndexError from deep inside."""
    def wrap(func):
        @functools.wraps(func)
        def inner(msg, *args, **kwargs):
            try:
                return func(msg, *args, **kwargs)
            except MessageAdapterError:
                raise
            except ValidationError as exc:
                raise MessageAdapterError(f"invalid value: {exc}", reason="invalid_value",
                                          msgtype=msgtype) from exc
            except AttributeError as exc:
                raise MessageAdapterError(f"missing field ({exc})", reason="missing_field",
                                          msgtype=msgtype) from exc
            except (TypeError, ValueError, IndexError, OverflowError) as exc:
                raise MessageAdapterError(f"malformed field ({type(exc).__name__}: {exc})",
                                          reason="invalid_value", msgtype=msgtype) from exc
        return inner
    return wrap


def check_latitude(latitude_deg) -> float:
    try:
        lat = float(latitude_deg)
    except (TypeError, ValueError):
        lat = math.nan
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0):
        raise MessageAdapterError(f"latitude {latitude_deg!r} deg for the pressure <-> depth "
                                  "conversion must be finite and in [-90, 90]",
                                  reason="invalid_value", msgtype=FLUID_PRESSURE)
    return lat


# --- ADCP ensemble: sensor_msgs/PointCloud2 ---------------------------------------------

def ensemble_to_msg(kit, e: AdcpEnsemble, frame_id: str = MAP_FRAME):
    """PointCloud2 of one ensemble: one point per cell, float32 fields ENSEMBLE_FIELDS."""
    columns = [("range_m", pc.FLOAT32, e.cell_range_m), ("depth_m", pc.FLOAT32, e.cell_depth_m),
               ("u_east", pc.FLOAT32, e.velocity_east_m_s),
               ("v_north", pc.FLOAT32, e.velocity_north_m_s),
               ("w_up", pc.FLOAT32, e.velocity_up_m_s), ("quality", pc.FLOAT32, e.quality)]
    return cloud_msg(kit, header(kit, e.time_s, frame_id), columns)


def cloud_msg(kit, hdr, columns):
    fields, point_step, data = pc.pack_columns(columns)
    n = data.size // point_step if point_step else 0
    dense = not any(np.isnan(np.asarray(v, dtype=float)).any() for _, _, v in columns)
    return kit.make(
        pc.CLOUD_TYPE, header=hdr, height=1, width=n,
        fields=[kit.make("sensor_msgs/msg/PointField", name=name, offset=offset,
                         datatype=datatype, count=1) for name, offset, datatype in fields],
        is_bigendian=False, point_step=point_step, row_step=point_step * n, data=data,
        is_dense=dense)


@adapts(pc.CLOUD_TYPE)
def ensemble_from_msg(msg, frame_id: str | None = MAP_FRAME) -> AdcpEnsemble:
    """AdcpEnsemble of a PointCloud2 (fields ENSEMBLE_FIELDS, any numeric datatype)."""
    expect_type(msg, pc.CLOUD_TYPE)
    t = header_time_s(msg, pc.CLOUD_TYPE, frame_id)
    cols = pc.read_columns(msg, ENSEMBLE_FIELDS)
    if cols["depth_m"].size == 0:
        raise MessageAdapterError("empty ensemble (no cells)", reason="empty",
                                  msgtype=pc.CLOUD_TYPE)
    return AdcpEnsemble(time_s=t, cell_depth_m=cols["depth_m"], cell_range_m=cols["range_m"],
                        velocity_east_m_s=cols["u_east"], velocity_north_m_s=cols["v_north"],
                        velocity_up_m_s=cols["w_up"], quality=cols["quality"])


# --- attitude: sensor_msgs/Imu ------------------------------------------------------------

def _not_measured_covariance():
    cov = np.zeros(9)
    cov[0] = NOT_MEASURED
    return cov


def attitude_to_msg(kit, a: Attitude, frame_id: str = BASE_FRAME):
    """Imu with the orientation of base_link in ENU; angular velocity and linear
    acceleration not measured (covariance[0] = -1); orientation covariance 0 = unknown."""
    x, y, z, w = frames.quaternion_from_attitude(a.yaw_rad, a.pitch_rad, a.roll_rad)
    zero = kit.make("geometry_msgs/msg/Vector3", x=0.0, y=0.0, z=0.0)
    return kit.make(
        IMU, header=header(kit, a.time_s, frame_id),
        orientation=kit.make("geometry_msgs/msg/Quaternion", x=x, y=y, z=z, w=w),
        orientation_covariance=np.zeros(9),
        angular_velocity=zero, angular_velocity_covariance=_not_measured_covariance(),
        linear_acceleration=kit.make("geometry_msgs/msg/Vector3", x=0.0, y=0.0, z=0.0),
        linear_acceleration_covariance=_not_measured_covariance())


@adapts(IMU)
def attitude_from_msg(msg, frame_id: str | None = BASE_FRAME) -> Attitude:
    expect_type(msg, IMU)
    t = header_time_s(msg, IMU, frame_id)
    cov = float_array(IMU, "orientation_covariance", msg.orientation_covariance, 9)
    if cov[0] == NOT_MEASURED:
        raise MessageAdapterError("orientation_covariance[0] = -1: the Imu carries no "
                                  "orientation", reason="no_data", msgtype=IMU)
    return attitude_from_quaternion_msg(IMU, t, msg.orientation)


@adapts(IMU)
def attitude_covariance_from_msg(msg) -> np.ndarray | None:
    """3x3 orientation covariance (rad^2, rotation about x, y, z) of an Imu, or None
    when it states none (all zero); [0] = -1 (no orientation) and a negative or
    non-finite diagonal raise."""
    cov = float_array(IMU, "orientation_covariance", msg.orientation_covariance, 9)
    if not np.isfinite(cov).all():
        raise MessageAdapterError("orientation_covariance is not finite",
                                  reason="invalid_value", msgtype=IMU)
    if cov[0] == NOT_MEASURED:
        raise MessageAdapterError("orientation_covariance[0] = -1: the Imu carries no "
                                  "orientation", reason="no_data", msgtype=IMU)
    if not cov.any():
        return None
    cov = cov.reshape(3, 3)
    if (np.diag(cov) < 0).any():
        raise MessageAdapterError(f"orientation variances {np.diag(cov)} must be >= 0",
                                  reason="invalid_value", msgtype=IMU)
    return cov


def attitude_from_quaternion_msg(msgtype: str, time_s: float, q) -> Attitude:
    """Attitude from a geometry_msgs/Quaternion field of a `msgtype` message; a
    non-finite or non-unit quaternion raises MessageAdapterError."""
    xyzw = [finite(msgtype, f"orientation.{c}", getattr(q, c)) for c in "xyzw"]
    try:
        yaw, pitch, roll = frames.attitude_from_quaternion(*xyzw)
    except ValueError as exc:
        raise MessageAdapterError(f"orientation: {exc}", reason="invalid_value",
                                  msgtype=msgtype) from exc
    return Attitude(time_s=time_s, yaw_rad=yaw, pitch_rad=pitch, roll_rad=roll)


# --- depth: sensor_msgs/FluidPressure -----------------------------------------------------

def depth_to_msg(kit, d: DepthSample, latitude_deg: float, frame_id: str = BASE_FRAME, *,
                 pressure_offset_pa: float = STANDARD_ATMOSPHERE_PA, variance_pa2: float = 0.0):
    """FluidPressure of the ABSOLUTE pressure (Pa) at depth d: sea pressure (UNESCO 1983
    at `latitude_deg`) plus `pressure_offset_pa` (the surface pressure, one standard
    atmosphere by default); `variance` = `variance_pa2` (0 = not stated)."""
    lat = check_latitude(latitude_deg)
    offset = _pressure_offset(pressure_offset_pa)
    pressure_pa = float(seawater.pressure_from_depth(d.depth_m, lat)) * seawater.PA_PER_DBAR
    return kit.make(FLUID_PRESSURE, header=header(kit, d.time_s, frame_id),
                    fluid_pressure=pressure_pa + offset, variance=float(variance_pa2))


def _pressure_offset(pressure_offset_pa) -> float:
    offset = finite(FLUID_PRESSURE, "pressure_offset_pa", pressure_offset_pa)
    if offset < 0:
        raise MessageAdapterError(f"pressure_offset_pa {offset!r} must be >= 0",
                                  reason="invalid_value", msgtype=FLUID_PRESSURE)
    return offset


@adapts(FLUID_PRESSURE)
def depth_from_msg(msg, latitude_deg: float, frame_id: str | None = BASE_FRAME, *,
                   pressure_offset_pa: float = STANDARD_ATMOSPHERE_PA) -> DepthSample:
    """DepthSample of a FluidPressure: absolute pressure (Pa) minus `pressure_offset_pa`
    is the sea pressure, depth by UNESCO 1983 at `latitude_deg`."""
    expect_type(msg, FLUID_PRESSURE)
    t = header_time_s(msg, FLUID_PRESSURE, frame_id)
    lat = check_latitude(latitude_deg)
    p = finite(FLUID_PRESSURE, "fluid_pressure", msg.fluid_pressure)
    sea_pa = p - _pressure_offset(pressure_offset_pa)
    depth = float(seawater.depth_from_pressure(sea_pa / seawater.PA_PER_DBAR, lat))
    return DepthSample(time_s=t, depth_m=depth)


@adapts(FLUID_PRESSURE)
def depth_variance_from_msg(msg, latitude_deg: float, *,
                            pressure_offset_pa: float = STANDARD_ATMOSPHERE_PA) -> float:
    """Depth variance (m^2) of a FluidPressure's `variance` (Pa^2), through the local
    slope of depth over pressure; NaN when the message states none (0)."""
    var = finite(FLUID_PRESSURE, "variance", msg.variance)
    if var < 0:
        raise MessageAdapterError(f"variance {var!r} must be >= 0", reason="invalid_value",
                                  msgtype=FLUID_PRESSURE)
    if var == 0:
        return math.nan
    lat = check_latitude(latitude_deg)
    sea_dbar = (finite(FLUID_PRESSURE, "fluid_pressure", msg.fluid_pressure)
                - _pressure_offset(pressure_offset_pa)) / seawater.PA_PER_DBAR
    step = 1.0  # dbar: the slope varies by < 1e-5 over it
    slope_m_per_pa = float(seawater.depth_from_pressure(sea_dbar + step, lat)
                           - seawater.depth_from_pressure(sea_dbar - step, lat)) \
        / (2 * step * seawater.PA_PER_DBAR)
    return var * slope_m_per_pa ** 2


# --- TTW velocity: geometry_msgs/TwistWithCovarianceStamped -------------------------------

def ttw_to_msg(kit, s: TtwSample, frame_id: str = MAP_FRAME):
    """Twist in map (ENU): linear.x east, .y north, .z up (NaN if the model gives none);
    angular zero; covariance all zero = not provided."""
    v3 = "geometry_msgs/msg/Vector3"
    twist = kit.make("geometry_msgs/msg/Twist",
                     linear=kit.make(v3, x=s.velocity_east_m_s, y=s.velocity_north_m_s,
                                     z=s.velocity_up_m_s),
                     angular=kit.make(v3, x=0.0, y=0.0, z=0.0))
    return kit.make(TWIST_COV_STAMPED, header=header(kit, s.time_s, frame_id),
                    twist=kit.make("geometry_msgs/msg/TwistWithCovariance", twist=twist,
                                   covariance=np.zeros(36)))


@adapts(TWIST_COV_STAMPED)
def ttw_from_msg(msg, frame_id: str | None = MAP_FRAME) -> TtwSample:
    expect_type(msg, TWIST_COV_STAMPED)
    t = header_time_s(msg, TWIST_COV_STAMPED, frame_id)
    lin = msg.twist.twist.linear
    float_array(TWIST_COV_STAMPED, "twist.covariance", msg.twist.covariance, 36)
    return TtwSample(time_s=t,
                     velocity_east_m_s=finite(TWIST_COV_STAMPED, "linear.x", lin.x),
                     velocity_north_m_s=finite(TWIST_COV_STAMPED, "linear.y", lin.y),
                     velocity_up_m_s=finite(TWIST_COV_STAMPED, "linear.z", lin.z,
                                            allow_nan=True))


# --- GPS fix: sensor_msgs/NavSatFix --------------------------------------------------------

def navsat_status(kit, status: int, service: int):
    return kit.make(NAVSAT_STATUS, status=status, service=service)


def gps_fix_to_msg(kit, f: GpsFix, frame_id: str = GPS_FRAME):
    """NavSatFix: WGS84 degrees, altitude NaN (not measured), diagonal ENU covariance
    (std^2, std^2, 0 = vertical not measured), status FIX, service GPS."""
    var = f.horizontal_std_m ** 2
    cov = np.array([var, 0, 0, 0, var, 0, 0, 0, 0], dtype=float)
    return kit.make(NAVSATFIX, header=header(kit, f.time_s, frame_id),
                    status=navsat_status(kit, STATUS_FIX, SERVICE_GPS),
                    latitude=f.latitude_deg, longitude=f.longitude_deg, altitude=math.nan,
                    position_covariance=cov,
                    position_covariance_type=COVARIANCE_TYPE_DIAGONAL_KNOWN)


@adapts(NAVSATFIX)
def gps_fix_from_msg(msg, frame_id: str | None = GPS_FRAME) -> GpsFix:
    """GpsFix of a NavSatFix. Status NO_FIX raises ("no_data"); covariance type UNKNOWN
    gives the default horizontal std DEFAULT_GPS_STD_M; otherwise the std is the root
    mean of the east and north variances."""
    expect_type(msg, NAVSATFIX)
    t = header_time_s(msg, NAVSATFIX, frame_id)
    status = int(msg.status.status)
    if status < STATUS_FIX:
        raise MessageAdapterError(f"status {status}: no fix", reason="no_data",
                                  msgtype=NAVSATFIX)
    lat = finite(NAVSATFIX, "latitude", msg.latitude)
    lon = finite(NAVSATFIX, "longitude", msg.longitude)
    cov = float_array(NAVSATFIX, "position_covariance", msg.position_covariance, 9)
    kind = int(msg.position_covariance_type)
    if kind == COVARIANCE_TYPE_UNKNOWN:
        std = DEFAULT_GPS_STD_M
    elif kind in (COVARIANCE_TYPE_APPROXIMATED, COVARIANCE_TYPE_DIAGONAL_KNOWN,
                  COVARIANCE_TYPE_KNOWN):
        horizontal = [finite(NAVSATFIX, f"position_covariance[{i}]", cov[i]) for i in (0, 4)]
        if min(horizontal) <= 0:
            raise MessageAdapterError(f"horizontal variances {horizontal} must be > 0",
                                      reason="invalid_value", msgtype=NAVSATFIX)
        std = math.sqrt(horizontal[0]) if horizontal[0] == horizontal[1] \
            else math.sqrt(0.5 * (horizontal[0] + horizontal[1]))
    else:
        raise MessageAdapterError(f"position_covariance_type {kind} is not 0..3",
                                  reason="invalid_value", msgtype=NAVSATFIX)
    return GpsFix(time_s=t, latitude_deg=lat, longitude_deg=lon, horizontal_std_m=std)
