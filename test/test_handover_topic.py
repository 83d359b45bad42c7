"""The hand-over over ROS (#13): `prior_handover` adapters (round trip, NaN/None fields,
malformed messages), the plausibility rule of the scalars, the pairing of the two
messages, and the estimator node applying profile + scalars through `hand_over` (and
rejecting a hostile hand-over whole, counted)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from glider_adcp_nav.estimators.prior import Handover, HandoverScalars
from glider_adcp_nav.input_checks import InputCheckConfig, Rejection, check_handover_scalars
from glider_adcp_nav.nodes.prior import HandoverPairing
from glider_adcp_nav.types import CurrentProfile
from msg_adapters import MessageAdapterError
from msg_adapters import bag as bag_adapters
from msg_adapters import ros as ros_adapters

T0 = 1.7e9 + 0.123456  # a real epoch with a fraction: the float64 time_s must survive

FULL = HandoverScalars(T0, 1.21 - 0.07j, 0.004, 0.05 - 0.1j, 0.02, False)
SHORT = HandoverScalars(T0, None, math.nan, None, math.nan, True)


def _profile(time_s=T0, level=0.1 + 0.05j):
    depth = np.arange(0.0, 201.0, 10.0)
    n = depth.size
    return CurrentProfile(time_s, depth, np.full(n, level.real), np.full(n, level.imag),
                          np.full(n, 0.01), np.full(n, 0.01), np.ones(n, int), label="prior")


@pytest.mark.parametrize("adapters", [ros_adapters, bag_adapters], ids=["rclpy", "rosbags"])
@pytest.mark.parametrize("scalars", [FULL, SHORT], ids=["full", "short_dive"])
def test_handover_scalars_round_trip(adapters, scalars):
    back = adapters.handover_from_msg(adapters.handover_to_msg(scalars))
    assert back.time_s == scalars.time_s
    for name in ("ttw_scale", "surface_layer", "short_dive"):
        assert getattr(back, name) == getattr(scalars, name), name
    for name in ("ttw_scale_std", "surface_layer_std_m_s"):
        a, b = getattr(back, name), getattr(scalars, name)
        assert a == b or (math.isnan(a) and math.isnan(b)), name


def test_handover_scalars_make_the_whole_handover_again():
    profile = _profile()
    handover = Handover(profile, FULL.ttw_scale, FULL.ttw_scale_std, FULL.surface_layer,
                        FULL.surface_layer_std_m_s, False)
    assert handover.scalars == FULL
    again = handover.scalars.with_profile(profile)
    assert again.profile is profile and again.scalars == FULL


def _message(values, labels=None):
    from msg_adapters.handover import HANDOVER_FIELDS

    labels = HANDOVER_FIELDS if labels is None else labels
    msg = ros_adapters.handover_to_msg(FULL)
    msg.layout.dim[0].label = ",".join(labels)
    msg.layout.dim[0].size = len(values)
    msg.data = [float(v) for v in values]
    return msg


@pytest.mark.parametrize("change, reason", [
    (lambda v: v.__setitem__(0, math.nan), "bad_stamp"),
    (lambda v: v.__setitem__(2, math.nan), "invalid_value"),      # half a TTW scale
    (lambda v: v.__setitem__(7, 0.5), "invalid_value"),           # short_dive not 0/1
])
def test_malformed_handover_messages_are_errors_with_a_reason(change, reason):
    values = list(ros_adapters.handover_to_msg(FULL).data)
    change(values)
    with pytest.raises(MessageAdapterError) as err:
        ros_adapters.handover_from_msg(_message(values))
    assert err.value.reason == reason


def test_handover_message_fields_are_found_by_label_and_checked():
    from msg_adapters.handover import HANDOVER_FIELDS

    values = list(ros_adapters.handover_to_msg(FULL).data)
    order = list(reversed(range(len(values))))
    reordered = _message([values[k] for k in order], [HANDOVER_FIELDS[k] for k in order])
    assert ros_adapters.handover_from_msg(reordered) == FULL
    with pytest.raises(MessageAdapterError) as err:
        ros_adapters.handover_from_msg(_message(values[:-1], HANDOVER_FIELDS[:-1]))
    assert err.value.reason == "wrong_fields"
    twice = _message(values + [2.9], HANDOVER_FIELDS + ("ttw_scale_re",))
    with pytest.raises(MessageAdapterError, match="given twice") as err:
        ros_adapters.handover_from_msg(twice)
    assert err.value.reason == "wrong_fields"
    # a label this version does not know (an earlier version's level_variance_m2_s2)
    older = _message(values + [3e-4], HANDOVER_FIELDS + ("level_variance_m2_s2",))
    assert ros_adapters.handover_from_msg(older) == FULL
    truncated = _message(values)
    truncated.data = values[:-1]
    with pytest.raises(MessageAdapterError) as err:
        ros_adapters.handover_from_msg(truncated)
    assert err.value.reason == "length_mismatch"
    with pytest.raises(MessageAdapterError) as err:
        ros_adapters.handover_from_msg(ros_adapters.profile_to_cloud(_profile()))
    assert err.value.reason == "wrong_type"


@pytest.mark.parametrize("field, value", [
    ("ttw_scale", 25.0 + 0j),               # |a| absurd
    ("ttw_scale", 0.1 + 0j),
    ("ttw_scale", -1.0 + 0j),               # the flight model's direction reversed
    ("ttw_scale", complex(math.inf, 0.0)),
    ("ttw_scale_std", math.nan),            # NaN std with a scale
    ("ttw_scale_std", 0.0),                 # would pin the window to it
    ("ttw_scale_std", 1e6),                 # would make the window forget its own
    ("surface_layer_std_m_s", 5.0),
    ("surface_layer", 3.0 + 0j),            # 3 m/s of windage
    ("surface_layer_std_m_s", math.nan),
    ("short_dive", True),                   # a short dive with a scale
])
def test_implausible_handover_scalars_are_rejected(field, value):
    from dataclasses import replace

    config = InputCheckConfig()
    assert check_handover_scalars(config, FULL).reason is None
    assert check_handover_scalars(config, SHORT).reason is None
    verdict = check_handover_scalars(config, replace(FULL, **{field: value}))
    assert verdict.reason is Rejection.HANDOVER_IMPLAUSIBLE, verdict


def test_pairing_in_either_order_and_expiry():
    profile = _profile()
    pairing = HandoverPairing(wait_s=2.0)
    assert pairing.add_profile(profile, now=0.0) is None
    # The profile's stamp went through builtin_interfaces/Time: equal within 1 ms.
    assert pairing.add_scalars(HandoverScalars(T0 + 2e-7), now=0.1) is profile
    assert pairing.add_scalars(FULL, now=1.0) is None
    assert pairing.add_profile(profile, now=1.5) is FULL
    assert pairing.expired(now=100.0) == ([], [])
    # Unpaired: a profile of another stamp goes on alone, lone scalars are dropped.
    other = _profile(T0 + 3600.0)
    pairing.add_profile(other, now=10.0)
    pairing.add_scalars(FULL, now=10.0)
    assert pairing.expired(now=11.0) == ([], [])
    assert pairing.expired(now=12.5) == ([other], [FULL])
    assert pairing.expired(now=20.0) == ([], [])


# --- the estimator node ---------------------------------------------------------------

def _estimator_after_a_fix(ros, **params):
    """An estimator node that accepted a few inputs and a GPS fix at T_FIX, in process."""
    from glider_adcp_nav.simulation import load_scenario, simulate_dive

    from test_nodes import _estimator

    node = _estimator(ros, diagnostics_period_s=0.2, **params)
    record = simulate_dive(load_scenario("downlooking_shallow"), seed=3).record
    fix = record.gps_fixes[0]
    samples = [x for x in record.iter_samples() if x[0] <= fix.time_s + 60.0]
    from glider_adcp_nav.nodes.estimator_node import FEEDERS

    for _t, stream, sample in samples:
        getattr(node.estimator, FEEDERS[stream])(sample)
    return node, fix


def _level(estimate) -> complex:
    """The window's depth-mean current (0 before any cell): a prior that agrees with it."""
    p = estimate.profile
    if not np.isfinite(p.velocity_east_m_s).any():
        return 0j
    return complex(np.nanmean(p.velocity_east_m_s), np.nanmean(p.velocity_north_m_s))


def _publish(ros, node, topic, msg):
    import rclpy

    from msg_adapters import TOPICS

    pub_node = ros.add(rclpy.create_node(f"pub_{topic}", context=ros.context))
    pub = pub_node.create_publisher(ros_adapters.message_class(TOPICS[topic].msgtype), topic,
                                    ros_adapters.qos_profile("latched"))
    assert ros.spin_until(lambda: pub.get_subscription_count() >= 1, 10)
    pub.publish(msg)


@pytest.mark.parametrize("first", ["prior_profile", "prior_handover"])
def test_estimator_node_applies_profile_and_scalars_together(ros, first):
    node, fix = _estimator_after_a_fix(ros, **{"estimator.max_depth_m": 200.0})
    own = node.estimator.estimate()
    profile = _profile(fix.time_s, _level(own))
    scalars = HandoverScalars(fix.time_s, 1.21 - 0.07j, 1e-4, 0.05 - 0.1j, 1e-4)
    msgs = {"prior_profile": ros_adapters.profile_to_cloud(profile),
            "prior_handover": ros_adapters.handover_to_msg(scalars)}
    second = next(t for t in msgs if t != first)
    _publish(ros, node, first, msgs[first])
    _publish(ros, node, second, msgs[second])
    assert ros.spin_until(lambda: node.handovers_received == 1 and node.inputs.held == 0, 20), \
        dict(node.inputs.rejections.counts)
    after = node.estimator.estimate()
    # The window forgot its own a and w: the hand-over's (std 1e-4, no data since).
    assert after.ttw_scale_complex == pytest.approx(scalars.ttw_scale, abs=1e-6)
    assert after.surface_layer_m_s == pytest.approx(scalars.surface_layer, abs=1e-6)
    assert abs(own.ttw_scale_complex - scalars.ttw_scale) > 0.1
    assert node.priors_without_handover == 0 and not node.inputs.rejections.counts


def test_estimator_node_profile_alone_keeps_the_windows_scale(ros):
    node, fix = _estimator_after_a_fix(ros, handover_wait_s=0.3,
                                       **{"estimator.max_depth_m": 200.0})
    own = node.estimator.estimate()
    _publish(ros, node, "prior_profile", ros_adapters.profile_to_cloud(
        _profile(fix.time_s, _level(own))))
    assert ros.spin_until(lambda: node.priors_received == 1 and node.inputs.held == 0, 20)
    assert node.priors_without_handover == 1 and node.handovers_received == 0
    assert node.estimator.estimate().ttw_scale_complex == pytest.approx(
        own.ttw_scale_complex, abs=1e-6)
    # Lone scalars (no profile of their stamp) are dropped and counted.
    _publish(ros, node, "prior_handover", ros_adapters.handover_to_msg(
        HandoverScalars(fix.time_s + 10.0, 1.1 + 0j, 0.01)))
    assert ros.spin_until(lambda: node.inputs.rejections.counts.get(
        "prior_handover:no_profile") == 1, 20), dict(node.inputs.rejections.counts)


@pytest.mark.parametrize("hostile", [
    HandoverScalars(0.0, 40.0 + 0j, 0.01),                 # |a| absurd
    HandoverScalars(0.0, 1.1 + 0j, math.nan),              # NaN std
], ids=["absurd_scale", "nan_std"])
def test_estimator_node_rejects_a_hostile_handover_whole(ros, hostile):
    from dataclasses import replace

    node, fix = _estimator_after_a_fix(ros, **{"estimator.max_depth_m": 200.0})
    own = node.estimator.estimate()
    _publish(ros, node, "prior_profile", ros_adapters.profile_to_cloud(
        _profile(fix.time_s, _level(own))))
    _publish(ros, node, "prior_handover", ros_adapters.handover_to_msg(
        replace(hostile, time_s=fix.time_s)))
    assert ros.spin_until(lambda: node.inputs.rejections.counts.get(
        "prior_handover:handover_implausible") == 1 and node.inputs.held == 0, 20), \
        dict(node.inputs.rejections.counts)
    assert node.priors_received == 0 and node.handovers_received == 0
    after = node.estimator.estimate()
    assert after.ttw_scale_complex == pytest.approx(own.ttw_scale_complex, abs=1e-9)
    np.testing.assert_allclose(after.profile.velocity_east_m_s, own.profile.velocity_east_m_s,
                               equal_nan=True)


# --- both nodes: the window after a dive starts from the post-dive a and w ------------

@pytest.mark.slow
def test_after_a_dive_the_window_has_the_post_dive_scale_and_surface_layer(ros, tmp_path):
    """The post-dive node and the estimator node in process, fed a simulated dive up to
    the fix that ends it: once the hand-over is applied the window's a and w are the
    post-dive solution's (its own were different)."""
    from glider_adcp_nav.io.bag import iter_bag_raw, write_dive_bag
    from glider_adcp_nav.nodes.postdive_node import PostDiveNode
    from glider_adcp_nav.simulation import load_scenario, simulate_dive
    from msg_adapters import time_ns_from_time_s

    from test_nodes import _estimator, _feed_in_lock_step, _params

    record = simulate_dive(load_scenario("downlooking_shallow"), seed=3).record
    bag = tmp_path / "dive"
    write_dive_bag(record, bag)
    end = time_ns_from_time_s(record.post_dive_fix.time_s)
    limit = 1 + next(k for k, (topic, _m, t, _d) in enumerate(iter_bag_raw(bag))
                     if topic == "/gps/fix" and t == end)
    # Default parameters: dive/* without a surface layer, the hand-over with navigate's.
    postdive = ros.add(PostDiveNode(context=ros.context, parameter_overrides=_params()))
    estimator = _estimator(ros, diagnostics_period_s=0.2)
    _feed_in_lock_step(ros, bag, postdive, estimator, limit=limit)
    assert ros.spin_until(lambda: estimator.handovers_received == 1
                          and estimator.inputs.held == 0, 120), \
        dict(estimator.inputs.rejections.counts)
    handover = postdive.last_handover
    assert handover.ttw_scale is not None and handover.surface_layer is not None
    window = estimator.estimator.estimate()
    assert window.ttw_scale_complex == pytest.approx(handover.ttw_scale, abs=1e-9)
    assert window.surface_layer_m_s == pytest.approx(handover.surface_layer, abs=1e-9)
    assert estimator.latest.ttw_scale_complex != pytest.approx(handover.ttw_scale, abs=1e-3)
    assert estimator.priors_without_handover == 0 and estimator.priors_late == 0
    assert not estimator.inputs.rejections.counts
