"""Node-level reproductions of issue #14: the post-dive node shares the estimator's input
checks (a fix at depth, a depth spike), stamps far ahead of the clock are rejected as
`future` instead of making every later input late, and a foreign prior is refused."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from glider_adcp_nav.dive import DiveRecord
from glider_adcp_nav.io.bag import write_dive_bag

from test_nodes import Listener, _estimator, _feed_in_lock_step, _params, short_bag, short_dive  # noqa: F401


@pytest.fixture(scope="module")
def hostile_bag(short_dive, tmp_path_factory):
    """The short dive plus one GPS fix at 100+ m depth mid-dive (before #14 it ended the
    dive there) and one 1000 m depth spike."""
    rec = short_dive.record
    t0, t1 = rec.submerged_interval_s
    deep = next(d for d in rec.depths if d.depth_m > 50.0 and d.time_s > 0.5 * (t0 + t1))
    fix = replace(rec.gps_fixes[0], time_s=deep.time_s + 1.0)
    k = len(rec.depths) // 2
    spike = replace(rec.depths[k], time_s=0.5 * (rec.depths[k].time_s
                                                 + rec.depths[k + 1].time_s), depth_m=1000.0)
    hostile, _ = DiveRecord.from_unsorted(
        ensembles=rec.ensembles, depths=rec.depths + (spike,), attitudes=rec.attitudes,
        ttw=rec.ttw, gps_fixes=rec.gps_fixes + (fix,))
    path = tmp_path_factory.mktemp("bags") / "hostile"
    write_dive_bag(hostile, path)
    return path


def test_postdive_node_gates_a_fix_at_depth_and_a_depth_spike(ros, short_dive, hostile_bag):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import PointCloud2

    from glider_adcp_nav.estimators.sliding_window import SlidingWindowConfig
    from glider_adcp_nav.estimators.statespace import solve_state_space, truncate_record
    from glider_adcp_nav.nodes.postdive_node import PostDiveNode
    from msg_adapters import ros as adapters

    node = ros.add(PostDiveNode(context=ros.context, parameter_overrides=_params(
        diagnostics_period_s=0.2)))
    out = Listener(ros, {"prior_profile": (PointCloud2, True),
                         "/diagnostics": (DiagnosticArray, False)})
    _feed_in_lock_step(ros, hostile_bag, node)
    assert ros.spin_until(lambda: out.messages["prior_profile"] and node.inputs.held == 0
                          and not node._solutions, 60)
    # One dive (the fix at depth no longer ends it), solved, both samples counted.
    assert node.dives_completed == 1 and not node.failures
    assert dict(node.inputs.rejections.counts) == {"gps/fix:gps_while_submerged": 1,
                                                   "pressure:implausible_depth_rate": 1}
    # ... and without effect: the prior is that of the clean dive.
    record = short_dive.record
    clean = solve_state_space(truncate_record(record, record.post_dive_fix.time_s),
                              SlidingWindowConfig().post_dive_config())  # the hand-over's
    prior = adapters.profile_from_cloud(out.messages["prior_profile"][-1])
    np.testing.assert_allclose(prior.velocity_east_m_s, clean.profiles[0].velocity_east_m_s,
                               atol=1e-6, equal_nan=True)


def test_a_far_future_stamp_is_rejected_and_later_inputs_are_not_late(ros, short_dive,
                                                                      short_bag):
    import rclpy

    from msg_adapters import ros as adapters
    from msg_adapters.ros import qos_profile
    INPUT_QOS = qos_profile("input")

    node = _estimator(ros, diagnostics_period_s=0.2)
    feeder = ros.add(rclpy.create_node("future_feeder", context=ros.context))
    pub = feeder.create_publisher(type(adapters.ttw_to_msg(short_dive.record.ttw[0])),
                                  "ttw_velocity", INPUT_QOS)
    assert ros.spin_until(lambda: pub.get_subscription_count() >= 1, 10)
    future = replace(short_dive.record.ttw[3], time_s=2.1e9)   # 2036, ahead of the clock
    pub.publish(adapters.ttw_to_msg(future))
    assert ros.spin_until(lambda: node.inputs.rejections.counts.get("ttw_velocity:future"), 10)
    n = _feed_in_lock_step(ros, short_bag, node)
    late = {k: v for k, v in node.inputs.rejections.counts.items() if k.endswith(":late")}
    assert not late, late
    assert sum(node.inputs.accepted.values()) == n
    assert node.latest is not None and node.latest.state.position_anchored


def test_estimator_refuses_a_prior_stamped_at_no_fix_of_its_own(ros, short_dive, short_bag):
    import rclpy
    from sensor_msgs.msg import PointCloud2

    from msg_adapters import ros as adapters
    from msg_adapters.ros import qos_profile
    LATCHED_QOS = qos_profile("latched")

    node = _estimator(ros, diagnostics_period_s=0.2)
    _feed_in_lock_step(ros, short_bag, node)
    profile = node.latest.profile
    foreign = replace(profile, time_s=profile.time_s - 7200.0, label="prior",
                      velocity_north_m_s=profile.velocity_north_m_s + 0.5)
    pub_node = ros.add(rclpy.create_node("foreign_prior", context=ros.context))
    pub = pub_node.create_publisher(PointCloud2, "prior_profile", LATCHED_QOS)
    pub.publish(adapters.profile_to_cloud(foreign, frame_id="map"))
    assert ros.spin_until(lambda: node.inputs.rejections.counts.get(
        "prior_profile:prior_time_unmatched"), 20), dict(node.inputs.rejections.counts)
    assert node.priors_received == 0


@pytest.mark.slow
def test_a_3_km_error_on_the_post_dive_fix_is_rejected_by_both_nodes(ros, tmp_path):
    """Two dives; the second post-dive fix moved 3 km north (#14 item 3: it moved the mean
    north current 0.014 -> 0.42 m/s, silently). Both nodes reject it with one reason, the
    post-dive node solves the dive with the next fix, 240 s later."""
    from sensor_msgs.msg import PointCloud2
    from test_fix_gate import with_post_fix_moved

    from glider_adcp_nav.estimators.statespace import solve_state_space, truncate_record
    from glider_adcp_nav.input_checks import depth_mean_current
    from glider_adcp_nav.nodes.postdive_node import PostDiveNode
    from glider_adcp_nav.simulation import load_scenario, simulate_mission
    from msg_adapters import ros as adapters

    first, second = (d.record for d in simulate_mission(load_scenario("downlooking_shallow"),
                                                        2, seed=5))
    bad = with_post_fix_moved(second, 3000.0)
    both, _ = DiveRecord.from_unsorted(**{s: getattr(first, s) + getattr(bad, s) for s in (
        "ensembles", "depths", "attitudes", "ttw", "gps_fixes")})
    write_dive_bag(both, tmp_path / "bag")
    postdive = ros.add(PostDiveNode(context=ros.context, parameter_overrides=_params(
        diagnostics_period_s=0.2, **{"statespace.max_depth_m": 200.0})))
    estimator = _estimator(ros, diagnostics_period_s=0.2)
    out = Listener(ros, {"prior_profile": (PointCloud2, True)})
    _feed_in_lock_step(ros, tmp_path / "bag", postdive, estimator)
    assert ros.spin_until(lambda: postdive.dives_completed == 2 and not postdive._solutions
                          and len(out.messages["prior_profile"]) >= 2, 120)
    key = "gps/fix:fix_disagrees_with_prediction"
    assert postdive.inputs.rejections.counts.get(key) == 1
    assert estimator.inputs.rejections.counts.get(key) == 1
    assert not postdive.failures
    # The second dive's mean current is that of a clean solve, not 3 km / dive time off.
    clean = solve_state_space(truncate_record(second, second.post_dive_fix.time_s))
    want, _, _ = depth_mean_current(clean.profiles[0])
    got, _, _ = depth_mean_current(adapters.profile_from_cloud(out.messages["prior_profile"][-1]))
    assert abs(got - want) < 0.05, (got, want)


def test_replay_retries_what_a_full_writer_refuses_and_loses_nothing(ros, short_bag):
    """A reliable keep-all writer whose subscribers do not keep up refuses the write after
    its blocking time (`RCLError: cannot publish data`, the 30-dive replay at 1000x of
    #14 item 7): the replay keeps the message, retries, and delivers every one."""
    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import NavSatFix

    from glider_adcp_nav.nodes.replay_node import ReplayNode

    listener = ros.add(__import__("rclpy").create_node("fix_listener", context=ros.context))
    fixes = []
    listener.create_subscription(
        NavSatFix, "gps/fix", fixes.append,
        QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE))
    replay = ros.add(ReplayNode(context=ros.context, parameter_overrides=_params(
        bag=str(short_bag), rate=0.0, topics=["/gps/fix"])))
    pub = replay._replay_pubs["/gps/fix"]
    publish, refusals = pub.publish, [3]

    def full_history(data):  # the first three writes of the third fix are refused
        if replay.published == 2 and refusals[0]:
            refusals[0] -= 1
            raise RCLError("cannot publish data")
        publish(data)

    pub.publish = full_history
    assert ros.spin_until(lambda: replay.step() is None and len(fixes) == 6, 30)
    assert replay.publish_retries == 3 and replay.published == 6
    assert [m.header.stamp.sec for m in fixes] == sorted(m.header.stamp.sec for m in fixes)


def test_replay_stops_quietly_once_the_context_is_shut_down(short_bag, tmp_path,
                                                            monkeypatch):
    """SIGINT/SIGTERM shut the context down while the replay loop runs: the next step
    publishes nothing and ends the replay (no RCLError after shutdown)."""
    import rclpy

    from glider_adcp_nav.nodes.replay_node import ReplayNode

    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "roslog"))
    context = rclpy.Context()
    rclpy.init(context=context)
    replay = ReplayNode(context=context, parameter_overrides=_params(
        bag=str(short_bag), rate=0.0, wait_for_subscribers_s=0.0, max_messages_per_s=1000.0))
    try:
        for _ in range(100):
            if replay.step() is None or replay.published > 10:
                break
        sent = replay.published
        assert 0 < sent and not replay.done
        context.try_shutdown()
        assert replay.step() is None
        assert replay.stopped_early and replay.published == sent
    finally:
        replay.destroy_node()
        rclpy.try_shutdown(context=context)
