"""The diagnostics level of both nodes, case by case, and their services.

`InputHealth` (pure) decides rejection-rate WARN and stale-input ERROR; the nodes add
their own outcome (estimate / per-dive solution). Node cases use a private Context (the
`ros` fixture of conftest.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.parameter import Parameter

from glider_adcp_nav.nodes.health import ERROR, OK, WARN, InputHealth
from glider_adcp_nav.nodes.settings import EstimatorNodeConfig
from glider_adcp_nav.types import GliderState, GpsFix

T0 = 1.75e9


class Wall:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def health(**config):
    wall = Wall()
    return InputHealth(EstimatorNodeConfig(**config), clock=wall), wall


def test_ok_without_rejections_or_staleness():
    h, _ = health()
    for i in range(50):
        h.outcome(rejected=False)
        h.taken("ensembles", T0 + i)
    assert h.status() == (OK, "ok")


def test_warn_when_the_recent_rejection_rate_passes_the_threshold():
    h, _ = health(rejection_window_messages=20, rejection_warn_fraction=0.1)
    for _ in range(18):
        h.outcome(rejected=False)
    h.outcome(rejected=True)
    h.outcome(rejected=True)
    assert h.status()[0] == OK  # 2 of 20: exactly 10 %, not above
    h.outcome(rejected=True)    # 3 of the last 20
    level, message = h.status()
    assert level == WARN and "15% of the last 20" in message
    for _ in range(20):         # the window moves on: recovers
        h.outcome(rejected=False)
    assert h.status()[0] == OK


def test_error_when_adcp_or_ttw_goes_stale_while_submerged():
    h, wall = health(stale_input_s=120.0, submerged_depth_m=5.0)
    h.taken("ensembles", T0)
    h.taken("ttw", T0)
    h.taken("depths", T0 + 200.0, depth_m=2.0)  # at the surface: no ADCP is fine
    assert h.status()[0] == OK
    h.taken("depths", T0 + 201.0, depth_m=50.0)
    h.taken("ttw", T0 + 201.0)
    # just submerged: the surface interval is no ADCP gap (once an ERROR at every descent)
    assert h.status()[0] == OK
    h.taken("depths", T0 + 330.0, depth_m=80.0)
    h.taken("ttw", T0 + 330.0)
    level, message = h.status()
    assert level == ERROR and "no ADCP ensemble for the 129 s since submerging" in message
    h.taken("ensembles", T0 + 331.0)
    assert h.status()[0] == OK
    h.taken("ttw", T0 + 460.0)  # the ADCP stops under water
    h.taken("depths", T0 + 460.0, depth_m=80.0)
    level, message = h.status()
    assert level == ERROR and "no ADCP ensemble for 129 s while submerged" in message
    h.taken("ensembles", T0 + 461.0)
    assert h.status()[0] == OK
    wall.t = 121.0  # nothing arrives at all
    assert h.status()[0] == ERROR and "no input at all" in h.status()[1]
    h.arrived()
    assert h.status()[0] == OK


def test_error_when_the_depth_goes_stale_while_submerged():
    """Without depth samples "submerged" rests on the last one: the depth stream is
    named, not the ADCP that stops once the glider is back at the surface."""
    h, _ = health(stale_input_s=120.0, submerged_depth_m=5.0)
    h.taken("depths", T0, depth_m=100.0)
    for dt in (60.0, 121.0):
        h.taken("ensembles", T0 + dt)
        h.taken("ttw", T0 + dt)
    level, message = h.status()
    assert level == ERROR and message == "no depth sample for 121 s while submerged"


def test_warn_when_one_topic_s_recent_messages_are_all_rejected():
    """Six refused fixes among a thousand accepted messages are under the pooled rate
    but are every fix of a surfacing: the topic and the reason are named."""
    h, _ = health(rejection_window_messages=200, rejection_warn_fraction=0.1)
    for _ in range(6):
        h.outcome(False, "gps/fix")
    for k in range(1000):
        h.outcome(False, "attitude")
        if k % 200 == 199:
            h.outcome(True, "gps/fix", "gps/fix:wrong_frame_id")
    assert h.status()[0] == WARN
    assert h.status()[1] == ("the last 5 gps/fix messages were all rejected "
                             "(gps/fix:wrong_frame_id)")
    h.outcome(False, "gps/fix")
    assert h.status() == (OK, "ok")
    h.outcome(True, "attitude", "attitude:undecodable")
    h.outcome(True, "attitude", "attitude:undecodable")
    assert h.status()[0] == OK  # two in a row: not yet a pattern


def test_the_node_outcome_comes_first():
    h, _ = health()
    assert h.status(failure="estimate failed: x") == (ERROR, "estimate failed: x")
    assert h.status(warning="no GPS fix yet") == (WARN, "no GPS fix yet")


# --- the nodes --------------------------------------------------------------------------


class _Estimate:
    def __init__(self, anchored):
        self.state = GliderState(T0, 0, 0, 10, 0, 0, np.eye(4), position_anchored=anchored)


def test_estimator_level_for_each_case(ros):
    from glider_adcp_nav.nodes.estimator_node import EstimatorNode

    node = ros.add(EstimatorNode(context=ros.context, namespace="sg171"))
    assert node.diagnostics_level()[0] == WARN            # no estimate yet
    node.latest = _Estimate(anchored=False)
    assert node.diagnostics_level() == (WARN, "no GPS fix yet: position not anchored")
    node.latest = _Estimate(anchored=True)
    assert node.diagnostics_level() == (OK, "ok")
    node.estimate_error = "EstimationError: singular"      # the latest estimate failed
    level, message = node.diagnostics_level()
    assert level == ERROR and "estimate failed" in message
    node.estimate_error = None
    node._checkpoint_error = "[Errno 28] No space left on device"  # every save fails
    level, message = node.diagnostics_level()
    assert level == WARN and message.startswith("checkpoints not saved (")
    assert message.endswith("No space left on device")
    node._checkpoint_error = None
    assert node.diagnostics_level() == (OK, "ok")
    for _ in range(node.config.rejection_window_messages):
        node.inputs.health.outcome(rejected=True)
    assert node.diagnostics_level()[0] == WARN
    node.inputs.health.taken("depths", T0 + 1000, depth_m=100.0)
    assert node.diagnostics_level()[0] == WARN             # just submerged
    node.inputs.health.taken("depths", T0 + 1001 + node.config.stale_input_s, depth_m=100.0)
    assert node.diagnostics_level()[0] == ERROR            # no ADCP/TTW, submerged
    # hardware_id = the glider's namespace
    from msg_adapters import ros as adapters
    got = []
    node.latest = None
    node._pub["/diagnostics"].publish = got.append
    node.publish_diagnostics()
    assert adapters.diagnostics_from_msg(got[0])[0]["hardware_id"] == "/sg171"


def test_odometry_depth_variance_grows_with_the_depth_sample_s_age(ros):
    """A pressure stream lost under water left the depth frozen at +-0.5 m for half an
    hour: beyond 60 s the variance grows as a glider can move vertically (0.5 m/s)."""
    from glider_adcp_nav.nodes.estimator_node import EstimatorNode

    node = ros.add(EstimatorNode(context=ros.context))
    stated = node.config.default_depth_std_m ** 2
    node._depths.append((T0, 50.0))
    assert node._depth_variance(T0 + 20.0) == stated
    assert node._depth_variance(T0 + 60.0) == stated
    assert node._depth_variance(T0 + 1860.0) == pytest.approx(stated + (0.5 * 1800.0) ** 2)
    node._depths.append((T0 + 2000.0, 0.4))  # at the surface: no samples until it dives
    assert node._depth_variance(T0 + 2300.0) == stated


def test_postdive_level_follows_the_latest_dive(ros):
    from glider_adcp_nav.nodes.postdive_node import PostDiveNode

    node = ros.add(PostDiveNode(context=ros.context))
    assert node.diagnostics_level()[0] == OK
    node.last_dive_error = "post-dive solution failed: too few ensembles"
    assert node.diagnostics_level()[0] == ERROR
    node.last_dive_error = None  # what the next good dive does (_publish_solutions)
    assert node.diagnostics_level()[0] == OK
    # the header stamp: 0 before a dive, then the fix that ended the latest one solved
    got = []
    node._pub["/diagnostics"].publish = got.append
    node.publish_diagnostics()
    node._last_dive = (None, GpsFix(T0 + 5.0, 47.0, -122.0), None)
    node.publish_diagnostics()
    assert [m.header.stamp.sec for m in got] == [0, int(T0 + 5.0)]


def test_dynamic_parameters_are_checked_and_the_rest_read_only(ros):
    from glider_adcp_nav.nodes.estimator_node import EstimatorNode

    node = ros.add(EstimatorNode(context=ros.context))
    d = node.describe_parameter("pressure_offset_pa")
    assert d.read_only and "[Pa]" in d.description and "101325" in d.description
    assert d.floating_point_range[0].from_value == 0.0
    assert node.describe_parameter("estimator.window_s").read_only
    ok = node.set_parameters([Parameter("rejection_warn_fraction", value=0.5)])[0]
    assert ok.successful and node.config.rejection_warn_fraction == 0.5
    assert node.inputs.health.config.rejection_warn_fraction == 0.5
    bad = node.set_parameters([Parameter("rejection_warn_fraction", value=1.5)])[0]
    assert not bad.successful and node.config.rejection_warn_fraction == 0.5
    assert not node.set_parameters([Parameter("map_frame", value="world")])[0].successful


def test_map_frame_parameter_reaches_the_prior_check(ros):
    """With map_frame:=world the estimator accepts the prior the post-dive node (also
    map_frame:=world) publishes in that frame, and rejects one in another frame."""
    from glider_adcp_nav.nodes.estimator_node import EstimatorNode
    from glider_adcp_nav.types import CurrentProfile
    from msg_adapters import ros as adapters

    node = ros.add(EstimatorNode(context=ros.context, parameter_overrides=[
        Parameter("map_frame", value="world")]))
    depth = np.arange(5.0, 50.0, 5.0)
    prior = CurrentProfile(T0, depth, np.zeros(depth.size), np.zeros(depth.size),
                           np.full(depth.size, 0.1), np.full(depth.size, 0.1),
                           np.ones(depth.size, int), label="prior")
    node._on_prior(adapters.profile_to_cloud(prior, frame_id="world"))
    assert not node.inputs.rejections.counts
    node._on_prior(adapters.profile_to_cloud(prior, frame_id="map"))
    assert node.inputs.rejections.counts == {"prior_profile:wrong_frame_id": 1}


def test_reset_service_restarts_the_mission_state(ros):
    from std_srvs.srv import Trigger

    from glider_adcp_nav.nodes.estimator_node import EstimatorNode
    from glider_adcp_nav.nodes.postdive_node import PostDiveNode

    est = ros.add(EstimatorNode(context=ros.context))
    post = ros.add(PostDiveNode(context=ros.context))
    old = est.estimator
    est.datum_deg = (47.0, -122.0)
    client_node = ros.add(__import__("rclpy").create_node("client", context=ros.context))
    for name, _node in (("/estimator/reset", est), ("/postdive/reset", post),
                       ("/postdive/resolve_last_dive", post)):
        client = client_node.create_client(Trigger, name)
        assert ros.spin_until(client.service_is_ready, 10), name
        future = client.call_async(Trigger.Request())
        assert ros.spin_until(future.done, 10), name
        result = future.result()
        if name.endswith("resolve_last_dive"):
            assert not result.success and "no dive" in result.message
        else:
            assert result.success, result.message
    assert ros.spin_until(lambda: est.estimator is not old, 10)  # the worker ran it
    assert est.datum_deg is None and est.resets == 1 and post.resets == 1
    assert math.isnan(est.inputs.depth_variance_m2)


def test_input_frames_and_pressure_offset_are_parameters(ros):
    from glider_adcp_nav.nodes.postdive_node import PostDiveNode
    from glider_adcp_nav.types import Attitude, DepthSample, GpsFix
    from msg_adapters import ros as adapters

    node = ros.add(PostDiveNode(context=ros.context, parameter_overrides=[
        Parameter("attitude_frame", value="imu_link"), Parameter("gps_frame", value=""),
        Parameter("pressure_offset_pa", value=0.0)]))
    convert = node.inputs._converters
    attitude = adapters.attitude_to_msg(Attitude(T0, 0.1, 0.0, 0.0), frame_id="imu_link")
    assert convert["attitudes"](attitude).yaw_rad == pytest.approx(0.1)
    attitude.header.frame_id = "base_link"
    node.inputs._on_message("attitudes", attitude)
    assert node.inputs.rejections.counts == {"attitude:wrong_frame_id": 1}
    fix = adapters.gps_fix_to_msg(GpsFix(T0, 47.0, -122.0), frame_id="gps_link")
    assert convert["gps_fixes"](fix).latitude_deg == 47.0       # empty: any frame
    # pressure_offset_pa 0: a driver publishing sea pressure
    sea = adapters.depth_to_msg(DepthSample(T0, 100.0), 45.0, pressure_offset_pa=0.0)
    assert convert["depths"](sea).depth_m == pytest.approx(100.0, abs=1e-9)


def test_postdive_path_datum_is_the_latest_published_before_the_dive_end(ros):
    from glider_adcp_nav.nodes.postdive_node import PostDiveNode
    from msg_adapters import ros as adapters

    node = ros.add(PostDiveNode(context=ros.context))
    node.first_fix_deg = (10.0, 20.0)
    assert node.map_datum_for(T0) == ((10.0, 20.0), "first_fix")
    node._on_datum(adapters.datum_to_navsatfix(T0, 47.0, -122.0))
    node._on_datum(adapters.datum_to_navsatfix(T0 + 3600, 47.1, -122.1))  # next segment
    assert node.map_datum_for(T0 + 3600) == ((47.0, -122.0), "topic")
    assert node.map_datum_for(T0 + 7200) == ((47.1, -122.1), "topic")
    node._on_datum(adapters.datum_to_navsatfix(T0, 47.0, -122.0, frame_id="world"))
    assert node.inputs.rejections.counts == {"datum:wrong_frame_id": 1}


def test_inputs_take_best_effort_and_reliable_publishers_and_qos_overrides(ros):
    import rclpy
    from rclpy.qos import ReliabilityPolicy, qos_profile_sensor_data

    from glider_adcp_nav.nodes.estimator_node import EstimatorNode
    from glider_adcp_nav.types import DepthSample
    from msg_adapters import ros as adapters

    node = ros.add(EstimatorNode(context=ros.context))
    feeder = ros.add(rclpy.create_node("qos_feeder", context=ros.context))
    msg_type = adapters.message_class("sensor_msgs/msg/FluidPressure")
    for i, qos in enumerate((qos_profile_sensor_data, adapters.qos_profile("input"))):
        pub = feeder.create_publisher(msg_type, "pressure", qos)
        assert ros.spin_until(lambda: pub.get_subscription_count() >= 1, 10), qos.reliability
        pub.publish(adapters.depth_to_msg(DepthSample(T0 + i, 10.0), 45.0))
        assert ros.spin_until(lambda: node.inputs.received["depths"] == i + 1, 10)
        feeder.destroy_publisher(pub)
    # The standard QoS overriding parameters reach the input subscriptions.
    reliable = ros.add(EstimatorNode(context=ros.context, namespace="sg2", parameter_overrides=[
        Parameter("qos_overrides./sg2/pressure.subscription.reliability", value="reliable")]))
    infos = {i.node_name: i.qos_profile.reliability for i in
             reliable.get_subscriptions_info_by_topic("/sg2/pressure")}
    assert infos == {"estimator": ReliabilityPolicy.RELIABLE}
    infos = {i.node_name: i.qos_profile.reliability for i in
             node.get_subscriptions_info_by_topic("/pressure")}
    assert infos == {"estimator": ReliabilityPolicy.BEST_EFFORT}
