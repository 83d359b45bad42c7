"""msg_adapters: property-based round trips on both front ends (rclpy and rosbags),
CDR interoperability between them, and every malformed-message path.

Tolerances: float32 PointCloud2 fields are compared *exactly* against the float32
rounding of the input (that is the field's precision); float64 fields exactly, except
where a rotation or an iterative inverse sits in between (bounds given where used).
"""

from __future__ import annotations

import math
from dataclasses import astuple, replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message

from glider_adcp_nav import seawater
from glider_adcp_nav.errors import ValidationError
from glider_adcp_nav.estimators.result import Track
from glider_adcp_nav.geodesy import LocalTangentPlane
from glider_adcp_nav.types import (
    MAX_PLAUSIBLE_DEPTH_M,
    MIN_PLAUSIBLE_DEPTH_M,
    MIN_PLAUSIBLE_TIME_S,
    PROFILE_LABELS,
    AdcpEnsemble,
    Attitude,
    CurrentProfile,
    DepthSample,
    GliderState,
    GpsFix,
    TtwSample,
)
from msg_adapters import (
    ENSEMBLE_FIELDS,
    QOS_PROFILES,
    TOPICS,
    MessageAdapterError,
    bag,
    msgtype_of,
    ros,
    time_ns_from_time_s,
    time_s_from_time_ns,
    topic_name,
)
from msg_adapters.navigation import (
    DEFAULT_DEPTH_STD_M,
    UNANCHORED_POSITION_VARIANCE_M2,
    UNKNOWN_VARIANCE,
)
from msg_adapters.profiles import PROFILE_FIELDS, TABLE_COLUMNS

FRONT_ENDS = pytest.mark.parametrize("m", [ros, bag], ids=["rclpy", "rosbags"])
PROPERTY = settings(max_examples=50, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])
T0 = 1.7e9

# --- strategies --------------------------------------------------------------------------
times = st.floats(min_value=MIN_PLAUSIBLE_TIME_S, max_value=2.1e9)  # int32 sec ends 2038


def maybe_nan(strategy):
    return st.one_of(strategy, st.just(math.nan))


speeds = st.floats(-5.0, 5.0)
# Pressure <-> depth is not exact to the last bit (~1e-15 relative): a depth exactly on
# a plausibility limit may come back a hair outside it and be rejected, rightly.
depths = st.floats(MIN_PLAUSIBLE_DEPTH_M + 1e-6, MAX_PLAUSIBLE_DEPTH_M - 1e-6)


@st.composite
def ensembles(draw):
    n = draw(st.integers(1, 40))
    arr = lambda s: np.array(draw(st.lists(s, min_size=n, max_size=n)))  # noqa: E731
    return AdcpEnsemble(time_s=draw(times), cell_depth_m=arr(depths),
                        cell_range_m=arr(st.floats(1e-3, 1000.0)),
                        velocity_east_m_s=arr(maybe_nan(speeds)),
                        velocity_north_m_s=arr(maybe_nan(speeds)),
                        velocity_up_m_s=arr(maybe_nan(speeds)),
                        quality=arr(maybe_nan(st.floats(0.0, 1.0))))


attitudes = st.builds(Attitude, time_s=times, yaw_rad=st.floats(-math.pi, math.pi),
                      pitch_rad=st.floats(-1.4, 1.4), roll_rad=st.floats(-math.pi, math.pi))
ttw_samples = st.builds(TtwSample, time_s=times, velocity_east_m_s=speeds,
                        velocity_north_m_s=speeds, velocity_up_m_s=maybe_nan(speeds))
gps_fixes = st.builds(GpsFix, time_s=times, latitude_deg=st.floats(-90, 90),
                      longitude_deg=st.floats(-180, 180),
                      horizontal_std_m=st.floats(1e-3, 1e5))


@st.composite
def profiles(draw, label=None):
    n = draw(st.integers(1, 30))
    steps = draw(st.lists(st.floats(0.5, 50.0), min_size=n, max_size=n))
    depth = draw(st.floats(-10.0, 100.0)) + np.cumsum(steps) - steps[0]
    arr = lambda s: np.array(draw(st.lists(s, min_size=n, max_size=n)))  # noqa: E731
    return CurrentProfile(time_s=draw(times), depth_m=depth,
                          velocity_east_m_s=arr(maybe_nan(speeds)),
                          velocity_north_m_s=arr(maybe_nan(speeds)),
                          std_east_m_s=arr(maybe_nan(st.floats(0.0, 1e3))),
                          std_north_m_s=arr(maybe_nan(st.floats(0.0, 1e3))),
                          observation_count=arr(st.integers(0, 2**32 - 1)),
                          label=label or draw(st.sampled_from(PROFILE_LABELS)))


@st.composite
def states(draw):
    low = np.tril(np.array(draw(st.lists(st.floats(-10, 10), min_size=16, max_size=16)))
                .reshape(4, 4))
    cov = low @ low.T + np.eye(4) * 1e-6
    # 4.99 not 5: a speed at the plausibility limit may exceed it by one ulp after the
    # body-frame rotation and back, which the core then (rightly) rejects.
    v = st.floats(-4.99, 4.99)
    return GliderState(time_s=draw(times), east_m=draw(st.floats(-1e5, 1e5)),
                       north_m=draw(st.floats(-1e5, 1e5)), depth_m=draw(depths),
                       velocity_east_m_s=draw(v), velocity_north_m_s=draw(v), covariance=cov,
                       position_anchored=draw(st.booleans()),
                       datum_latitude_deg=draw(st.floats(-80, 80)),
                       datum_longitude_deg=draw(st.floats(-180, 180)),
                       attitude=draw(st.one_of(st.none(), attitudes)))


def f32(a):
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def ensemble(n=3, t=T0) -> AdcpEnsemble:
    return AdcpEnsemble(t, np.arange(1.0, n + 1) * 2, np.arange(1.0, n + 1),
                        np.full(n, 0.1), np.full(n, -0.2), np.zeros(n), np.full(n, 0.9))


def angle_diff(a, b):
    return abs(math.remainder(a - b, 2 * math.pi))


def assert_same_profile(got: CurrentProfile, want: CurrentProfile, cast=f32):
    assert got.label == want.label
    for attr in ("depth_m", "velocity_east_m_s", "velocity_north_m_s", "std_east_m_s",
                 "std_north_m_s"):
        np.testing.assert_array_equal(getattr(got, attr), cast(getattr(want, attr)),
                                      err_msg=attr)
    np.testing.assert_array_equal(got.observation_count, want.observation_count)


# --- time ----------------------------------------------------------------------------------

@PROPERTY
@given(t=times)
def test_time_s_to_ns_and_back_is_exact_and_nearest_ns(t):
    ns = time_ns_from_time_s(t)
    assert time_s_from_time_ns(ns) == t
    # nearest ns: the float is within half a ns of ns/1e9 (exact rational arithmetic)
    from fractions import Fraction
    assert abs(Fraction(t) * 10**9 - ns) <= Fraction(1, 2)


@FRONT_ENDS
@PROPERTY
@given(ns=st.integers(1, (2**31 - 1) * 10**9 + 999_999_999))
def test_stamp_ns_round_trip_exact(m, ns):
    stamp = m.stamp_from_time_ns(ns)
    assert 0 <= stamp.nanosec < 10**9
    assert m.time_ns_from_stamp(stamp) == ns


@FRONT_ENDS
@pytest.mark.parametrize("sec,nanosec,match", [(0, 0, "zero or negative"),
                                               (-5, 0, "zero or negative"),
                                               (10, 10**9, "outside")])
def test_bad_stamps_raise(m, sec, nanosec, match):
    stamp = bag.KIT.make("builtin_interfaces/msg/Time", sec=sec, nanosec=nanosec)
    with pytest.raises(MessageAdapterError, match=match) as info:
        m.time_s_from_stamp(stamp)
    assert info.value.reason == "bad_stamp"


def test_time_beyond_int32_seconds_raises():
    with pytest.raises(MessageAdapterError, match="does not fit"):
        bag.stamp_from_time_s(2**31 + 10.0)


# --- inputs: property round trips ----------------------------------------------------------

@pytest.mark.slow
@FRONT_ENDS
@PROPERTY
@given(e=ensembles())
def test_ensemble_round_trip(m, e):
    msg = m.ensemble_to_msg(e)
    assert msg.header.frame_id == "map" and msg.height == 1 and msg.width == e.n_cells
    assert [f.name for f in msg.fields] == list(ENSEMBLE_FIELDS)
    got = m.ensemble_from_msg(msg)
    assert got.time_s == e.time_s
    for attr in ("cell_depth_m", "cell_range_m", "velocity_east_m_s", "velocity_north_m_s",
                 "velocity_up_m_s", "quality"):
        np.testing.assert_array_equal(getattr(got, attr), f32(getattr(e, attr)), err_msg=attr)
    assert msg.is_dense == bool(np.all(np.isfinite(
        np.concatenate([e.velocity_east_m_s, e.velocity_north_m_s, e.velocity_up_m_s,
                        e.quality]))))


@FRONT_ENDS
@PROPERTY
@given(a=attitudes)
def test_attitude_round_trip(m, a):
    msg = m.attitude_to_msg(a)
    assert msg.header.frame_id == "base_link"
    assert msg.angular_velocity_covariance[0] == -1 and msg.linear_acceleration_covariance[0] == -1
    got = m.attitude_from_msg(msg)
    assert got.time_s == a.time_s
    # |pitch| <= 1.4 rad keeps 1/cos(pitch) < 6: quaternion round trip error ~1e-15 rad
    assert angle_diff(got.pitch_rad, a.pitch_rad) < 1e-9
    assert angle_diff(got.yaw_rad, a.yaw_rad) < 1e-9
    assert angle_diff(got.roll_rad, a.roll_rad) < 1e-9


@FRONT_ENDS
@PROPERTY
@given(d=st.builds(DepthSample, time_s=times, depth_m=depths), lat=st.floats(-90, 90))
def test_depth_round_trip(m, d, lat):
    msg = m.depth_to_msg(d, lat)
    # FluidPressure is absolute: sea pressure plus one standard atmosphere by default
    expected_pa = float(seawater.pressure_from_depth(d.depth_m, lat)) * 1e4
    assert msg.fluid_pressure == expected_pa + 101325.0
    got = m.depth_from_msg(msg, lat)
    assert got.time_s == d.time_s
    # Newton inverse of UNESCO 1983 converges to float64 rounding: 1e-9 m at 11 km
    # is ~1e4 ulps of slack
    assert abs(got.depth_m - d.depth_m) < 1e-9
    sea = m.depth_to_msg(d, lat, pressure_offset_pa=0.0)
    assert sea.fluid_pressure == expected_pa
    assert abs(m.depth_from_msg(sea, lat, pressure_offset_pa=0.0).depth_m - d.depth_m) < 1e-9


def test_depth_variance_from_the_pressure_variance():
    d = DepthSample(T0, 200.0)
    assert math.isnan(ros.depth_variance_from_msg(ros.depth_to_msg(d, 45.0), 45.0))
    msg = ros.depth_to_msg(d, 45.0, variance_pa2=1e8)  # 1e4 Pa = ~1 dbar one sigma
    var = ros.depth_variance_from_msg(msg, 45.0)
    assert 0.98 ** 2 < var < 1.0  # ~0.99 m per dbar
    with pytest.raises(MessageAdapterError, match="pressure_offset_pa"):
        ros.depth_from_msg(msg, 45.0, pressure_offset_pa=-1.0)


@FRONT_ENDS
@PROPERTY
@given(s=ttw_samples)
def test_ttw_round_trip_exact(m, s):
    msg = m.ttw_to_msg(s)
    assert msg.header.frame_id == "map"
    got = m.ttw_from_msg(msg)
    assert (got.time_s, got.velocity_east_m_s, got.velocity_north_m_s) == \
        (s.time_s, s.velocity_east_m_s, s.velocity_north_m_s)
    assert got.velocity_up_m_s == s.velocity_up_m_s or (
        math.isnan(got.velocity_up_m_s) and math.isnan(s.velocity_up_m_s))


@FRONT_ENDS
@PROPERTY
@given(f=gps_fixes)
def test_gps_fix_round_trip_exact(m, f):
    msg = m.gps_fix_to_msg(f)
    assert msg.header.frame_id == "gps" and msg.status.status == 0
    assert math.isnan(msg.altitude)
    assert m.gps_fix_from_msg(msg) == f  # sqrt(x*x) == x in IEEE arithmetic


def test_gps_fix_unknown_covariance_uses_core_default():
    msg = bag.gps_fix_to_msg(GpsFix(T0, 10.0, 20.0, 3.0))
    msg.position_covariance_type = 0
    assert bag.gps_fix_from_msg(msg).horizontal_std_m == GpsFix(T0, 0, 0).horizontal_std_m


# --- CDR interoperability: rclpy bytes read by rosbags and the reverse ---------------------

INPUT_CASES = [
    ("ensemble", ensemble(), (), "sensor_msgs/msg/PointCloud2"),
    ("attitude", Attitude(T0, 0.3, -0.4, 0.1), (), "sensor_msgs/msg/Imu"),
    ("depth", DepthSample(T0, 500.0), (45.0,), "sensor_msgs/msg/FluidPressure"),
    ("ttw", TtwSample(T0, 0.2, -0.1), (), "geometry_msgs/msg/TwistWithCovarianceStamped"),
    ("gps_fix", GpsFix(T0, 47.0, -122.0, 5.0), (), "sensor_msgs/msg/NavSatFix"),
]


@pytest.mark.parametrize("kind,sample,args,msgtype", INPUT_CASES, ids=[c[0] for c in INPUT_CASES])
def test_cdr_interoperability(kind, sample, args, msgtype):
    to_ros, from_ros = getattr(ros, f"{kind}_to_msg"), getattr(ros, f"{kind}_from_msg")
    to_bag, from_bag = getattr(bag, f"{kind}_to_msg"), getattr(bag, f"{kind}_from_msg")
    rclpy_bytes = serialize_message(to_ros(sample, *args))
    via_rosbags = from_bag(bag.deserialize(rclpy_bytes, msgtype), *args)
    rosbags_bytes = bag.serialize(to_bag(sample, *args))
    via_rclpy = from_ros(deserialize_message(rosbags_bytes, ros.message_class(msgtype)), *args)
    for got in (via_rosbags, via_rclpy):
        assert msgtype_of(to_ros(sample, *args)) == msgtype
        if kind == "ensemble":
            np.testing.assert_array_equal(got.velocity_north_m_s, f32(sample.velocity_north_m_s))
        elif kind == "attitude":
            assert got.yaw_rad == pytest.approx(sample.yaw_rad, abs=1e-12)
        elif kind == "depth":
            assert got.depth_m == pytest.approx(sample.depth_m, abs=1e-9)
        else:  # exact, NaN (unknown TTW up velocity) compared as equal
            np.testing.assert_equal(astuple(got), astuple(sample))


def _output_messages(m):
    p = CurrentProfile(T0, [5.0, 10.0], [0.1, np.nan], [0.0, np.nan], [0.01, np.nan],
                       [0.01, np.nan], [3, 0], "window")
    s = GliderState(T0, 1, 2, 10, 0.3, -0.2, np.eye(4), True, 47.0, -122.0,
                    Attitude(T0, 0.2, -0.3, 0.0))
    track = make_track()
    return {"profile_cloud": m.profile_to_cloud(p), "table": m.profile_to_table(p),
            "odometry": m.state_to_odometry(s), "fix": m.state_to_navsatfix(s),
            "path": m.track_to_path(track), "profile_markers": m.profile_markers(p, s),
            "diagnostics": m.diagnostics_to_msg("n", 1, "warn", {"a": 1.5}, T0)}


@pytest.mark.parametrize("name", ["profile_cloud", "table", "odometry", "fix", "path",
                                  "profile_markers", "diagnostics"])
def test_outputs_serialize_and_interoperate(name):
    """Every output publishes (rclpy CDR) and records (rosbags CDR); each side's bytes
    decode on the other into the same message (compared decoded, not byte-wise:
    the two serialisers differ in padding)."""
    from_ros = _output_messages(ros)[name]
    from_bag = _output_messages(bag)[name]
    msgtype = msgtype_of(from_ros)
    assert msgtype_of(from_bag) == msgtype
    decoded_by_rosbags = bag.deserialize(serialize_message(from_ros), msgtype)
    decoded_by_rclpy = deserialize_message(bag.serialize(from_bag), ros.message_class(msgtype))
    # nothing was lost on the way through the other side: compare with each side's own
    # round trip (float32 fields such as colours hold float64 values until serialised).
    # Decoded, not byte-wise: rclpy's CDR padding bytes are not deterministic (a Marker
    # once serialised differently from an equal one in the full suite).
    own_bag = bag.deserialize(bag.serialize(from_bag), msgtype)
    own_ros = deserialize_message(serialize_message(from_ros), ros.message_class(msgtype))
    np.testing.assert_equal(_as_tree(decoded_by_rosbags), _as_tree(own_bag))
    np.testing.assert_equal(_as_tree(decoded_by_rclpy), _as_tree(own_ros))
    np.testing.assert_equal(_as_tree(decoded_by_rclpy), _as_tree(decoded_by_rosbags))


def _as_tree(msg):
    """A message as nested dicts/lists of plain values, for either message kind."""
    if hasattr(msg, "get_fields_and_field_types"):
        names = list(msg.get_fields_and_field_types())
    elif hasattr(msg, "__msgtype__"):
        names = [f for f in msg.__dataclass_fields__ if not f.startswith("_")
                 and f.upper() != f]
    else:
        if isinstance(msg, (list, tuple)):
            return [_as_tree(v) for v in msg]
        if isinstance(msg, (bytes, bytearray)) and len(msg) == 1:
            return msg[0]  # rclpy octet
        if hasattr(msg, "__len__") and not isinstance(msg, str):
            return np.asarray(msg).tolist()
        return msg
    return {n: _as_tree(getattr(msg, n)) for n in names}


# --- outputs: property round trips ----------------------------------------------------------

@pytest.mark.slow
@FRONT_ENDS
@PROPERTY
@given(p=profiles())
def test_profile_cloud_and_table_round_trip(m, p):
    msg = m.profile_to_cloud(p)
    assert [f.name for f in msg.fields] == list(PROFILE_FIELDS)
    got = m.profile_from_cloud(msg)
    assert got.time_s == p.time_s
    assert_same_profile(got, p)
    table = m.profile_to_table(p)
    assert table.layout.dim[1].label == ",".join(TABLE_COLUMNS)
    assert table.layout.dim[0].size == p.n_bins
    got = m.profile_from_table(table)
    assert got.time_s == p.time_s
    assert_same_profile(got, p, cast=lambda a: np.asarray(a, float))  # float64: exact


@FRONT_ENDS
@PROPERTY
@given(ps=st.lists(st.sampled_from(PROFILE_LABELS), min_size=1, max_size=3, unique=True)
       .flatmap(lambda labels: st.tuples(*[profiles(label=lab) for lab in labels])))
@pytest.mark.slow
def test_several_profiles_round_trip(m, ps):
    cloud = m.profiles_to_cloud(ps)
    assert m.time_s_from_stamp(cloud.header.stamp) == max(p.time_s for p in ps)
    got = m.profiles_from_cloud(cloud)
    assert [g.label for g in got] == [p.label for p in ps]
    for g, p in zip(got, ps):
        assert_same_profile(g, p)
    got = m.profiles_from_table(m.profiles_to_table(ps))
    for g, p in zip(got, ps):
        assert g.time_s == p.time_s  # the table keeps each profile's own time
        assert_same_profile(g, p, cast=lambda a: np.asarray(a, float))


@FRONT_ENDS
@PROPERTY
@given(s=states(), up=st.floats(-0.5, 0.5), up_var=st.floats(1e-6, 0.1))
def test_odometry_round_trip(m, s, up, up_var):
    msg = m.state_to_odometry(s, velocity_up_m_s=up, velocity_up_variance=up_var)
    assert (msg.header.frame_id, msg.child_frame_id) == ("map", "base_link")
    assert msg.pose.pose.position.z == -s.depth_m
    pose_cov = np.asarray(msg.pose.covariance).reshape(6, 6)
    assert (pose_cov[3, 3] >= UNKNOWN_VARIANCE) == (s.attitude is None)
    assert pose_cov[2, 2] == DEFAULT_DEPTH_STD_M ** 2
    assert np.all(np.diag(np.asarray(msg.twist.covariance).reshape(6, 6))[3:]
                  == UNKNOWN_VARIANCE)
    got = m.state_from_odometry(msg, datum_latitude_deg=s.datum_latitude_deg,
                                datum_longitude_deg=s.datum_longitude_deg)
    assert (got.time_s, got.east_m, got.north_m, got.depth_m) == \
        (s.time_s, s.east_m, s.north_m, s.depth_m)
    assert got.position_anchored == s.position_anchored
    # rotation to base_link and back: a few ulps of |v| <= 5 m/s
    assert got.velocity_east_m_s == pytest.approx(s.velocity_east_m_s, abs=1e-13)
    assert got.velocity_north_m_s == pytest.approx(s.velocity_north_m_s, abs=1e-13)
    if s.position_anchored:
        np.testing.assert_array_equal(got.covariance[:2, :2], s.covariance[:2, :2])
    else:
        np.testing.assert_array_equal(np.diag(got.covariance)[:2],
                                      [UNANCHORED_POSITION_VARIANCE_M2] * 2)
    # rotated covariance: relative error a few ulps of the largest entry (<= ~1e3 here
    # plus the vertical variance mixed in and removed again)
    scale = max(np.abs(s.covariance[2:, 2:]).max(), up_var, 1e-6)
    np.testing.assert_allclose(got.covariance[2:, 2:], s.covariance[2:, 2:],
                               rtol=0, atol=1e-12 * scale)
    np.testing.assert_array_equal(got.covariance[:2, 2:], 0.0)  # not carried by Odometry
    if s.attitude is None:
        assert got.attitude is None
    else:
        assert angle_diff(got.attitude.yaw_rad, s.attitude.yaw_rad) < 1e-9
        assert angle_diff(got.attitude.pitch_rad, s.attitude.pitch_rad) < 1e-9


def test_odometry_twist_is_in_body_frame():
    # Heading north (yaw = pi/2), level: an over-ground velocity of 1 m/s north is
    # +1 m/s along base_link x (forward); 1 m/s east is -1 m/s along y (y = port).
    att = Attitude(T0, math.pi / 2, 0.0, 0.0)
    s = GliderState(T0, 0, 0, 10, 0.0, 1.0, np.eye(4), attitude=att)
    lin = bag.state_to_odometry(s).twist.twist.linear
    assert (lin.x, lin.y, lin.z) == pytest.approx((1.0, 0.0, 0.0), abs=1e-15)
    lin = bag.state_to_odometry(replace(s, velocity_east_m_s=1.0, velocity_north_m_s=0.0)) \
        .twist.twist.linear
    assert (lin.x, lin.y, lin.z) == pytest.approx((0.0, -1.0, 0.0), abs=1e-15)
    # Nose down 30 deg, heading east, sinking at 0.5 m/s with 1 m/s east: along the body
    # the glider moves forward cos30 + 0.5 sin30 and "up" in body z -sin30 + ... etc.
    att = Attitude(T0, 0.0, -math.radians(30), 0.0)
    s = GliderState(T0, 0, 0, 10, 1.0, 0.0, np.eye(4), attitude=att)
    lin = bag.state_to_odometry(s, velocity_up_m_s=-0.5).twist.twist.linear
    c, sn = math.cos(math.radians(30)), math.sin(math.radians(30))
    assert (lin.x, lin.y, lin.z) == pytest.approx((c + 0.5 * sn, 0.0, sn - 0.5 * c), abs=1e-12)


def test_odometry_without_attitude_uses_identity_and_marks_it_unknown():
    s = GliderState(T0, 1, 2, 10, 0.3, -0.2, np.eye(4), position_anchored=False)
    msg = ros.state_to_odometry(s)
    q = msg.pose.pose.orientation
    assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)
    cov = np.asarray(msg.pose.covariance).reshape(6, 6)
    u = UNKNOWN_VARIANCE
    assert list(np.diag(cov)) == [u, u, DEFAULT_DEPTH_STD_M ** 2, u, u, u]
    # the state's velocity variances (identity here), up velocity and rotation unknown
    assert list(np.diag(np.asarray(msg.twist.covariance).reshape(6, 6))) == [1, 1, u, u, u, u]
    lin = msg.twist.twist.linear
    assert (lin.x, lin.y) == (0.3, -0.2)  # base_link axes = ENU without attitude


@FRONT_ENDS
@PROPERTY
@given(s=states())
def test_state_to_navsatfix(m, s):
    msg = m.state_to_navsatfix(s)
    assert msg.header.frame_id == "base_link"
    lat, lon = LocalTangentPlane(s.datum_latitude_deg, s.datum_longitude_deg).to_geodetic(
        s.east_m, s.north_m)
    assert (msg.latitude, msg.longitude, msg.altitude) == (lat, lon, -s.depth_m)
    cov = np.asarray(msg.position_covariance).reshape(3, 3)
    if s.position_anchored:
        assert (msg.status.status, msg.position_covariance_type) == (0, 3)
        np.testing.assert_array_equal(cov[:2, :2], s.covariance[:2, :2])
    else:
        # no fix: status NO_FIX and a huge (never -1 or 0) horizontal variance
        assert (msg.status.status, msg.position_covariance_type) == (-1, 1)
        np.testing.assert_array_equal(np.diag(cov)[:2], UNKNOWN_VARIANCE)
    assert cov[2, 2] == DEFAULT_DEPTH_STD_M ** 2


def test_navsatfix_without_datum_is_nan_and_no_fix():
    s = GliderState(T0, 1, 2, 10, 0.3, -0.2, np.eye(4), position_anchored=True)
    msg = bag.state_to_navsatfix(s)
    assert math.isnan(msg.latitude) and math.isnan(msg.longitude)
    assert msg.status.status == -1


def make_track(n=6, t0=T0, nan_at=None):
    t = t0 + 60.0 * np.arange(n)
    cols = dict(time_s=t, glider_depth_m=np.linspace(0, 100, n), east_m=np.linspace(0, 500, n),
                north_m=np.linspace(0, -300, n), east_std_m=np.ones(n), north_std_m=np.ones(n),
                velocity_otg_east_m_s=np.full(n, 0.0), velocity_otg_north_m_s=np.full(n, 0.2),
                velocity_ttw_east_m_s=np.zeros(n), velocity_ttw_north_m_s=np.zeros(n))
    if nan_at is not None:
        cols["east_m"][nan_at] = np.nan
    return Track(**cols)


@FRONT_ENDS
def test_track_to_path(m):
    track = make_track(nan_at=2)
    path = m.track_to_path(track, 47.0, -122.0)
    assert path.header.frame_id == "map"
    assert len(path.poses) == 5  # the NaN sample is left out
    keep = [0, 1, 3, 4, 5]
    for pose, i in zip(path.poses, keep):
        assert m.time_s_from_stamp(pose.header.stamp) == track.time_s[i]
        p = pose.pose.position
        assert (p.x, p.y, p.z) == (track.east_m[i], track.north_m[i], -track.glider_depth_m[i])
        q = pose.pose.orientation  # course over ground: due north
        assert math.atan2(2 * q.w * q.z, 1 - 2 * q.z * q.z) == pytest.approx(math.pi / 2)
    assert m.time_s_from_stamp(path.header.stamp) == track.time_s[-1]
    # re-expressed about another map datum 0.01 deg further north: north shifts by ~1112 m
    moved = m.track_to_path(track, 47.0, -122.0, map_datum_deg=(47.01, -122.0))
    assert moved.poses[0].pose.position.y == pytest.approx(-1111.9, abs=1.0)  # WGS84 at 47N


@st.composite
def tracks(draw):
    n = draw(st.integers(1, 20))
    col = lambda s: np.array(draw(st.lists(s, min_size=n, max_size=n)))  # noqa: E731
    t = draw(times) + np.cumsum(col(st.floats(1.0, 600.0)))
    pos = st.one_of(st.floats(-1e5, 1e5), st.just(math.nan))
    return Track(time_s=t, glider_depth_m=col(depths), east_m=col(pos), north_m=col(pos),
                 east_std_m=col(st.floats(0, 1e3)), north_std_m=col(st.floats(0, 1e3)),
                 velocity_otg_east_m_s=col(maybe_nan(speeds)),
                 velocity_otg_north_m_s=col(maybe_nan(speeds)),
                 velocity_ttw_east_m_s=col(speeds), velocity_ttw_north_m_s=col(speeds))


@pytest.mark.slow
@FRONT_ENDS
@PROPERTY
@given(track=tracks())
def test_path_properties(m, track):
    keep = np.flatnonzero(np.isfinite(track.east_m) & np.isfinite(track.north_m))
    if keep.size == 0:
        with raises("empty", "no sample with finite time and position"):
            m.track_to_path(track)
        return
    path = m.track_to_path(track)
    assert len(path.poses) == keep.size
    for pose, i in zip(path.poses, keep):
        p = pose.pose.position
        assert (p.x, p.y, p.z) == (track.east_m[i], track.north_m[i], -track.glider_depth_m[i])
        assert m.time_s_from_stamp(pose.header.stamp) == track.time_s[i]
        q = pose.pose.orientation
        assert math.isclose(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w, 1.0, rel_tol=1e-12)


@pytest.mark.slow
@FRONT_ENDS
@PROPERTY
@given(p=profiles())
def test_profile_markers_properties(m, p):
    (sticks,) = m.profile_markers(p).markers
    assert (sticks.id, sticks.type) == (0, 5)
    valid = np.isfinite(p.velocity_east_m_s) & np.isfinite(p.velocity_north_m_s)
    assert sticks.action == (0 if valid.any() else 2)
    assert len(sticks.points) == 2 * valid.sum()
    for k, (z, u, v) in enumerate(zip(p.depth_m[valid], p.velocity_east_m_s[valid],
                                      p.velocity_north_m_s[valid])):
        a, b = sticks.points[2 * k], sticks.points[2 * k + 1]
        assert (a.x, a.y) == (0.0, 0.0) and (a.z, b.z) == (-z, -z)
        # 1000 m of stick per m/s: stick = velocity * 1000 (float64 rounding only)
        assert (b.x - a.x, b.y - a.y) == pytest.approx((u * 1000, v * 1000), abs=1e-9)


@FRONT_ENDS
def test_markers(m):
    p = CurrentProfile(T0, [5.0, 10.0, 15.0], [0.1, np.nan, 0.0], [0.0, np.nan, -0.1],
                       [0.01] * 3, [0.01] * 3, [3, 0, 5], "descent")
    s = GliderState(T0, 100.0, 200.0, 10, 0, 0, np.eye(4))
    (sticks,) = m.profile_markers(p, s, arrow_scale_s=100.0).markers
    assert (sticks.ns, sticks.id, sticks.action) == ("profile/descent", 0, 0)
    assert [(q.x, q.y, q.z) for q in sticks.points] == pytest.approx(
        [(100, 200, -5), (110, 200, -5), (100, 200, -15), (100, 190, -15)])  # NaN bin left out
    empty = CurrentProfile(T0, [5.0], [np.nan], [np.nan], [0.01], [0.01], [0], "descent")
    assert m.profile_markers(empty).markers[0].action == 2  # DELETE: no stale plot
    with pytest.raises(MessageAdapterError, match="arrow scale"):
        m.profile_markers(p, arrow_scale_s=0.0)


@FRONT_ENDS
@PROPERTY
@given(values=st.dictionaries(st.text(min_size=1, max_size=20),
                              st.one_of(st.integers(-10**9, 10**9), st.booleans(),
                                        st.floats(allow_nan=False, allow_infinity=False),
                                        st.text(max_size=20)), max_size=10),
       level=st.integers(0, 3), t=st.one_of(st.none(), times))
@pytest.mark.slow
def test_diagnostics_round_trip(m, values, level, t):
    msg = m.diagnostics_to_msg("estimator: sliding window", level, "ok", values, t)
    if t is None:
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 0)
    else:
        assert m.time_s_from_stamp(msg.header.stamp) == t
    (status,) = m.diagnostics_from_msg(msg)
    assert status["level"] == level and status["name"] == "estimator: sliding window"
    assert set(status["values"]) == set(values)
    for k, v in values.items():
        text = status["values"][k]
        if isinstance(v, bool):
            assert text == ("true" if v else "false")
        elif isinstance(v, float):
            assert float(text) == pytest.approx(v, rel=1e-8, abs=0)  # 9 significant digits
            if 1e6 <= abs(v) < 1e12:  # a time since the epoch: to the millisecond
                assert float(text) == pytest.approx(v, abs=5e-4)
        else:
            assert text == str(v)


def test_diagnostics_level_forms():
    from diagnostic_msgs.msg import DiagnosticStatus
    msg = ros.diagnostics_to_msg("n", DiagnosticStatus.WARN, "m", {}, None)
    assert msg.status[0].level == DiagnosticStatus.WARN
    assert bag.diagnostics_to_msg("n", "error", "m", {}, None).status[0].level == 2
    for bad in (7, "LOUD", 1.0):
        with pytest.raises(MessageAdapterError, match="diagnostic level"):
            bag.diagnostics_to_msg("n", bad, "m", {}, None)


# --- topic table --------------------------------------------------------------------------

def test_topic_table_matches_docs_and_message_classes():
    import pathlib
    doc = (pathlib.Path(__file__).resolve().parents[1] / "docs" / "topics.md").read_text()
    for name, spec in TOPICS.items():
        assert f"`{name}`" in doc, name
        ros.message_class(spec.msgtype)  # every type exists in rclpy ...
        assert spec.msgtype in bag.TYPESTORE.types  # ... and in the rosbags store
        ros.qos_profile(name)
    assert topic_name("adcp/ensemble", "/sg171/") == "/sg171/adcp/ensemble"
    assert topic_name("adcp/ensemble") == "/adcp/ensemble"
    assert topic_name("/diagnostics", "sg171") == "/diagnostics"
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
    assert ros.qos_profile("prior_profile").durability == DurabilityPolicy.TRANSIENT_LOCAL
    # Inputs: subscribed with the sensor-data policies (best effort, so best-effort and
    # reliable publishers both connect); offered (replay, bags) reliable keep-all.
    assert ros.qos_profile("adcp/ensemble").reliability == ReliabilityPolicy.BEST_EFFORT
    assert ros.qos_profile("adcp/ensemble", offered=True).history == HistoryPolicy.KEEP_ALL
    assert bag.bag_qos("adcp/ensemble").history.name == "KEEP_ALL"
    for name, spec in QOS_PROFILES.items():
        q, b = ros.qos_profile(name), bag.bag_qos(name)
        assert q.reliability == ReliabilityPolicy[b.reliability.name]
        assert (q.reliability == ReliabilityPolicy.RELIABLE) == (spec.reliability == "reliable")
        assert q.durability == DurabilityPolicy[b.durability.name]
        assert q.history == HistoryPolicy[b.history.name]
        assert (q.depth, b.depth) == (spec.depth, spec.depth)


# --- malformed messages ---------------------------------------------------------------------

def raises(reason, match):
    class _Ctx:
        def __enter__(self):
            self.ctx = pytest.raises(MessageAdapterError, match=match)
            self.info = self.ctx.__enter__()
            return self.info

        def __exit__(self, *exc):
            out = self.ctx.__exit__(*exc)
            assert self.info.value.reason == reason, self.info.value
            return out
    return _Ctx()


def cloud_with(columns, **overrides):
    """A rosbags PointCloud2 from (name, datatype, values), fields then overridden."""
    from msg_adapters.convert import cloud_msg, header
    msg = cloud_msg(bag.KIT, header(bag.KIT, T0, "map"), columns)
    for k, v in overrides.items():
        setattr(msg, k, v)
    return msg


def ens_columns(n=3, **replace_values):
    base = {"range_m": np.arange(1.0, n + 1), "depth_m": np.arange(1.0, n + 1) * 2,
            "u_east": np.full(n, 0.1), "v_north": np.full(n, 0.1), "w_up": np.zeros(n),
            "quality": np.ones(n)}
    base.update(replace_values)
    return [(k, 7, v) for k, v in base.items()]


def test_ensemble_malformed():
    with raises("wrong_type", "expected a sensor_msgs/msg/PointCloud2, got sensor_msgs/msg/Imu"):
        bag.ensemble_from_msg(bag.attitude_to_msg(Attitude(T0, 0, 0, 0)))
    with raises("wrong_fields", r"missing field\(s\) \['u_east'\]"):
        bag.ensemble_from_msg(cloud_with([c for c in ens_columns() if c[0] != "u_east"]))
    msg = bag.ensemble_to_msg(ensemble())
    msg.data = msg.data[:-5]
    with raises("length_mismatch", "data has 67 bytes"):
        bag.ensemble_from_msg(msg)
    with raises("invalid_value", "cell_depth_m: 1 NaN"):
        bag.ensemble_from_msg(cloud_with(ens_columns(depth_m=np.array([1.0, np.nan, 3.0]))))
    with raises("invalid_value", "velocity_east_m_s: contains infinite"):
        bag.ensemble_from_msg(cloud_with(ens_columns(u_east=np.array([0.1, np.inf, 0.1]))))
    with raises("invalid_value", "outside the plausible range"):  # cm/s sent as m/s
        bag.ensemble_from_msg(cloud_with(ens_columns(v_north=np.array([10.0, 20.0, 5.0]))))
    with raises("empty", "empty ensemble"):
        bag.ensemble_from_msg(cloud_with(ens_columns(0)))
    with raises("wrong_frame_id", "frame_id 'base_link', expected 'map'"):
        bag.ensemble_from_msg(bag.ensemble_to_msg(ensemble(), frame_id="base_link"))
    msg = bag.ensemble_to_msg(ensemble())
    msg.header.stamp.sec = 0
    with raises("bad_stamp", "zero or negative"):
        bag.ensemble_from_msg(msg)
    msg.header.stamp.sec = -100
    with raises("bad_stamp", "zero or negative"):
        bag.ensemble_from_msg(msg)
    msg = bag.ensemble_to_msg(ensemble())
    msg.header.stamp.sec = 1000  # 1970: a seconds-since-dive-start stamp
    with raises("invalid_value", "plausible epoch time"):
        bag.ensemble_from_msg(msg)
    msg = bag.ensemble_to_msg(ensemble())
    msg.fields[5].offset = 22
    with raises("wrong_fields", "does not fit in point_step 24"):
        bag.ensemble_from_msg(msg)
    msg = bag.ensemble_to_msg(ensemble())
    msg.fields[1].name = "range_m"
    with raises("wrong_fields", "duplicate field names"):
        bag.ensemble_from_msg(msg)
    msg = bag.ensemble_to_msg(ensemble())
    msg.fields[0].count = 2
    with raises("wrong_fields", "count 2"):
        bag.ensemble_from_msg(msg)
    msg = bag.ensemble_to_msg(ensemble())
    msg.fields[0].datatype = 42
    with raises("wrong_fields", "unknown datatype 42"):
        bag.ensemble_from_msg(msg)
    msg = bag.ensemble_to_msg(ensemble())
    msg.row_step = 10
    with raises("length_mismatch", "row_step 10"):
        bag.ensemble_from_msg(msg)
    msg = bag.ensemble_to_msg(ensemble())
    del msg.header
    with raises("missing_field", "no header"):
        bag.ensemble_from_msg(msg)
    msg = bag.ensemble_to_msg(ensemble())
    del msg.point_step
    with raises("missing_field", "not a PointCloud2"):
        bag.ensemble_from_msg(msg)


@PROPERTY
@given(height=st.integers(-2, 4), width=st.integers(-2, 8), point_step=st.integers(-4, 40),
       row_step=st.integers(-4, 200), big=st.booleans(), nbytes=st.integers(0, 400),
       offsets=st.lists(st.integers(-4, 40), min_size=6, max_size=6),
       datatypes=st.lists(st.integers(0, 9), min_size=6, max_size=6),
       counts=st.lists(st.integers(0, 2), min_size=6, max_size=6), seed=st.integers(0, 2**16))
def test_fuzzed_cloud_layouts_never_crash(height, width, point_step, row_step, big, nbytes,
                                          offsets, datatypes, counts, seed):
    """Any PointCloud2 layout either converts or raises MessageAdapterError."""
    data = np.random.default_rng(seed).integers(0, 256, nbytes).astype(np.uint8)
    fields = [bag.KIT.make("sensor_msgs/msg/PointField", name=nm, offset=o, datatype=d,
                           count=c)
              for nm, o, d, c in zip(ENSEMBLE_FIELDS, offsets, datatypes, counts)]
    msg = cloud_with(ens_columns(), height=height, width=width, point_step=point_step,
                     row_step=row_step, is_bigendian=big, data=data, fields=fields)
    try:
        e = bag.ensemble_from_msg(msg)
    except MessageAdapterError:
        return
    assert isinstance(e, AdcpEnsemble) and e.n_cells == height * width


def test_ensemble_from_foreign_layout_big_endian_padded_float64():
    """A cloud from another tool: big-endian float64 fields in shuffled order, padding,
    an extra field and two rows: read through offsets/point_step/row_step."""
    n_rows, width = 2, 3
    names = ["quality", "x", "w_up", "depth_m", "u_east", "v_north", "range_m"]
    point_step = 8 * len(names) + 4
    dtype = np.dtype({"names": names, "formats": [">f8"] * len(names),
                      "offsets": [8 * i for i in range(len(names))], "itemsize": point_step})
    rec = np.zeros(n_rows * width, dtype=dtype)
    rec["depth_m"] = np.arange(6) + 10.0
    rec["range_m"] = np.arange(6) + 1.0
    rec["u_east"] = 0.125
    rec["v_north"] = -0.25
    rec["quality"] = 0.5
    row_step = width * point_step + 6
    data = np.zeros(n_rows * row_step, np.uint8)
    raw = rec.view(np.uint8).reshape(n_rows, width * point_step)
    for r in range(n_rows):
        data[r * row_step: r * row_step + width * point_step] = raw[r]
    fields = [bag.KIT.make("sensor_msgs/msg/PointField", name=nm, offset=8 * i, datatype=8,
                           count=1) for i, nm in enumerate(names)]
    msg = cloud_with(ens_columns(), fields=fields, height=n_rows, width=width,
                     point_step=point_step, row_step=row_step, is_bigendian=True, data=data)
    e = bag.ensemble_from_msg(msg)
    np.testing.assert_array_equal(e.cell_depth_m, np.arange(6) + 10.0)
    np.testing.assert_array_equal(e.velocity_north_m_s, -0.25)


def test_rclpy_ensemble_malformed():
    from sensor_msgs.msg import PointCloud2
    msg = ros.ensemble_to_msg(ensemble())
    msg.width = 5  # claims more points than the data holds
    msg.row_step = 5 * msg.point_step
    with raises("length_mismatch", "data has 72 bytes"):
        ros.ensemble_from_msg(msg)
    with raises("wrong_fields", "missing field"):
        ros.ensemble_from_msg(PointCloud2(header=msg.header))
    with raises("wrong_type", "got nav_msgs/msg/Odometry"):
        ros.ensemble_from_msg(ros.state_to_odometry(GliderState(T0, 0, 0, 0, 0, 0, np.eye(4))))


def test_attitude_malformed():
    good = Attitude(T0, 0.1, 0.2, 0.3)
    msg = ros.attitude_to_msg(good)
    msg.orientation.w = 2.0
    with raises("invalid_value", "quaternion norm"):
        ros.attitude_from_msg(msg)
    msg.orientation.w = math.nan
    with raises("invalid_value", r"orientation.w is nan"):
        ros.attitude_from_msg(msg)
    msg = ros.attitude_to_msg(good)
    msg.orientation_covariance[0] = -1.0
    with raises("no_data", "carries no orientation"):
        ros.attitude_from_msg(msg)
    with raises("wrong_frame_id", "frame_id 'map'"):
        ros.attitude_from_msg(ros.attitude_to_msg(good, frame_id="map"))
    msg = bag.attitude_to_msg(good)
    msg.orientation_covariance = np.zeros(8)
    with raises("length_mismatch", "orientation_covariance has 8 values"):
        bag.attitude_from_msg(msg)
    msg = ros.attitude_to_msg(good)
    msg.header.stamp.sec, msg.header.stamp.nanosec = 0, 0
    with raises("bad_stamp", "unset header"):
        ros.attitude_from_msg(msg)
    msg = bag.attitude_to_msg(Attitude(T0, 0.0, 0.0, 0.0))
    # a pitch beyond +-90 deg cannot come from a quaternion; a roll-over of 180 deg maps
    # to yaw/roll flips, which the core accepts (a valid orientation)
    assert bag.attitude_from_msg(msg).pitch_rad == 0.0


def test_depth_malformed():
    d = DepthSample(T0, 100.0)
    msg = bag.depth_to_msg(d, 45.0)
    for bad in (math.nan, math.inf):
        msg.fluid_pressure = bad
        with raises("invalid_value", "fluid_pressure is"):
            bag.depth_from_msg(msg, 45.0)
    msg.fluid_pressure = 2e9  # 200000 dbar: Pa read as dbar*1e4 twice
    with raises("invalid_value", "DepthSample.depth_m") as info:
        bag.depth_from_msg(msg, 45.0)
    assert isinstance(info.value.__cause__, ValidationError)
    for lat in (math.nan, 91.0):
        with raises("invalid_value", "latitude"):
            bag.depth_from_msg(bag.depth_to_msg(d, 45.0), lat)
        with raises("invalid_value", "latitude"):
            bag.depth_to_msg(d, lat)
    with raises("wrong_type", "expected a sensor_msgs/msg/FluidPressure"):
        ros.depth_from_msg(ros.ttw_to_msg(TtwSample(T0, 0, 0)), 45.0)


def test_ttw_malformed():
    msg = ros.ttw_to_msg(TtwSample(T0, 0.2, 0.1))
    msg.twist.twist.linear.x = math.nan
    with raises("invalid_value", "linear.x is nan"):
        ros.ttw_from_msg(msg)
    msg.twist.twist.linear.x = 0.1
    msg.twist.twist.linear.y = -math.inf
    with raises("invalid_value", "linear.y is -inf"):
        ros.ttw_from_msg(msg)
    msg.twist.twist.linear.y = 30.0  # cm/s sent as m/s
    with raises("invalid_value", "TtwSample.velocity_north_m_s") as info:
        ros.ttw_from_msg(msg)
    assert isinstance(info.value.__cause__, ValidationError)
    with raises("wrong_frame_id", "expected 'map'"):
        ros.ttw_from_msg(ros.ttw_to_msg(TtwSample(T0, 0.2, 0.1), frame_id="base_link"))


def test_wrongly_typed_fields_are_adapter_errors():
    """rosbags message objects accept any Python value: a string where a number belongs
    is an adapter error, never a TypeError/ValueError from inside."""
    msg = bag.gps_fix_to_msg(GpsFix(T0, 47.0, -122.0, 5.0))
    msg.status.status = "fix"
    with raises("invalid_value", "malformed field"):
        bag.gps_fix_from_msg(msg)
    msg = bag.ensemble_to_msg(ensemble())
    msg.fields = None
    with raises("invalid_value", "malformed header fields"):
        bag.ensemble_from_msg(msg)
    msg = bag.state_to_odometry(GliderState(T0, 0, 0, 0, 0, 0, np.eye(4)))
    msg.pose.covariance = "none"
    with raises("invalid_value", "pose.covariance is not numeric"):
        bag.state_from_odometry(msg)
    with raises("invalid_value", "latitude None"):
        bag.depth_from_msg(bag.depth_to_msg(DepthSample(T0, 5.0), 45.0), None)


def test_gps_fix_malformed():
    f = GpsFix(T0, 47.0, -122.0, 5.0)
    msg = ros.gps_fix_to_msg(f)
    msg.status.status = -1
    with raises("no_data", "no fix"):
        ros.gps_fix_from_msg(msg)
    msg = ros.gps_fix_to_msg(f)
    msg.latitude = math.nan
    with raises("invalid_value", "latitude is nan"):
        ros.gps_fix_from_msg(msg)
    msg.latitude = 95.0
    with raises("invalid_value", "GpsFix.latitude_deg"):
        ros.gps_fix_from_msg(msg)
    msg = ros.gps_fix_to_msg(f)
    msg.position_covariance_type = 7
    with raises("invalid_value", "position_covariance_type 7"):
        ros.gps_fix_from_msg(msg)
    msg = ros.gps_fix_to_msg(f)
    msg.position_covariance[0] = 0.0
    with raises("invalid_value", "must be > 0"):
        ros.gps_fix_from_msg(msg)
    with raises("wrong_frame_id", "frame_id 'base_link'"):
        ros.gps_fix_from_msg(ros.gps_fix_to_msg(f, frame_id="base_link"))


def profile(label="window", n=3):
    return CurrentProfile(T0, np.arange(1.0, n + 1) * 4, np.full(n, 0.1), np.full(n, 0.0),
                          np.full(n, 0.01), np.full(n, 0.01), np.arange(n), label)


def test_profile_cloud_malformed():
    cols = [(name, 7, np.full(3, 3.0) if name == "profile" else np.arange(3.0) + 1)
            for name in PROFILE_FIELDS]
    with raises("wrong_fields", r"missing field\(s\) \['n_obs'\]"):
        bag.profile_from_cloud(cloud_with([c for c in cols if c[0] != "n_obs"]))
    bad = [(n, t, np.full(3, 9.0) if n == "profile" else v) for n, t, v in cols]
    with raises("invalid_value", "profile index 9.0"):
        bag.profile_from_cloud(cloud_with(bad))
    bad = [(n, t, np.array([3.0, 2.0, 1.0]) if n == "depth_m" else v) for n, t, v in cols]
    with raises("invalid_value", "strictly increasing") as info:
        bag.profile_from_cloud(cloud_with(bad))
    assert isinstance(info.value.__cause__, ValidationError)
    with raises("empty", "no bins"):
        bag.profile_from_cloud(cloud_with([(n, t, np.zeros(0)) for n, t, _ in cols]))
    with raises("invalid_value", "holds 2 profiles"):
        bag.profile_from_cloud(bag.profiles_to_cloud([profile("descent"), profile("ascent")]))
    # a cloud without the `profile` field: all rows are one profile of the given label
    plain = cloud_with([c for c in cols if c[0] != "profile"])
    assert bag.profile_from_cloud(plain, label="prior").label == "prior"
    with raises("wrong_fields", "no `profile` field"):
        bag.profile_from_cloud(plain)
    with raises("empty", "one or more CurrentProfile"):
        bag.profiles_to_cloud([])


def test_profile_table_malformed():
    msg = bag.profile_to_table(profile())
    msg.data = msg.data[:-1]
    with raises("length_mismatch", "data has 23 values"):
        bag.profile_from_table(msg)
    msg = bag.profile_to_table(profile())
    msg.layout.dim = msg.layout.dim[:1]
    with raises("wrong_fields", "1 dimensions"):
        bag.profile_from_table(msg)
    msg = bag.profile_to_table(profile())
    msg.layout.dim[1].label = "time_s,depth_m"
    with raises("wrong_fields", "missing from"):
        bag.profile_from_table(msg)
    msg = bag.profile_to_table(profile())
    msg.data[0] = math.nan
    with raises("bad_stamp", "time_s column"):
        bag.profile_from_table(msg)
    msg = ros.profile_to_table(profile())
    msg.data[1] = math.inf  # depth
    with raises("invalid_value", "infinite"):
        ros.profile_from_table(msg)


def test_odometry_malformed():
    s = GliderState(T0, 1, 2, 10, 0.3, -0.2, np.eye(4), attitude=Attitude(T0, 0.1, 0, 0))
    with raises("wrong_frame_id", "child_frame_id 'gps'"):
        ros.state_from_odometry(ros.state_to_odometry(s, child_frame_id="gps"))
    msg = ros.state_to_odometry(s)
    msg.pose.pose.position.x = math.nan
    with raises("invalid_value", "pose.position.x is nan"):
        ros.state_from_odometry(msg)
    msg = ros.state_to_odometry(s)
    msg.pose.pose.orientation.w = 0.0
    with raises("invalid_value", "quaternion norm"):
        ros.state_from_odometry(msg)
    msg = ros.state_to_odometry(s)
    msg.twist.twist.linear.x = 9.0
    with raises("invalid_value", "GliderState.velocity"):
        ros.state_from_odometry(msg)
    with raises("invalid_value", "velocity_up_m_s is nan"):
        ros.state_to_odometry(s, velocity_up_m_s=math.nan)


def test_diagnostics_malformed():
    with raises("wrong_type", "DiagnosticArray"):
        bag.diagnostics_from_msg(bag.profile_to_table(profile()))
