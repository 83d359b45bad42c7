"""In-process node tests: private rclpy Context, parameter_overrides, published fields.

The estimator and post-dive nodes are fed simulated dives message by message (built
with msg_adapters.ros); replay and recorder are checked against the bag bytes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.parameter import Parameter

from glider_adcp_nav.io.bag import iter_bag_raw, write_dive_bag
from glider_adcp_nav.simulation import load_scenario, simulate_dive

INPUT_TOPICS = ("/adcp/ensemble", "/attitude", "/pressure", "/ttw_velocity", "/gps/fix")


@pytest.fixture(scope="module")
def short_dive():
    """A short simulated dive (~0.8 h, 150 m): 2770 messages."""
    return simulate_dive(load_scenario("downlooking_shallow"), seed=3)


@pytest.fixture(scope="module")
def short_bag(short_dive, tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "dive"
    write_dive_bag(short_dive.record, path)
    return path


def _params(**values):
    return [Parameter(k, value=v) for k, v in values.items()]


# --- replay and recorder ------------------------------------------------------------------

@pytest.mark.slow
def test_replay_and_recorder_pass_every_message_byte_for_byte(ros, short_bag, tmp_path):
    from glider_adcp_nav.nodes.recorder_node import RecorderNode
    from glider_adcp_nav.nodes.replay_node import ReplayNode

    out = tmp_path / "recorded"
    recorder = ros.add(RecorderNode(context=ros.context, parameter_overrides=_params(
        output=str(out), topics=[t.lstrip("/") for t in INPUT_TOPICS])))
    replay = ros.add(ReplayNode(context=ros.context, parameter_overrides=_params(
        bag=str(short_bag), rate=0.0, max_messages_per_s=3000.0)))
    assert ros.spin_until(lambda: replay.step() is None, 60)
    expected = list(iter_bag_raw(short_bag))
    assert ros.spin_until(lambda: sum(recorder.counts.values()) >= len(expected), 30)
    recorder.close()
    got = list(iter_bag_raw(out))
    # Raw replay: the CDR bytes a subscriber receives are the bag's bytes, per topic in order.
    for topic in INPUT_TOPICS:
        sent = [m[3] for m in expected if m[0] == topic]
        received = [m[3] for m in got if m[0] == topic]
        assert sent and received == sent, topic
    assert replay.published == len(expected)


def test_replay_keeps_the_recorded_timing_scaled_by_rate(ros, short_bag):
    import time

    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import NavSatFix

    from glider_adcp_nav.nodes.replay_node import ReplayNode

    listener = ros.add(__import__("rclpy").create_node("listener", context=ros.context))
    arrivals = []
    listener.create_subscription(
        NavSatFix, "gps/fix", lambda m: arrivals.append(time.monotonic()),
        QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE))
    fixes = [m for m in iter_bag_raw(short_bag) if m[0] == "/gps/fix"]
    # Replay the first two fixes only, at a rate that makes their gap about 1 s of wall time.
    gap_s = (fixes[1][2] - fixes[0][2]) * 1e-9
    rate = gap_s / 1.0
    replay = ros.add(ReplayNode(context=ros.context, parameter_overrides=_params(
        bag=str(short_bag), rate=rate, topics=["/gps/fix"])))
    ros.spin_until(lambda: replay.step() is None or len(arrivals) >= 2, 20, step_s=0.005)
    # 1 s nominal; scheduling and delivery jitter on a loaded 2-core machine is tens of ms.
    assert arrivals[1] - arrivals[0] == pytest.approx(1.0, abs=0.25)


def test_replay_node_idles_without_a_bag_and_rejects_bad_parameters(ros, tmp_path):
    from glider_adcp_nav.errors import ConfigError, DataFileError
    from glider_adcp_nav.nodes.replay_node import ReplayNode

    idle = ros.add(ReplayNode(context=ros.context))
    assert idle.done and idle.step() is None
    with pytest.raises(ConfigError, match="rate"):
        ReplayNode(context=ros.context, parameter_overrides=_params(rate=-1.0))
    with pytest.raises(DataFileError, match="nowhere"):
        ReplayNode(context=ros.context, parameter_overrides=_params(
            bag=str(tmp_path / "nowhere")))


def test_replay_topics_are_named_as_recorded_relative_or_namespaced(ros, short_bag):
    """`replay --topics` takes a topic as the bag names it, relative, or as it is
    published under the node's namespace; a name that matches none is an error listing
    the bag's topics (it used to replay nothing and exit 0)."""
    from glider_adcp_nav.errors import DataFileError
    from glider_adcp_nav.nodes.replay_node import ReplayNode, chosen_topics

    bag_topics = {"/gps/fix": "sensor_msgs/msg/NavSatFix", "/diagnostics": "x",
                  "/adcp/ensemble": "sensor_msgs/msg/PointCloud2"}
    assert chosen_topics((), bag_topics) is None
    for names in (["/gps/fix"], ["gps/fix"], ["/sg171/gps/fix"]):
        assert chosen_topics(names, bag_topics, "/sg171") == {"/gps/fix"}
    assert chosen_topics(["/diagnostics"], bag_topics, "/sg171") == {"/diagnostics"}
    with pytest.raises(DataFileError, match=r"/nosuch.*its topics: /adcp/ensemble"):
        chosen_topics(["/nosuch"], bag_topics, "/sg171")
    with pytest.raises(DataFileError, match="/sg172/gps/fix"):
        chosen_topics(["/sg172/gps/fix"], bag_topics, "/sg171")
    with pytest.raises(DataFileError, match="not a topic of the bag"):
        ReplayNode(context=ros.context, parameter_overrides=_params(
            bag=str(short_bag), topics=["gps/fixx"]))


# --- post-dive node -------------------------------------------------------------------------

class Listener:
    """Keeps every message of some output topics (deserialised), by topic."""

    def __init__(self, ros, topics: dict, name="listener"):
        import rclpy
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        self.node = ros.add(rclpy.create_node(name, context=ros.context))
        self.messages = {t: [] for t in topics}
        for topic, (cls, latched) in topics.items():
            qos = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                             else DurabilityPolicy.VOLATILE)
            self.node.create_subscription(cls, topic, self.messages[topic].append, qos)

    def diagnostics(self, name_part: str) -> dict:
        from msg_adapters import ros as adapters

        for msg in reversed(self.messages["/diagnostics"]):
            for status in adapters.diagnostics_from_msg(msg):
                if name_part in status["name"]:
                    return status
        return {}


def _feed_in_lock_step(ros, bag, *consumers, limit=None, namespace=None, skip=()):
    """Publish a bag's messages raw, in bag order, one at a time: each is published once
    every consumer has received the previous one (deterministic order, unlike a timed
    replay sharing this thread's executor); then wait until they have taken them all."""
    import rclpy

    from glider_adcp_nav.io.bag import bag_topic_types as bag_topics
    from glider_adcp_nav.nodes.replay_node import message_class, relative_topic
    from msg_adapters import ros as adapters

    INPUT_QOS = adapters.qos_profile("input")

    kwargs = {"namespace": namespace} if namespace else {}
    feeder = ros.add(rclpy.create_node("feeder", context=ros.context, **kwargs))
    pubs = {t: feeder.create_publisher(message_class(m), relative_topic(t), INPUT_QOS)
            for t, m in bag_topics(bag).items()}
    assert ros.spin_until(lambda: all(p.get_subscription_count() >= len(consumers)
                                      for p in pubs.values()), 10)
    total = lambda c: sum(c.inputs.received.values())  # noqa: E731
    start = [total(c) for c in consumers]
    n = 0
    for topic, _msgtype, _time_ns, data in iter_bag_raw(bag):
        if limit is not None and n >= limit:
            break
        if (topic, _time_ns) in skip:
            continue
        n += 1
        pubs[topic].publish(data)
        assert ros.spin_until(lambda: all(total(c) - s0 >= n for c, s0 in zip(consumers, start)),
                              10, step_s=0.01)
    # Idle flush (wall clock) then the worker thread: everything taken.
    assert ros.spin_until(lambda: all(c.inputs.held == 0 for c in consumers), 60)
    return n


def _accounted(status: dict, topics=("adcp/ensemble", "attitude", "pressure", "ttw_velocity",
                                      "gps/fix")) -> dict:
    """{topic: (received, accepted, rejected)} from a diagnostics status."""
    values = {k: int(float(v)) for k, v in status["values"].items()
              if k.split(".")[0] in ("received", "accepted", "rejected")}
    out = {}
    for t in topics:
        rejected = sum(n for k, n in values.items() if k.startswith(f"rejected.{t}:"))
        out[t] = (values.get(f"received.{t}", 0), values.get(f"accepted.{t}", 0), rejected)
    return out


@pytest.mark.slow
def test_postdive_node_publishes_the_whole_dive_solutions_and_the_prior(ros, short_dive,
                                                                        short_bag):
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Path
    from sensor_msgs.msg import PointCloud2

    from glider_adcp_nav.estimators.inverse import solve_two_profile_inverse
    from glider_adcp_nav.estimators.statespace import solve_state_space, truncate_record
    from glider_adcp_nav.nodes.postdive_node import PostDiveNode
    from msg_adapters import ros as adapters

    node = ros.add(PostDiveNode(context=ros.context, parameter_overrides=_params(
        diagnostics_period_s=0.2)))
    out = Listener(ros, {"dive/profiles": (PointCloud2, True), "dive/path": (Path, True),
                         "prior_profile": (PointCloud2, True),
                         "/diagnostics": (DiagnosticArray, False)})
    _feed_in_lock_step(ros, short_bag, node)
    assert ros.spin_until(lambda: out.messages["prior_profile"] and node.inputs.held == 0
                          and out.diagnostics("post-dive").get("values", {}).get(
                              "held_for_ordering") == "0", 60)
    record = short_dive.record
    assert node.dives_completed == 1
    # The node's dive: everything up to and including the first post-dive fix.
    dive = truncate_record(record, record.post_dive_fix.time_s)
    inverse = solve_two_profile_inverse(dive)
    profiles = adapters.profiles_from_cloud(out.messages["dive/profiles"][-1])
    assert [p.label for p in profiles] == ["descent", "ascent"]
    for got, want in zip(profiles, inverse.profiles):
        # Same data, same solver: equal to the float32 precision of the cloud fields.
        np.testing.assert_allclose(got.velocity_east_m_s, want.velocity_east_m_s,
                                   atol=1e-6, equal_nan=True)
        np.testing.assert_allclose(got.std_north_m_s, want.std_north_m_s, atol=1e-6,
                                   equal_nan=True)
    statespace = solve_state_space(dive)
    path = out.messages["dive/path"][-1]
    assert len(path.poses) == statespace.track.time_s.size
    assert path.header.frame_id == "map"
    # The map datum is the first fix seen, the smoother's datum the pre-dive fix: compare
    # the path's last position with the post-dive fix expressed in the map frame.
    from glider_adcp_nav.geodesy import LocalTangentPlane

    first = record.gps_fixes[0]
    east, north = LocalTangentPlane(first.latitude_deg, first.longitude_deg).to_enu(
        record.post_dive_fix.latitude_deg, record.post_dive_fix.longitude_deg)
    last = path.poses[-1].pose.position
    # GPS noise (a few m) and the smoother's fit to three fixes: within 3 sigma of 10 m.
    assert math.hypot(last.x - east, last.y - north) < 30.0
    # The prior is the hand-over's smoother: navigate's model, with the surface layer w.
    from glider_adcp_nav.estimators.sliding_window import SlidingWindowConfig

    handing = solve_state_space(dive, SlidingWindowConfig().post_dive_config())
    prior = adapters.profile_from_cloud(out.messages["prior_profile"][-1])
    assert prior.label == "prior"
    np.testing.assert_allclose(prior.velocity_east_m_s,
                               handing.profiles[0].velocity_east_m_s, atol=1e-6,
                               equal_nan=True)
    # The hand-over is navigate's (estimators/prior.py), from the same solution: this
    # 150 m dive of ~100 ensembles hands over its TTW scale.
    handover = node.last_handover
    assert handover.profile is node.prior and not handover.short_dive
    assert handover.ttw_scale == pytest.approx(complex(
        handing.diagnostics["ttw_scale_re"], handing.diagnostics["ttw_scale_im"]))
    assert handover.surface_layer is not None  # w of the same solution
    assert handover.surface_layer == pytest.approx(complex(
        handing.diagnostics["surface_layer_east_m_s"],
        handing.diagnostics["surface_layer_north_m_s"]))
    # Every message accounted for: all of them taken (none rejected in a clean bag).
    counts = _accounted(out.diagnostics("post-dive"))
    sent = {t: sum(1 for m in iter_bag_raw(short_bag) if m[0] == "/" + t) for t in counts}
    assert counts == {t: (sent[t], sent[t], 0) for t in counts}
    # ~/resolve_last_dive: the same dive, the same prior it had: the same outputs again.
    from std_srvs.srv import Trigger

    client = out.node.create_client(Trigger, "/postdive/resolve_last_dive")
    assert ros.spin_until(client.service_is_ready, 10)
    n_before = len(out.messages["dive/profiles"])
    future = client.call_async(Trigger.Request())
    assert ros.spin_until(future.done, 10) and future.result().success
    assert ros.spin_until(lambda: len(out.messages["dive/profiles"]) > n_before, 60)
    again = adapters.profiles_from_cloud(out.messages["dive/profiles"][-1])
    for got, first in zip(again, profiles):
        np.testing.assert_array_equal(got.velocity_east_m_s, first.velocity_east_m_s)
    assert node.resolves == 1 and node.dives_completed == 2
    assert out.diagnostics("post-dive")["hardware_id"] == "/"


# --- estimator node -------------------------------------------------------------------------

def _estimator(ros, **params):
    """An estimator node; the dives reach 150 m, so a 200 m profile grid (not 1000 m)
    keeps the window small and the tests fast."""
    from glider_adcp_nav.nodes.estimator_node import EstimatorNode

    params.setdefault("estimator.max_depth_m", 200.0)
    kwargs = {}
    namespace = params.pop("namespace", None)
    if namespace:
        kwargs["namespace"] = namespace
    return ros.add(EstimatorNode(context=ros.context, parameter_overrides=_params(**params),
                                 **kwargs))


def _estimator_outputs(ros, prefix=""):
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import NavSatFix, PointCloud2
    from std_msgs.msg import Float64MultiArray
    from visualization_msgs.msg import MarkerArray

    return Listener(ros, {prefix + "odometry": (Odometry, False),
                          prefix + "fix": (NavSatFix, False),
                          prefix + "current_profile": (PointCloud2, False),
                          prefix + "current_profile/table": (Float64MultiArray, False),
                          prefix + "markers": (MarkerArray, False),
                          prefix + "datum": (NavSatFix, True),
                          "/diagnostics": (DiagnosticArray, False)}, name="outputs")


@pytest.mark.slow
def test_estimator_node_publishes_what_navigate_computes(ros, short_dive, short_bag):
    from glider_adcp_nav.estimators.mission import navigate_records
    from msg_adapters import ros as adapters

    node = _estimator(ros, diagnostics_period_s=0.2)
    out = _estimator_outputs(ros)
    sent = _feed_in_lock_step(ros, short_bag, node)
    assert ros.spin_until(lambda: "held_for_ordering" in out.diagnostics("sliding window")
                          .get("values", {}) and out.diagnostics("sliding window")["values"]
                          ["held_for_ordering"] == "0", 10)
    from glider_adcp_nav.io.bag import read_dive_bag

    # The bag's record (float32 cloud fields), not the simulator's float64 one.
    record, _rejected = read_dive_bag(short_bag)
    fix = record.post_dive_fix
    surfacing = {}
    from glider_adcp_nav.estimators.sliding_window import SlidingWindowConfig

    navigate_records([record], SlidingWindowConfig(max_depth_m=200.0), prior_method="none",
                     on_surfacing=lambda k, est: surfacing.setdefault(k, est))
    offline = surfacing[0]
    # The odometry published just before the node took the post-dive fix (carried to the
    # fix time) is the offline estimate at the same point of the same sample sequence
    # (float64 pose). Not bit-equal:
    # pressure samples before the first GPS fix become depth at the node's fallback
    # latitude, the bag reader (reading ahead) uses the first fix's (< 1e-3 m of depth
    # near the surface): ~1e-7 m here, 1e-5 m allowed.
    odometry = next(m for m in out.messages["odometry"]
                    if adapters.time_s_from_stamp(m.header.stamp) >= fix.time_s)
    assert odometry.header.frame_id == "map" and odometry.child_frame_id == "base_link"
    assert adapters.time_s_from_stamp(odometry.header.stamp) == offline.state.time_s
    assert odometry.pose.pose.position.x == pytest.approx(offline.state.east_m, abs=1e-5)
    assert odometry.pose.pose.position.y == pytest.approx(offline.state.north_m, abs=1e-5)
    assert odometry.pose.pose.position.z == pytest.approx(-offline.state.depth_m, abs=1e-5)
    # Stamps are measurement times (the dive's), never the wall clock.
    stamps = [adapters.time_s_from_stamp(m.header.stamp) for m in out.messages["odometry"]]
    assert record.depths[0].time_s <= min(stamps) and max(stamps) <= record.depths[-1].time_s
    assert stamps == sorted(stamps)
    # The estimated fix: anchored, in WGS84 near the real one, with a covariance.
    est_fix = out.messages["fix"][-1]
    assert est_fix.status.status == 0 and est_fix.position_covariance[0] > 0
    assert abs(est_fix.latitude - fix.latitude_deg) < 0.01
    # The profile and its readable table agree; the table's columns are labelled.
    cloud = adapters.profile_from_cloud(out.messages["current_profile"][-1])
    table = out.messages["current_profile/table"][-1]
    assert "depth_m" in table.layout.dim[1].label
    assert adapters.profile_from_table(table).depth_m.tolist() == cloud.depth_m.tolist()
    assert out.messages["markers"][-1].markers
    # The profile at most every profile_period_s (60 s of data) and at every GPS fix;
    # odometry after every update.
    fix_times = {f.time_s for f in record.gps_fixes}
    profile_stamps = [adapters.time_s_from_stamp(m.header.stamp)
                      for m in out.messages["current_profile"]]
    assert len(out.messages["current_profile/table"]) == len(profile_stamps)
    assert 3 < len(profile_stamps) < len(out.messages["odometry"]) / 2
    for t0, t1 in zip(profile_stamps, profile_stamps[1:]):
        assert t1 - t0 >= 60.0 or t1 in fix_times, (t0, t1)
    # The map datum: the first fix, then the fix that ended the dive (re-datum per dive),
    # each published latched once.
    datums = [adapters.datum_from_navsatfix(m)[1:] for m in out.messages["datum"]]
    first = record.gps_fixes[0]
    assert datums == [(first.latitude_deg, first.longitude_deg),
                      (fix.latitude_deg, fix.longitude_deg)]
    values = out.diagnostics("sliding window")["values"]
    assert values["datum_moves"] == "1"
    for key in ("update_ms.p50", "update_ms.p99", "update_cpu_ms.p99", "innovation.n_adcp",
                "estimate.ttw_scale", "innovation.last_gps_innovation_m"):
        assert key in values, key
    counts = _accounted(out.diagnostics("sliding window"))
    bag_counts = {t: sum(1 for m in iter_bag_raw(short_bag) if m[0] == "/" + t) for t in counts}
    assert sum(bag_counts.values()) == sent
    assert counts == {t: (bag_counts[t], bag_counts[t], 0) for t in counts}


def test_a_shutdown_racing_the_executor_is_a_clean_stop():
    """SIGINT can shut the context down between the executor's ok() check and its wait
    set: rclpy then raises RCLError ("the given context is not valid"), which spin_node
    takes as the clean stop it is (exit 0); the same error on a live context is a bug."""
    import subprocess
    import sys

    script = """
import rclpy, sys
from rclpy.node import Node
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from glider_adcp_nav.nodes.runtime import spin_node

def spin(executor, node):
    if sys.argv[1] == "shutdown":
        rclpy.shutdown()
    raise _rclpy.RCLError("failed to initialize wait set: the given context is not valid")

try:
    code = spin_node(lambda: Node("racer"), args=[], spin=spin)
except _rclpy.RCLError:
    code = 7
print("exit", code)
"""
    for case, expected in (("shutdown", "exit 0"), ("live", "exit 7")):
        out = subprocess.run([sys.executable, "-c", script, case], capture_output=True,
                             text=True, timeout=60)
        assert expected in out.stdout, (case, out.stdout, out.stderr)


def test_the_dive_releases_what_the_last_pre_dive_fix_held(ros, short_dive, short_bag):
    """With no reorder window the GPS topic, active after the last pre-dive fix, would hold
    every later sample for idle_flush_s of wall time; the first depth sample under water
    vouches for it (ReorderBuffer.vouch), so the dive's samples go out as they come."""
    import time

    from rclpy.serialization import deserialize_message

    from glider_adcp_nav.nodes.replay_node import message_class
    from msg_adapters import INPUT_STREAMS

    node = _estimator(ros, reorder_window_s=0.0, idle_flush_s=30.0)
    record = short_dive.record
    last_fix = max(f.time_s for f in record.gps_fixes if f.time_s < record.ensembles[0].time_s)
    until_ns = int((record.ensembles[2].time_s + 1.0) * 1e9)
    fed = after_fix = 0
    for topic, msgtype, time_ns, data in iter_bag_raw(short_bag):
        if time_ns > until_ns:
            break
        # (fed straight into the callback, faster than any topic can fall idle)
        node.inputs._on_message(INPUT_STREAMS[topic.lstrip("/")],
                                deserialize_message(data, message_class(msgtype)))
        fed += 1
        after_fix += time_ns > last_fix * 1e9
    deadline = time.monotonic() + 30.0
    while node.inputs._unfinished and time.monotonic() < deadline:
        time.sleep(0.01)
    assert after_fix > 100 and fed > after_fix
    # Only what the newest ADCP ensemble and the other streams have not yet passed.
    assert node.inputs.held < 10, (node.inputs.held, after_fix)


def _message(msgtype, **fields):
    from msg_adapters import ros as adapters

    return adapters.make_message(msgtype, **fields)


def test_estimator_node_counts_rejected_messages_by_reason(ros, short_dive):
    import rclpy

    from msg_adapters import ros as adapters

    INPUT_QOS = adapters.qos_profile("input")
    node = _estimator(ros, diagnostics_period_s=0.2, reorder_window_s=0.0)
    out = _estimator_outputs(ros)
    pub_node = ros.add(rclpy.create_node("bad_feeder", context=ros.context))
    record = short_dive.record
    lat = record.gps_fixes[0].latitude_deg
    pubs = {}

    def publish(topic, msg):
        """One at a time: topics are not ordered with each other in transit."""
        if topic not in pubs:
            pubs[topic] = pub_node.create_publisher(type(msg), topic, INPUT_QOS)
            assert ros.spin_until(lambda: pubs[topic].get_subscription_count() >= 1, 10)
        before = sum(node.inputs.received.values())
        pubs[topic].publish(msg)
        assert ros.spin_until(lambda: sum(node.inputs.received.values()) > before, 10)

    depth = record.depths[5]
    publish("pressure", adapters.depth_to_msg(depth, lat))
    # Taken once the other (silent) topics stop holding it back (idle_flush_s).
    assert ros.spin_until(lambda: node.inputs.accepted["depths"] == 1, 10)
    publish("pressure", adapters.depth_to_msg(depth, lat))          # duplicate time
    publish("pressure", adapters.depth_to_msg(record.depths[2], lat))  # older: late
    ensemble = adapters.ensemble_to_msg(record.ensembles[3])
    ensemble.header.frame_id = "base_link"                             # wrong frame
    publish("adcp/ensemble", ensemble)
    attitude = adapters.attitude_to_msg(record.attitudes[7])
    attitude.header.stamp.sec, attitude.header.stamp.nanosec = 0, 0    # unset stamp
    publish("attitude", attitude)
    ttw = adapters.ttw_to_msg(record.ttw[8])
    ttw.twist.twist.linear.x = 3.5                                     # faster than 2 m/s
    publish("ttw_velocity", ttw)
    expected = {"rejected.pressure:duplicate": "1", "rejected.pressure:late": "1",
                "rejected.adcp/ensemble:wrong_frame_id": "1",
                "rejected.attitude:bad_stamp": "1",
                "rejected.ttw_velocity:implausible_speed": "1", "rejected.total": "5",
                "received.pressure": "3", "accepted.pressure": "1"}

    def counted():
        values = out.diagnostics("sliding window").get("values", {})
        return all(values.get(k) == v for k, v in expected.items())

    assert ros.spin_until(counted, 20), out.diagnostics("sliding window")
    assert node.inputs.rejections.total == 5


def test_estimator_node_parameters_come_from_the_config_dataclasses(ros, tmp_path):
    import rclpy

    from glider_adcp_nav.errors import ConfigError
    from glider_adcp_nav.estimators.sliding_window import SlidingWindowConfig
    from glider_adcp_nav.nodes.estimator_node import EstimatorNode
    from glider_adcp_nav.nodes.settings import EstimatorNodeConfig

    from conftest import REPO_ROOT

    node = _estimator(ros, **{"estimator.window_s": 120, "reorder_window_s": 3.0})
    assert node.estimator_config == SlidingWindowConfig(window_s=120.0, max_depth_m=200.0)
    assert node.config.reorder_window_s == 3.0
    described = node.describe_parameter("estimator.window_s")
    assert "[s]" in described.description and "300" in described.description
    with pytest.raises(ConfigError, match="estimator.window_s"):
        EstimatorNode(context=ros.context, parameter_overrides=_params(
            **{"estimator.window_s": -1.0}))
    with pytest.raises(ConfigError, match="datum_longitude_deg"):
        EstimatorNode(context=ros.context, parameter_overrides=_params(datum_latitude_deg=47.0))
    # config/estimator.yaml, through rcl's own parser, gives exactly the defaults.
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros.domain_id, args=[
        "--ros-args", "--params-file", str(REPO_ROOT / "config" / "estimator.yaml")])
    try:
        from_file = EstimatorNode(context=ctx)
        assert from_file.estimator_config == SlidingWindowConfig()
        assert math.isnan(from_file.config.datum_latitude_deg)
        assert from_file.config.replace(datum_latitude_deg=0.0, datum_longitude_deg=0.0) == \
            EstimatorNodeConfig().replace(datum_latitude_deg=0.0, datum_longitude_deg=0.0)
        from_file.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_both_parameter_files_in_one_process_set_each_node_its_own(ros, tmp_path):
    """onboard_node takes both files: each addresses its node, so a setting both nodes
    have (stale_input_s, map_frame, ...) is the one of that node's file (with `/**:` the
    later file set it for both)."""
    import rclpy

    from glider_adcp_nav.nodes.estimator_node import EstimatorNode
    from glider_adcp_nav.nodes.postdive_node import PostDiveNode

    from conftest import REPO_ROOT

    files = []
    for name, value in (("estimator", 120.0), ("postdive", 250.0)):
        text = (REPO_ROOT / "config" / f"{name}.yaml").read_text()
        assert f"/**/{name}:" in text
        files.append(tmp_path / f"{name}.yaml")
        files[-1].write_text(text.replace("    stale_input_s: 300.0",
                                          f"    stale_input_s: {value}"))
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros.domain_id, args=[
        "--ros-args", "-r", "__ns:=/sg171", "--params-file", str(files[0]),
        "--params-file", str(files[1])])
    try:
        estimator, postdive = EstimatorNode(context=ctx), PostDiveNode(context=ctx)
        assert (estimator.config.stale_input_s, postdive.config.stale_input_s) == (120.0, 250.0)
        estimator.destroy_node()
        postdive.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_config_files_hold_every_setting_with_its_default():
    import yaml

    from glider_adcp_nav.nodes.params import node_param_files, read_params_yaml

    from conftest import REPO_ROOT

    # After adding a setting or changing a default, regenerate the files with
    # `python -m glider_adcp_nav.nodes.params` (edited docs alone do not fail this).
    for name, (_title, sections) in node_param_files().items():
        path = REPO_ROOT / "config" / name
        text = path.read_text()
        yaml.safe_load(text)
        for prefix, cls in sections:
            values = read_params_yaml(path, prefix)
            expected = {f: d for f, d, *_ in cls.describe() if d != ()}
            assert set(values) == set(expected), (name, prefix)
            got, want = cls.from_mapping(values).to_dict(), cls().to_dict()
            same = {k: got[k] == want[k] or (got[k] != got[k] and want[k] != want[k])
                    for k in want}  # NaN defaults (the datum) equal themselves here
            assert all(same.values()), (name, prefix, [k for k, ok in same.items() if not ok])
            lines = text.splitlines()
            for field in expected:
                at = next(i for i, line in enumerate(lines) if line.strip().startswith(field + ":"))
                assert lines[at - 1].strip().startswith("#"), f"{name}: {field} has no comment"


@pytest.mark.slow
def test_estimator_node_under_a_namespace_with_sim_time(ros, short_bag):
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock

    from msg_adapters import ros as adapters

    node = _estimator(ros, namespace="sg171", use_sim_time=True, diagnostics_period_s=0.2)
    out = _estimator_outputs(ros, prefix="/sg171/")
    clock_pub = out.node.create_publisher(Clock, "/clock", QoSProfile(depth=10))
    # Under a namespace the node listens and publishes on /sg171/...; /diagnostics stays
    # global and names the node with its namespace.
    assert node.resolve_topic_name("adcp/ensemble") == "/sg171/adcp/ensemble"
    clock_s = 1_800_000_000  # a simulated clock far from the data's times
    msg = Clock()
    msg.clock.sec = clock_s
    assert ros.spin_until(lambda: clock_pub.get_subscription_count() >= 1, 10)
    clock_pub.publish(msg)
    assert ros.spin_until(lambda: node.get_clock().now().nanoseconds == clock_s * 10**9, 10)
    _feed_in_lock_step(ros, short_bag, node, limit=300, namespace="sg171")
    assert out.messages["/sg171/odometry"]
    assert ros.spin_until(lambda: out.diagnostics("/sg171/estimator"), 5)
    # Output stamps are measurement times, neither the simulated nor the wall clock.
    stamps = [adapters.time_s_from_stamp(m.header.stamp)
              for m in out.messages["/sg171/odometry"]]
    first, last = [m[2] * 1e-9 for m in list(iter_bag_raw(short_bag))[:300:299]]
    assert first <= min(stamps) and max(stamps) <= last


@pytest.mark.slow
def test_replay_command_publishes_the_bag_and_exits_zero(ros, short_bag, tmp_path):
    import subprocess

    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import NavSatFix

    from rosutil import VENV_BIN, child_env

    listener = ros.add(__import__("rclpy").create_node("fix_listener", context=ros.context))
    fixes = []
    listener.create_subscription(
        NavSatFix, "gps/fix", fixes.append,
        QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE))
    env = child_env(ros.domain_id, tmp_path / "roslog")
    proc = subprocess.Popen([str(VENV_BIN / "glider-adcp-nav"), "replay", str(short_bag),
                             "--rate", "0", "--topics", "/gps/fix"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        ros.spin_until(lambda: proc.poll() is not None and len(fixes) >= 6, 60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.wait() == 0, proc.stdout.read()
    assert len(fixes) == 6
    bad = subprocess.run([str(VENV_BIN / "glider-adcp-nav"), "replay", str(tmp_path / "none")],
                         env=env, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "no such bag" in bad.stderr and "Traceback" not in bad.stderr


def test_an_unknown_executor_stops_a_node_with_a_clear_error(ros, tmp_path):
    import subprocess

    from rosutil import VENV_BIN, child_env

    env = dict(child_env(ros.domain_id, tmp_path / "roslog"),
               GLIDER_ADCP_NAV_EXECUTOR="multi")
    bad = subprocess.run([str(VENV_BIN / "estimator_node")], env=env, capture_output=True,
                         text=True, timeout=60)
    assert bad.returncode == 2 and "GLIDER_ADCP_NAV_EXECUTOR" in bad.stderr \
        and "'multi' is not 'single' or 'events'" in bad.stderr, bad.stderr
    assert "Traceback" not in bad.stderr


def test_an_argument_rcl_cannot_parse_stops_a_node_with_a_clear_error(ros, tmp_path):
    """A missing --params-file or a malformed -p: one line and exit 2, not a traceback
    from rclpy.init."""
    import subprocess

    from rosutil import VENV_BIN, child_env

    env = child_env(ros.domain_id, tmp_path / "roslog")
    cases = ((["--params-file", str(tmp_path / "none.yaml")], "Couldn't parse params file"),
             (["-p", "window_s"], "Couldn't parse parameter override rule"))
    for args, why in cases:
        bad = subprocess.run([str(VENV_BIN / "estimator_node"), "--ros-args", *args], env=env,
                             capture_output=True, text=True, timeout=60)
        assert bad.returncode == 2 and why in bad.stderr, bad.stderr
        assert "Traceback" not in bad.stderr and ", at /" not in bad.stderr


def test_a_misspelt_parameter_is_logged_not_silently_ignored(ros, tmp_path):
    """rcl passes a name no node declares without a word; the node logs those no
    glider_adcp_nav node has (another node's names, in a file for both, are not)."""
    import subprocess

    from rosutil import VENV_BIN, child_env

    params = tmp_path / "typo.yaml"
    params.write_text("/**:\n  ros__parameters:\n    publish_perod_s: 1.0\n"
                      "    prior_method: inverse2\n    rate: 10.0\n"  # postdive's, replay's
                      "    estimator:\n      windw_s: 100.0\n      window_s: 200.0\n"
                      "      post_dive_surface_layer_std_m_s: 0.2\n")
    proc = subprocess.Popen([str(VENV_BIN / "estimator_node"), "--ros-args",
                             "--params-file", str(params)],
                            env=child_env(ros.domain_id, tmp_path / "roslog"),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    try:
        for line in proc.stdout:
            lines.append(line)
            if "ready" in line:
                break
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    text = "".join(lines)
    assert "ignored parameter(s) that no glider_adcp_nav node has (misspelt?): " \
           "estimator.windw_s, publish_perod_s" in text, text
    assert "prior_method" not in text and "window_s," not in text and "rate" not in text
    # a setting only navigate's hand-over uses (the post-dive node makes it here)
    assert "estimator.post_dive_surface_layer_std_m_s is not used on the vehicle" in text, \
        text


def test_a_hand_over_at_the_surface_survives_a_restart(ros, short_dive, tmp_path):
    """A hand-over comes in the surface gap, when no sample arrives: it is checkpointed
    all the same, and the latched pair re-delivered to a restarted node, before any
    sample, is checked against the resumed window (it was rejected against the cold one:
    "matches no accepted GPS fix", and the next dive lost its prior, scale and layer)."""
    import dataclasses

    from glider_adcp_nav.estimators.prior import HandoverScalars

    record, path = short_dive.record, tmp_path / "window.npz"
    params = dict(checkpoint_path=str(path), checkpoint_period_s=3600.0,
                  checkpoint_resume_gap_s=1e6)
    first = _estimator(ros, **params)
    fix = record.post_dive_fix
    for t, stream, sample in record.iter_samples():
        if t > fix.time_s:
            break
        first._take(stream, sample)
    prior = dataclasses.replace(first.estimator.estimate().profile, time_s=fix.time_s,
                                label="prior")
    scalars = HandoverScalars(fix.time_s, 1.1 + 0j, 0.01, None, math.nan, False)
    unsaved = first.checkpoint_unsaved_samples
    first._set_prior(prior, scalars)
    assert first.handovers_received == 1
    assert first.checkpoint_unsaved_samples == unsaved + 1     # the next save takes it
    first._save_checkpoint()
    second = _estimator(ros, **params)
    second._set_prior(prior, scalars)                          # the latched pair, first
    second._take(stream, sample)               # the first sample decides the resume
    # resumed, and the hand-over it already took is not applied again
    assert second.resumed and second.handovers_received == 0
    assert second.handovers_redelivered == 1
    assert [p.time_s for p in second.estimator.levels.profiles] == [fix.time_s]


def _handed_over_at_the_pre_dive_fix(ros, short_dive, params):
    """(node, samples, index of the first sample after the pre-dive fix, prior, scalars):
    an estimator node fed the dive up to its pre-dive fix and handed over a flat 0.1 m/s
    east profile with a TTW scale of 1.1 there."""
    from glider_adcp_nav.estimators.prior import HandoverScalars
    from glider_adcp_nav.types import CurrentProfile

    node = _estimator(ros, **params)
    pre = short_dive.record.pre_dive_fix.time_s
    samples = list(short_dive.record.iter_samples())
    i = 0
    while samples[i][0] <= pre:
        node._take(samples[i][1], samples[i][2])
        i += 1
    d = np.arange(0.0, 151.0, 5.0)
    prior = CurrentProfile(pre, d, np.full(d.size, 0.1), np.zeros(d.size),
                           np.full(d.size, 0.02), np.full(d.size, 0.02),
                           np.ones(d.size, int), label="prior")
    scalars = HandoverScalars(pre, 1.1 + 0j, 0.01, None, math.nan, False)
    node._set_prior(prior, scalars)
    return node, samples, i, prior, scalars


@pytest.mark.parametrize("sample_first", [False, True])
def test_a_restart_well_into_a_dive_keeps_what_the_dive_showed(ros, short_dive, tmp_path,
                                                                sample_first):
    """Restarted 30 min into a dive (the default 900 s resume gap), the node gets the
    latched pair again: the previous surfacing's hand-over, stamped 30 min before the
    checkpoint's newest state. It used to decide "another dive" by that stamp and start
    cold (the pair then refused: no state, no prior, no scale), or, a sample first,
    resume and then apply the hand-over again (30 minutes of ADCP information gone).
    The saved window holds that hand-over: the node resumes and does not take it twice."""
    params = dict(checkpoint_path=str(tmp_path / "window.npz"), checkpoint_period_s=3600.0)
    first, samples, i, prior, scalars = _handed_over_at_the_pre_dive_fix(ros, short_dive,
                                                                          params)
    pre = prior.time_s
    assert first.handovers_received == 1
    while samples[i][0] <= pre + 1800.0:
        first._take(samples[i][1], samples[i][2])
        i += 1
    before = first.estimator.estimate()
    first._save_checkpoint()
    second = _estimator(ros, **params)
    if sample_first:
        second._take(samples[i][1], samples[i][2])
    second._set_prior(prior, scalars)                          # re-delivered
    if not sample_first:
        second._take(samples[i][1], samples[i][2])   # the first sample decides the resume
    assert second.resumed and second.handovers_redelivered == 1
    after = second.estimator.estimate()
    assert after.profile.observation_count.sum() == before.profile.observation_count.sum()
    assert after.ttw_scale == pytest.approx(before.ttw_scale, abs=1e-3)
    assert after.n_states >= before.n_states


def test_a_dive_whose_inverse_fails_still_hands_over(ros, seaglider_data_dir):
    """sg265's 12-minute trim dive p2650001: the two-profile inverse has no ascent bin,
    so its products are withheld (counted, logged), but the "statespace" hand-over needs
    only the hand-over smoother, as navigate's does (the graph used to withhold the
    hand-over too, and its next dive was 64 m worse than navigate's)."""
    from glider_adcp_nav.input_checks import untrustworthy_solution
    from glider_adcp_nav.io.seaglider import read_seaglider_dive
    from glider_adcp_nav.nodes.postdive_node import PostDiveNode

    record = read_seaglider_dive(seaglider_data_dir / "sg265_downward" / "p2650001.nc").record
    node = ros.add(PostDiveNode(context=ros.context))
    record_, fix, inverse, statespace, handover, _s = node._solve(
        record, record.post_dive_fix, node._mission)
    assert untrustworthy_solution(inverse) is not None       # the inverse did fail
    assert handover.profile.time_s == fix.time_s
    node._publish(record_, fix, inverse, statespace, handover)
    assert node.failures["UntrustworthyDive"] == 1 and "hand-over was made" in \
        node.last_dive_error
    assert node.last_handover is handover


def test_an_imu_that_leaves_one_variance_unstated_keeps_the_outputs(ros, short_dive):
    """An Imu with diag(1e-4, 1e-4, 0): 0 means "not stated" (docs/topics.md), so that
    axis gets default_attitude_std_rad; the odometry adapter refused the 0 and every
    output of the dive stopped, each failure counted as a rejection of the ADCP
    ensemble or fix that triggered it. A failing output is now counted as such
    (`publish_failed.<error>`), never against the input that was taken."""
    from msg_adapters.errors import MessageAdapterError

    node = _estimator(ros)
    node.inputs.attitude_covariance = np.diag([1e-4, 1e-4, 0.0])
    default = node.config.default_attitude_std_rad ** 2
    assert np.array_equal(node._attitude_covariance(), np.diag([1e-4, 1e-4, default]))
    samples = iter(short_dive.record.iter_samples())
    for _t, stream, sample in samples:
        node._take(stream, sample)
        if node.latest is not None:
            break
    assert not node.publish_failures and node.inputs.rejections.total == 0

    def refused(*_args, **_kwargs):
        raise MessageAdapterError("refused", reason="invalid_value")

    node.publish_estimate = refused
    for _t, stream, sample in samples:
        node._take(stream, sample)
        if node.publish_failures:
            break
    n = node.publish_failures["MessageAdapterError"]
    assert n >= 1 and set(node.publish_failures) == {"MessageAdapterError"}
    assert node.inputs.rejections.total == 0
    assert node.diagnostics_values()["publish_failed.MessageAdapterError"] == n
    # ... and the status says so: ERROR until an output goes out again
    level, message = node.diagnostics_level()
    assert level == 2 and message.startswith("outputs not published: refused"), message
    del node.publish_estimate
    for _t, stream, sample in samples:
        node._take(stream, sample)
        if node.publish_error is None:
            break
    assert node.diagnostics_level()[0] == 0


def test_the_resume_gap_holds_whichever_input_comes_first(ros, short_dive, tmp_path):
    """Restarted 1500 s after its saved state (resume gap 300 s), with the latched pair
    the saved window took: a cold start whether the pair or a sample comes first (the
    pair used to resume the window, hours old, by the saved window's own time)."""
    params = dict(checkpoint_path=str(tmp_path / "window.npz"), checkpoint_period_s=3600.0,
                  checkpoint_resume_gap_s=300.0)
    first, samples, i, prior, scalars = _handed_over_at_the_pre_dive_fix(ros, short_dive,
                                                                          params)
    pre = prior.time_s
    while samples[i][0] <= pre + 600.0:
        first._take(samples[i][1], samples[i][2])
        i += 1
    newest = first.estimator.newest_time_s
    first._save_checkpoint()
    while samples[i][0] <= newest + 1500.0:
        i += 1
    for sample_first in (True, False):
        second = _estimator(ros, **params)
        if sample_first:
            second._take(samples[i][1], samples[i][2])
        second._set_prior(prior, scalars)
        if not sample_first:
            second._take(samples[i][1], samples[i][2])
        assert not second.resumed, sample_first
