"""Navigation outputs: GliderState <-> nav_msgs/Odometry, GliderState -> NavSatFix,
Track -> nav_msgs/Path.

Odometry (REP-105): header.frame_id ``map``, child_frame_id ``base_link``.
- pose.position = (east, north, -depth) m in map; orientation = attitude quaternion
  (frames.quaternion_from_attitude), or identity when the state has no attitude.
- pose.covariance (6x6 row-major, x y z rotX rotY rotZ): the east/north block of the
  state covariance; z variance 0 (depth is measured, accuracy not stated); rotation
  variances 0 when the attitude is known (sensor value, accuracy not stated), -1 when
  it is not (orientation not estimated: ignore it). When the position is not anchored
  (no GPS fix yet) the x and y variances are -1 (no position estimate; x/y are relative
  to where the estimator started) and the x-y cross terms 0.
- twist: over-ground velocity *expressed in base_link*: v_body = R^T v_enu with R the
  attitude rotation (identity without attitude, so then base_link axes = ENU). v_enu's
  up component is the caller's `velocity_up_m_s` (the depth rate, default 0) with
  variance `velocity_up_variance` (default 0). twist.covariance linear block =
  R^T C_enu R; angular velocity not estimated: zeros with variances -1.
- `state_from_odometry` inverts this; the pose/velocity cross-covariance of the state
  is not carried by Odometry and comes back as 0; an unanchored position comes back
  with variance `UNANCHORED_POSITION_VARIANCE_M2`; the attitude gets the stamp's time.
"""

from __future__ import annotations

import math

import numpy as np

from glider_adcp_nav import frames
from glider_adcp_nav.geodesy import LocalTangentPlane
from glider_adcp_nav.types import Attitude, GliderState

from .convert import (COVARIANCE_TYPE_KNOWN, COVARIANCE_TYPE_UNKNOWN, NAVSATFIX,
                      NOT_MEASURED, SERVICE_UNKNOWN, STATUS_FIX, STATUS_NO_FIX, adapts,
                      attitude_from_quaternion_msg, expect_type, finite, float_array, header,
                      header_time_s, navsat_status)
from .errors import MessageAdapterError
from .topics import BASE_FRAME, MAP_FRAME

ODOMETRY = "nav_msgs/msg/Odometry"
PATH = "nav_msgs/msg/Path"
#: Position variance (m^2) given to a state read from an Odometry whose position is
#: marked unanchored (-1): a placeholder meaning "unknown", ~1000 km one-sigma.
UNANCHORED_POSITION_VARIANCE_M2 = 1e12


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
                      child_frame_id: str = BASE_FRAME, *, velocity_up_m_s: float = 0.0,
                      velocity_up_variance: float = 0.0):
    """nav_msgs/Odometry of a state (conventions in the module docstring)."""
    up = finite(ODOMETRY, "velocity_up_m_s", velocity_up_m_s)
    up_var = finite(ODOMETRY, "velocity_up_variance", velocity_up_variance)
    c = state.covariance
    pose_cov = np.zeros((6, 6))
    if state.position_anchored:
        pose_cov[:2, :2] = c[:2, :2]
    else:
        pose_cov[0, 0] = pose_cov[1, 1] = NOT_MEASURED
    rot_var = 0.0 if state.attitude is not None else NOT_MEASURED
    pose_cov[3, 3] = pose_cov[4, 4] = pose_cov[5, 5] = rot_var
    r = _rotation(state.attitude)
    v_enu = np.array([state.velocity_east_m_s, state.velocity_north_m_s, up])
    c_enu = np.zeros((3, 3))
    c_enu[:2, :2] = c[2:4, 2:4]
    c_enu[2, 2] = up_var
    twist_cov = np.zeros((6, 6))
    twist_cov[:3, :3] = r.T @ c_enu @ r
    twist_cov[3, 3] = twist_cov[4, 4] = twist_cov[5, 5] = NOT_MEASURED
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
    if pose_cov[3, 3] == NOT_MEASURED:
        attitude = None
    else:
        attitude = attitude_from_quaternion_msg(ODOMETRY, t, msg.pose.pose.orientation)
    r = _rotation(attitude)
    lin = msg.twist.twist.linear
    v_body = np.array([finite(ODOMETRY, f"twist.linear.{c}", getattr(lin, c)) for c in "xyz"])
    v_enu = r @ v_body
    c_enu = r @ twist_cov[:3, :3] @ r.T
    cov = np.zeros((4, 4))
    anchored = not (pose_cov[0, 0] == NOT_MEASURED and pose_cov[1, 1] == NOT_MEASURED)
    if anchored:
        cov[:2, :2] = pose_cov[:2, :2]
    else:
        cov[0, 0] = cov[1, 1] = UNANCHORED_POSITION_VARIANCE_M2
    cov[2:, 2:] = 0.5 * (c_enu[:2, :2] + c_enu[:2, :2].T)
    return GliderState(time_s=t, east_m=x, north_m=y, depth_m=-z,
                       velocity_east_m_s=float(v_enu[0]), velocity_north_m_s=float(v_enu[1]),
                       covariance=cov, position_anchored=anchored,
                       datum_latitude_deg=datum_latitude_deg,
                       datum_longitude_deg=datum_longitude_deg, attitude=attitude)


def state_to_navsatfix(kit, state: GliderState, frame_id: str = BASE_FRAME):
    """Estimated position as a NavSatFix.

    latitude/longitude from east/north about the state's datum (NaN when it has none);
    altitude = -depth (m relative to the sea surface; the geoid is not applied).
    Anchored position with a datum: status FIX, position_covariance = the east/north
    covariance (vertical 0 = measured depth, accuracy not stated), type KNOWN.
    Otherwise (no GPS fix yet): status NO_FIX, covariance zeros, type UNKNOWN.
    """
    has_datum = math.isfinite(state.datum_latitude_deg) and \
        math.isfinite(state.datum_longitude_deg)
    if has_datum:
        plane = LocalTangentPlane(state.datum_latitude_deg, state.datum_longitude_deg)
        lat, lon = (float(v) for v in plane.to_geodetic(state.east_m, state.north_m))
    else:
        lat = lon = math.nan
    cov = np.zeros((3, 3))
    if state.position_anchored and has_datum:
        status, kind = STATUS_FIX, COVARIANCE_TYPE_KNOWN
        cov[:2, :2] = state.covariance[:2, :2]
    else:
        status, kind = STATUS_NO_FIX, COVARIANCE_TYPE_UNKNOWN
    return kit.make(NAVSATFIX, header=header(kit, state.time_s, frame_id),
                    status=navsat_status(kit, status, SERVICE_UNKNOWN),
                    latitude=lat, longitude=lon, altitude=-state.depth_m,
                    position_covariance=cov.reshape(-1), position_covariance_type=kind)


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
