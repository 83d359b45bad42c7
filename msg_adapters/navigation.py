"""Navigation outputs: GliderState <-> nav_msgs/Odometry, GliderState -> NavSatFix,
Track -> nav_msgs/Path.

Covariances never hold -1 or 0 on a diagonal (robot_localization reads -1 as 1 and 0 as
1e-9, i.e. as measured): what is not estimated gets `UNKNOWN_VARIANCE` (1e12, in the
quantity's own units squared: a fusing filter gives it no weight). docs/topics.md.

Odometry (REP-105): header.frame_id ``map``, child_frame_id ``base_link``.
- pose.position = (east, north, -depth) m in map; orientation = attitude quaternion
  (frames.quaternion_from_attitude), or identity when the state has no attitude.
- pose.covariance (6x6 row-major, x y z rotX rotY rotZ): x/y = the east/north block of
  the state covariance, or UNKNOWN_VARIANCE (cross terms 0) when the position is not
  anchored (no GPS fix yet); z = the depth variance the caller gives (from the pressure
  input); rotation = the attitude covariance the caller gives, or UNKNOWN_VARIANCE
  without an attitude.
- twist: over-ground velocity *expressed in base_link*: v_body = R^T v_enu with R the
  attitude rotation (identity without attitude). v_enu's up component is the caller's
  `velocity_up_m_s` (the depth rate) with `velocity_up_variance` (default unknown).
  twist.covariance linear block = R^T C_enu R; angular velocity not estimated:
  UNKNOWN_VARIANCE.
- `state_from_odometry` inverts this; the pose/velocity cross-covariance of the state
  is not carried by Odometry and comes back as 0; the attitude gets the stamp's time.
"""

from __future__ import annotations

import math

import numpy as np

from glider_adcp_nav import frames
from glider_adcp_nav.geodesy import LocalTangentPlane
from glider_adcp_nav.types import Attitude, GliderState

from .convert import (
    COVARIANCE_TYPE_APPROXIMATED,
    COVARIANCE_TYPE_KNOWN,
    COVARIANCE_TYPE_UNKNOWN,
    NAVSATFIX,
    NOT_MEASURED,
    SERVICE_UNKNOWN,
    STATUS_FIX,
    STATUS_NO_FIX,
    adapts,
    attitude_from_quaternion_msg,
    expect_type,
    finite,
    float_array,
    header,
    header_time_s,
    navsat_status,
)
from .errors import MessageAdapterError
from .topics import BASE_FRAME, MAP_FRAME

ODOMETRY = "nav_msgs/msg/Odometry"
PATH = "nav_msgs/msg/Path"
#: Variance of a quantity that is not estimated (position before the first GPS fix,
#: attitude without an attitude input, angular velocity, ...), in its units squared
#: (m^2, rad^2, (m/s)^2): ~1000 km, 1e6 rad, 1e6 m/s one-sigma. A variance at or above
#: it means "unknown" to the readers here.
UNKNOWN_VARIANCE = 1e12
#: Kept name: the position variance of an unanchored state.
UNANCHORED_POSITION_VARIANCE_M2 = UNKNOWN_VARIANCE
#: Used when the depth input states no variance: ~0.1 % of a 500 dbar full-scale glider
#: pressure sensor, one-sigma [m]. The nodes' `default_depth_std_m` defaults to it.
DEFAULT_DEPTH_STD_M = 0.5
#: Used when the attitude input states no covariance: a glider compass's heading
#: accuracy (~2 deg), one-sigma, each axis [rad]. Node parameter `default_attitude_std_rad`.
DEFAULT_ATTITUDE_STD_RAD = 0.035


def _variance(msgtype: str, name: str, value) -> float:
    """A stated variance (> 0 and finite), or UNKNOWN_VARIANCE for NaN / not stated."""
    v = float(value)
    if math.isnan(v) or v >= UNKNOWN_VARIANCE:
        return UNKNOWN_VARIANCE
    if not (math.isfinite(v) and v > 0):
        raise MessageAdapterError(f"{name} {value!r} must be > 0 (or NaN: unknown)",
                                  reason="invalid_value", msgtype=msgtype)
    return v


def _rotation(state_or_attitude) -> np.ndarray:
    a = state_or_attitude
    if a is None:
        return np.eye(3)
    return frames.rotation_matrix_from_attitude(a.yaw_rad, a.pitch_rad, a.roll_rad)


def _quaternion(kit, attitude: Attitude | None):
    x, y, z, w = (0.0, 0.0, 0.0, 1.0) if attitude is None else \
        frames.quaternion_from_attitude(attitude.yaw_rad, attitude.pitch_rad, attitude.roll_rad)
    return kit.make("geometry_msgs/msg/Quaternion", x=x, y=y, z=z, w=w)


def _point(kit, x, y, z):
    return kit.make("geometry_msgs/msg/Point", x=float(x), y=float(y), z=float(z))


def _vector(kit, v):
    return kit.make("geometry_msgs/msg/Vector3", x=float(v[0]), y=float(v[1]), z=float(v[2]))


def state_to_odometry(kit, state: GliderState, frame_id: str = MAP_FRAME,
                      child_frame_id: str = BASE_FRAME, *,
                      depth_variance_m2: float = DEFAULT_DEPTH_STD_M ** 2,
                      attitude_covariance=None, velocity_up_m_s: float = 0.0,
                      velocity_up_variance: float = math.nan):
    """nav_msgs/Odometry of a state (conventions in the module docstring).

    `depth_variance_m2` (m^2), `velocity_up_variance` ((m/s)^2): NaN = unknown.
    `attitude_covariance`: 3x3 rad^2 of the attitude (None: DEFAULT_ATTITUDE_STD_RAD^2
    on the diagonal when the state has an attitude)."""
    up = finite(ODOMETRY, "velocity_up_m_s", velocity_up_m_s)
    up_var = _variance(ODOMETRY, "velocity_up_variance", velocity_up_variance)
    c = state.covariance
    pose_cov = np.zeros((6, 6))
    if state.position_anchored:
        pose_cov[:2, :2] = c[:2, :2]
    else:
        pose_cov[0, 0] = pose_cov[1, 1] = UNKNOWN_VARIANCE
    pose_cov[2, 2] = _variance(ODOMETRY, "depth_variance_m2", depth_variance_m2)
    if state.attitude is None:
        pose_cov[3:, 3:] = np.eye(3) * UNKNOWN_VARIANCE
    elif attitude_covariance is None:
        pose_cov[3:, 3:] = np.eye(3) * DEFAULT_ATTITUDE_STD_RAD ** 2
    else:
        rot = float_array(ODOMETRY, "attitude_covariance", attitude_covariance, 9).reshape(3, 3)
        for i in range(3):
            _variance(ODOMETRY, f"attitude_covariance[{i}][{i}]", rot[i, i])
        pose_cov[3:, 3:] = rot
    r = _rotation(state.attitude)
    v_enu = np.array([state.velocity_east_m_s, state.velocity_north_m_s, up])
    c_enu = np.zeros((3, 3))
    c_enu[:2, :2] = c[2:4, 2:4]
    c_enu[2, 2] = up_var
    twist_cov = np.zeros((6, 6))
    twist_cov[:3, :3] = r.T @ c_enu @ r
    twist_cov[3:, 3:] = np.eye(3) * UNKNOWN_VARIANCE
    pose = kit.make("geometry_msgs/msg/Pose",
                    position=_point(kit, state.east_m, state.north_m, -state.depth_m),
                    orientation=_quaternion(kit, state.attitude))
    twist = kit.make("geometry_msgs/msg/Twist", linear=_vector(kit, r.T @ v_enu),
                     angular=_vector(kit, (0.0, 0.0, 0.0)))
    return kit.make(
        ODOMETRY, header=header(kit, state.time_s, frame_id), child_frame_id=child_frame_id,
        pose=kit.make("geometry_msgs/msg/PoseWithCovariance", pose=pose,
                      covariance=pose_cov.reshape(-1)),
        twist=kit.make("geometry_msgs/msg/TwistWithCovariance", twist=twist,
                       covariance=twist_cov.reshape(-1)))


@adapts(ODOMETRY)
def state_from_odometry(msg, frame_id: str | None = MAP_FRAME,
                        child_frame_id: str | None = BASE_FRAME, *,
                        datum_latitude_deg: float = math.nan,
                        datum_longitude_deg: float = math.nan) -> GliderState:
    """GliderState of an Odometry written by `state_to_odometry` (the map datum is not
    in the message: pass it)."""
    expect_type(msg, ODOMETRY)
    t = header_time_s(msg, ODOMETRY, frame_id)
    if child_frame_id is not None and str(msg.child_frame_id) != child_frame_id:
        raise MessageAdapterError(f"child_frame_id {msg.child_frame_id!r}, expected "
                                  f"{child_frame_id!r}", reason="wrong_frame_id",
                                  msgtype=ODOMETRY)
    pose_cov = float_array(ODOMETRY, "pose.covariance", msg.pose.covariance, 36).reshape(6, 6)
    twist_cov = float_array(ODOMETRY, "twist.covariance", msg.twist.covariance,
                            36).reshape(6, 6)
    pos = msg.pose.pose.position
    x, y, z = (finite(ODOMETRY, f"pose.position.{c}", getattr(pos, c)) for c in "xyz")
    if pose_cov[3, 3] >= UNKNOWN_VARIANCE or pose_cov[3, 3] == NOT_MEASURED:
        attitude = None
    else:
        attitude = attitude_from_quaternion_msg(ODOMETRY, t, msg.pose.pose.orientation)
    r = _rotation(attitude)
    lin = msg.twist.twist.linear
    v_body = np.array([finite(ODOMETRY, f"twist.linear.{c}", getattr(lin, c)) for c in "xyz"])
    v_enu = r @ v_body
    c_enu = r @ twist_cov[:3, :3] @ r.T
    cov = np.zeros((4, 4))
    # -1: Odometry written before UNKNOWN_VARIANCE replaced it (older bags)
    anchored = not all(v >= UNKNOWN_VARIANCE or v == NOT_MEASURED
                       for v in (pose_cov[0, 0], pose_cov[1, 1]))
    if anchored:
        cov[:2, :2] = pose_cov[:2, :2]
    else:
        cov[0, 0] = cov[1, 1] = UNANCHORED_POSITION_VARIANCE_M2
    cov[2:, 2:] = 0.5 * (c_enu[:2, :2] + c_enu[:2, :2].T)
    # (with an unknown up velocity and a pitched attitude c_enu's horizontal block is
    # the body covariance rotated back: exact, up to the huge variance's rounding)
    return GliderState(time_s=t, east_m=x, north_m=y, depth_m=-z,
                       velocity_east_m_s=float(v_enu[0]), velocity_north_m_s=float(v_enu[1]),
                       covariance=cov, position_anchored=anchored,
                       datum_latitude_deg=datum_latitude_deg,
                       datum_longitude_deg=datum_longitude_deg, attitude=attitude)


def state_to_navsatfix(kit, state: GliderState, frame_id: str = BASE_FRAME, *,
                       depth_variance_m2: float = DEFAULT_DEPTH_STD_M ** 2):
    """Estimated position as a NavSatFix.

    latitude/longitude from east/north about the state's datum (NaN when it has none);
    altitude = -depth (m relative to the sea surface; the geoid is not applied), its
    variance `depth_variance_m2` (NaN: unknown). Anchored position with a datum: status
    FIX, position_covariance = the east/north covariance, type KNOWN. Otherwise (no GPS
    fix yet): status NO_FIX, horizontal variances UNKNOWN_VARIANCE, type APPROXIMATED.
    """
    has_datum = math.isfinite(state.datum_latitude_deg) and \
        math.isfinite(state.datum_longitude_deg)
    if has_datum:
        plane = LocalTangentPlane(state.datum_latitude_deg, state.datum_longitude_deg)
        lat, lon = (float(v) for v in plane.to_geodetic(state.east_m, state.north_m))
    else:
        lat = lon = math.nan
    cov = np.zeros((3, 3))
    cov[2, 2] = _variance(NAVSATFIX, "depth_variance_m2", depth_variance_m2)
    if state.position_anchored and has_datum:
        status, kind = STATUS_FIX, COVARIANCE_TYPE_KNOWN
        cov[:2, :2] = state.covariance[:2, :2]
    else:
        status, kind = STATUS_NO_FIX, COVARIANCE_TYPE_APPROXIMATED
        cov[0, 0] = cov[1, 1] = UNKNOWN_VARIANCE
    return kit.make(NAVSATFIX, header=header(kit, state.time_s, frame_id),
                    status=navsat_status(kit, status, SERVICE_UNKNOWN),
                    latitude=lat, longitude=lon, altitude=-state.depth_m,
                    position_covariance=cov.reshape(-1), position_covariance_type=kind)


def datum_to_navsatfix(kit, time_s: float, latitude_deg: float, longitude_deg: float,
                       frame_id: str = MAP_FRAME):
    """The map datum (origin of the local ENU plane) as a NavSatFix on `datum`: status
    FIX, altitude 0 (the sea surface), covariance type UNKNOWN (a definition, not a
    measurement), stamped with the time from which it holds."""
    lat = finite(NAVSATFIX, "latitude", latitude_deg)
    lon = finite(NAVSATFIX, "longitude", longitude_deg)
    return kit.make(NAVSATFIX, header=header(kit, time_s, frame_id),
                    status=navsat_status(kit, STATUS_FIX, SERVICE_UNKNOWN),
                    latitude=lat, longitude=lon, altitude=0.0,
                    position_covariance=np.zeros(9),
                    position_covariance_type=COVARIANCE_TYPE_UNKNOWN)


@adapts(NAVSATFIX)
def datum_from_navsatfix(msg, frame_id: str | None = MAP_FRAME) -> tuple[float, float, float]:
    """(time_s, latitude_deg, longitude_deg) of a `datum` message."""
    expect_type(msg, NAVSATFIX)
    t = header_time_s(msg, NAVSATFIX, frame_id)
    lat = finite(NAVSATFIX, "latitude", msg.latitude)
    lon = finite(NAVSATFIX, "longitude", msg.longitude)
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise MessageAdapterError(f"datum ({lat}, {lon}) outside WGS84 ranges",
                                  reason="invalid_value", msgtype=NAVSATFIX)
    return t, lat, lon


# --- Track -> Path ----------------------------------------------------------------------

def track_positions_in_map(track, datum_latitude_deg: float, datum_longitude_deg: float,
                           map_datum_deg: tuple[float, float] | None = None):
    """(east, north) of a track about the map datum. The track is about its own datum;
    when `map_datum_deg` (lat, lon) is given and differs, positions are re-expressed."""
    east, north = np.asarray(track.east_m, float), np.asarray(track.north_m, float)
    if map_datum_deg is None or tuple(map_datum_deg) == (datum_latitude_deg,
                                                         datum_longitude_deg):
        return east, north
    if not (math.isfinite(datum_latitude_deg) and math.isfinite(datum_longitude_deg)):
        raise MessageAdapterError("the track has no datum, cannot move it to the map datum "
                                  f"{map_datum_deg}", reason="invalid_value", msgtype=PATH)
    lat, lon = LocalTangentPlane(datum_latitude_deg, datum_longitude_deg).to_geodetic(east, north)
    return LocalTangentPlane(*map_datum_deg).to_enu(lat, lon)


def track_to_path(kit, track, datum_latitude_deg: float = math.nan,
                  datum_longitude_deg: float = math.nan, *,
                  map_datum_deg: tuple[float, float] | None = None, frame_id: str = MAP_FRAME):
    """nav_msgs/Path of a Track: one PoseStamped per sample with finite time and
    position (others are left out), position (east, north, -depth), orientation the
    course over ground (yaw of the OTG velocity; identity where it is zero or NaN).
    The Path stamp is the last pose's time."""
    east, north = track_positions_in_map(track, datum_latitude_deg, datum_longitude_deg,
                                         map_datum_deg)
    t = np.asarray(track.time_s, float)
    depth = np.asarray(track.glider_depth_m, float)
    ve = np.asarray(track.velocity_otg_east_m_s, float)
    vn = np.asarray(track.velocity_otg_north_m_s, float)
    keep = np.isfinite(t) & np.isfinite(east) & np.isfinite(north) & np.isfinite(depth)
    if not keep.any():
        raise MessageAdapterError("track has no sample with finite time and position",
                                  reason="empty", msgtype=PATH)
    poses = []
    for i in np.flatnonzero(keep):
        moving = np.isfinite(ve[i]) and np.isfinite(vn[i]) and (ve[i] != 0 or vn[i] != 0)
        yaw = math.atan2(vn[i], ve[i]) if moving else 0.0
        q = frames.quaternion_from_attitude(yaw, 0.0, 0.0)
        pose = kit.make("geometry_msgs/msg/Pose",
                        position=_point(kit, east[i], north[i], -depth[i]),
                        orientation=kit.make("geometry_msgs/msg/Quaternion", x=q[0], y=q[1],
                                             z=q[2], w=q[3]))
        poses.append(kit.make("geometry_msgs/msg/PoseStamped",
                              header=header(kit, float(t[i]), frame_id), pose=pose))
    return kit.make(PATH, header=header(kit, float(t[keep][-1]), frame_id), poses=poses)
