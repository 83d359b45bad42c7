"""Our Odometry / NavSatFix as robot_localization would fuse them.

A reimplementation of robot_localization's covariance handling (src/ekf.cpp and
src/ukf.cpp `correct()`: a negative variance is replaced by its absolute value, a
variance below 1e-9 is raised to 1e-9; navsat_transform uses no fix whose status is
STATUS_NO_FIX). Under those rules a -1 ("not measured" in the Imu convention) would be
fused as +-1 m or +-1 rad and a 0 ("not stated") as exact, so every quantity our
estimator does not measure must carry a variance that the rules leave huge.
"""

from __future__ import annotations

import numpy as np
import pytest

from glider_adcp_nav.types import Attitude, GliderState
from msg_adapters import bag as adapters
from msg_adapters.navigation import UNKNOWN_VARIANCE

T0 = 1.75e9
#: A variance at or above this (one-sigma 1000 m, rad or m/s) gives a measurement no
#: weight against any state a glider filter holds: "not treated as measured".
NO_WEIGHT_VARIANCE = 1e6
POSE = ("x", "y", "z", "roll", "pitch", "yaw")
TWIST = ("vx", "vy", "vz", "vroll", "vpitch", "vyaw")


def robot_localization_variances(covariance) -> np.ndarray:
    """The diagonal robot_localization's filters use for a 6x6 message covariance."""
    diag = np.abs(np.diag(np.asarray(covariance, float).reshape(6, 6)))
    return np.maximum(diag, 1e-9)


def fused(odometry) -> dict[str, float]:
    """Variable -> variance as robot_localization fuses it."""
    pose = robot_localization_variances(odometry.pose.covariance)
    twist = robot_localization_variances(odometry.twist.covariance)
    return dict(zip(POSE + TWIST, np.concatenate([pose, twist])))


def states():
    cov = np.diag([25.0, 16.0, 1e-3, 2e-3])
    att = Attitude(T0, 0.3, -0.35, 0.02)
    return {
        "unanchored, no attitude": (GliderState(T0, 5, 7, 40, 0.2, 0.1, cov,
                                                position_anchored=False),
                                    {"z", "vx", "vy", "vz"}),
        "anchored, attitude": (GliderState(T0, 5, 7, 40, 0.2, 0.1, cov, attitude=att,
                                           position_anchored=True),
                               {"x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz"}),
    }


@pytest.mark.parametrize("case", list(states()))
def test_nothing_unmeasured_is_fused_as_measured(case):
    state, measured = states()[case]
    odom = adapters.state_to_odometry(state, depth_variance_m2=0.04,
                                      attitude_covariance=np.eye(3) * 1e-3,
                                      velocity_up_m_s=-0.1, velocity_up_variance=1e-4)
    variances = fused(odom)
    for name, var in variances.items():
        if name in measured:
            assert var < NO_WEIGHT_VARIANCE, (case, name, var)
        else:
            assert var >= NO_WEIGHT_VARIANCE, (case, name, var)
    # and the rules change nothing we send: no -1, no 0 on a diagonal
    for cov in (odom.pose.covariance, odom.twist.covariance):
        diag = np.diag(np.asarray(cov).reshape(6, 6))
        np.testing.assert_array_equal(robot_localization_variances(cov), diag)


def test_measured_quantities_keep_the_estimator_and_input_variances():
    state, _ = states()["anchored, attitude"]
    odom = adapters.state_to_odometry(state, depth_variance_m2=0.04,
                                      attitude_covariance=np.diag([1e-4, 2e-4, 3e-3]),
                                      velocity_up_variance=1e-4)
    v = fused(odom)
    assert (v["x"], v["y"], v["z"]) == (25.0, 16.0, 0.04)
    assert (v["roll"], v["pitch"], v["yaw"]) == (1e-4, 2e-4, 3e-3)


def test_unknown_up_velocity_is_not_fused():
    state, _ = states()["unanchored, no attitude"]
    v = fused(adapters.state_to_odometry(state))  # no depth rate supplied
    assert v["vz"] >= NO_WEIGHT_VARIANCE


def test_navsatfix_without_fix_is_not_usable_and_says_so():
    state, _ = states()["unanchored, no attitude"]
    state = GliderState(**{**state.__dict__, "datum_latitude_deg": 47.0,
                           "datum_longitude_deg": -122.0})
    fix = adapters.state_to_navsatfix(state)
    assert fix.status.status == -1  # STATUS_NO_FIX: navsat_transform skips it
    cov = np.asarray(fix.position_covariance).reshape(3, 3)
    assert cov[0, 0] >= NO_WEIGHT_VARIANCE and cov[1, 1] >= NO_WEIGHT_VARIANCE
    assert cov[0, 0] == UNKNOWN_VARIANCE
    assert np.all(np.diag(cov) > 0)
