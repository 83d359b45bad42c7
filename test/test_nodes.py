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
from rosutil import RosTestContext

INPUT_TOPICS = ("/adcp/ensemble", "/attitude", "/pressure", "/ttw_velocity", "/gps/fix")


@pytest.fixture
def ros(monkeypatch, tmp_path):
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "roslog"))
    ctx = RosTestContext()
    yield ctx
    ctx.close()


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

def test_replay_and_recorder_pass_every_message_byte_for_byte(ros, short_bag, tmp_path):
    from glider_adcp_nav.nodes.recorder_node import RecorderNode
    from glider_adcp_nav.nodes.replay_node import ReplayNode

    out = tmp_path / "recorded"
    recorder = ros.add(RecorderNode(context=ros.context, parameter_overrides=_params(
        output=str(out), topics=[t.lstrip("/") for t in INPUT_TOPICS])))
    replay = ros.add(ReplayNode(context=ros.context, parameter_overrides=_params(
        bag=str(short_bag), rate=0.0)))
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
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import NavSatFix
    import time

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


def _feed_in_lock_step(ros, bag, *consumers):
    """Publish a bag's messages raw, in bag order, one at a time: each is published once
    every consumer has taken the previous one (deterministic order, unlike a timed
    replay sharing this thread's executor)."""
    import rclpy

    from glider_adcp_nav.nodes.replay_node import bag_topics, message_class, relative_topic
    from glider_adcp_nav.nodes.runtime import INPUT_QOS

    feeder = ros.add(rclpy.create_node("feeder", context=ros.context))
    pubs = {t: feeder.create_publisher(message_class(m), relative_topic(t), INPUT_QOS)
            for t, m in bag_topics(bag).items()}
    assert ros.spin_until(lambda: all(p.get_subscription_count() >= len(consumers)
                                      for p in pubs.values()), 10)
    total = lambda c: sum(c.inputs.received.values())  # noqa: E731
    for n, (topic, _msgtype, _time_ns, data) in enumerate(iter_bag_raw(bag), start=1):
        pubs[topic].publish(data)
        assert ros.spin_until(lambda: all(total(c) >= n for c in consumers), 10, step_s=0.01)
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


def test_postdive_node_publishes_the_whole_dive_solutions_and_the_prior(ros, short_dive,
                                                                        short_bag):
    from nav_msgs.msg import Path
    from sensor_msgs.msg import PointCloud2
    from diagnostic_msgs.msg import DiagnosticArray
    from msg_adapters import ros as adapters

    from glider_adcp_nav.estimators.inverse import solve_two_profile_inverse
    from glider_adcp_nav.estimators.statespace import solve_state_space, truncate_record
    from glider_adcp_nav.nodes.postdive_node import PostDiveNode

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
    prior = adapters.profile_from_cloud(out.messages["prior_profile"][-1])
    assert prior.label == "prior"
    np.testing.assert_allclose(prior.velocity_east_m_s,
                               statespace.profiles[0].velocity_east_m_s, atol=1e-6,
                               equal_nan=True)
    # Every message accounted for: all of them taken (none rejected in a clean bag).
    counts = _accounted(out.diagnostics("post-dive"))
    sent = {t: sum(1 for m in iter_bag_raw(short_bag) if m[0] == "/" + t) for t in counts}
    assert counts == {t: (sent[t], sent[t], 0) for t in counts}
