"""Fuzz suite (issue #14, bounded: a fixed seed and a fixed number of messages, no timing):
>= 10^4 generated messages, malformed (corrupted CDR bytes, hostile field values) and
hostile-but-valid (close, duplicate, reordered, future and far-future stamps, 0 N 0 E
fixes, depth spikes, fixes at depth, extreme but legal speeds), through the bag adapters
into the sliding window. Asserts: no exception escapes, no estimate holds a NaN where it
claims a value, and every message is accounted for (accepted + counted rejections)."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest
from test_sliding_window import ADD
from test_statespace import small_scenario

from glider_adcp_nav.errors import EstimationError
from glider_adcp_nav.estimators.sliding_window import SlidingWindowConfig, SlidingWindowEstimator
from glider_adcp_nav.input_checks import future_stamp
from glider_adcp_nav.simulation import simulate_mission
from msg_adapters import MessageAdapterError
from msg_adapters import bag as adapters

N_MESSAGES = 12_000
LATITUDE = 47.0

TO_MSG = {"ensembles": adapters.ensemble_to_msg, "attitudes": adapters.attitude_to_msg,
          "depths": lambda d: adapters.depth_to_msg(d, LATITUDE),
          "ttw": adapters.ttw_to_msg, "gps_fixes": adapters.gps_fix_to_msg}
FROM_MSG = {"ensembles": adapters.ensemble_from_msg, "attitudes": adapters.attitude_from_msg,
            "depths": lambda m: adapters.depth_from_msg(m, LATITUDE),
            "ttw": adapters.ttw_from_msg, "gps_fixes": adapters.gps_fix_from_msg}
MSGTYPE = {"ensembles": "sensor_msgs/msg/PointCloud2", "attitudes": "sensor_msgs/msg/Imu",
           "depths": "sensor_msgs/msg/FluidPressure",
           "ttw": "geometry_msgs/msg/TwistWithCovarianceStamped",
           "gps_fixes": "sensor_msgs/msg/NavSatFix"}


def _hostile_valid(rng, stream, sample, newest_t):
    """A legal sample that is unlucky or hostile (module docstring)."""
    kind = rng.integers(8)
    t = sample.time_s
    if kind == 0:
        return replace(sample, time_s=t + float(rng.uniform(1e-7, 1e-4)))     # close
    if kind == 1:
        return sample                                                          # duplicate
    if kind == 2:
        return replace(sample, time_s=newest_t - float(rng.uniform(0, 600)))   # reordered
    if kind == 3:
        return replace(sample, time_s=t + float(rng.choice([86400.0, 2.1e9 - t])))  # future
    if stream == "gps_fixes":
        lat, lon = [(0.0, 0.0), (sample.latitude_deg + 0.05, sample.longitude_deg),
                    (-sample.latitude_deg, sample.longitude_deg)][rng.integers(3)]
        return replace(sample, latitude_deg=lat, longitude_deg=lon)
    if stream == "depths":
        return replace(sample, depth_m=float(rng.choice([1000.0, 10999.0, 0.0])))
    if stream == "ttw":
        ang = rng.uniform(0, 2 * math.pi)
        v = float(rng.uniform(0.0, 3.0))
        return replace(sample, velocity_east_m_s=v * math.cos(ang),
                       velocity_north_m_s=v * math.sin(ang))
    return sample


def _malformed(rng, data: bytes) -> bytes:
    """Corrupted CDR: truncated, bytes flipped, or garbage appended/spliced."""
    b = bytearray(data)
    kind = rng.integers(4)
    if kind == 0 and len(b) > 4:
        return bytes(b[: rng.integers(4, len(b))])
    if kind == 1:
        for i in rng.integers(4, max(len(b), 5), size=rng.integers(1, 8)):
            if i < len(b):
                b[i] = int(rng.integers(256))
        return bytes(b)
    if kind == 2:
        # A numeric field set to NaN/inf: overwrite 8 aligned bytes with an IEEE special.
        special = np.array([np.nan, np.inf, -np.inf, 1e308], "<f8")[rng.integers(4)]
        if len(b) >= 16:
            i = 8 * int(rng.integers(1, len(b) // 8))
            b[i:i + 8] = special.tobytes()
        return bytes(b)
    return bytes(b) + bytes(rng.integers(0, 256, rng.integers(1, 64), dtype=np.uint8))


@pytest.fixture(scope="module")
def pool():
    dives = simulate_mission(small_scenario(), 2, seed=11)
    return [x for d in dives for x in d.record.iter_samples()]


def test_fuzzed_messages_never_crash_never_nan_and_are_all_counted(pool):
    rng = np.random.default_rng(20261216)
    est = SlidingWindowEstimator(SlidingWindowConfig(max_depth_m=150.0, max_gap_s=3600.0))
    accounted = Counter()
    estimates = failed_estimates = 0
    newest_t = pool[0][0]
    i = 0
    for n in range(N_MESSAGES):
        _t, stream, sample = pool[i % len(pool)]
        shift = (i // len(pool)) * 8000.0   # replays of the pool continue in time
        i += 1
        if shift:
            sample = replace(sample, time_s=sample.time_s + shift)
        roll = rng.random()
        if roll < 0.25:
            sample = _hostile_valid(rng, stream, sample, newest_t)
        data = adapters.serialize(TO_MSG[stream](sample))
        if 0.25 <= roll < 0.45:
            data = _malformed(rng, data)
        try:
            msg = adapters.deserialize(data, MSGTYPE[stream])
        except Exception:  # rosbags raises assorted errors on malformed CDR (as io.bag)
            accounted["undecodable"] += 1
            continue
        try:
            core = FROM_MSG[stream](msg)
        except MessageAdapterError as exc:
            accounted[f"adapter:{exc.reason}"] += 1
            continue
        # The nodes' clock check (inputs.OrderedInputs) in front of the window: "now" is
        # the unperturbed measurement time, as in a live graph.
        if future_stamp(core.time_s, _t + shift, 600.0) is not None:
            accounted["node:future"] += 1
            continue
        outcome = getattr(est, ADD[stream])(core)
        if not outcome:
            accounted[f"window:{outcome.reason.value}"] += 1
            continue
        accounted["accepted"] += 1
        newest_t = max(newest_t, core.time_s)
        if stream in ("ensembles", "gps_fixes"):
            try:
                e = est.estimate()
            except EstimationError:
                failed_estimates += 1
                continue
            estimates += 1
            s = e.state
            assert np.isfinite([s.east_m, s.north_m, s.velocity_east_m_s,
                                s.velocity_north_m_s, s.depth_m]).all(), n
            assert np.isfinite(s.covariance).all(), n
            known = np.isfinite(e.profile.velocity_east_m_s)
            assert np.isfinite(e.profile.velocity_north_m_s[known]).all()
            assert np.isfinite(e.profile.std_east_m_s[known]).all()
            assert math.isfinite(e.ttw_scale)
    assert sum(accounted.values()) == N_MESSAGES
    window = {k.split(":", 1)[1]: v for k, v in accounted.items() if k.startswith("window:")}
    assert Counter(window) == +est.rejections  # the window's own count agrees
    assert failed_estimates == est.rollbacks["estimate"]
    # The fuzzing reached every layer (a suite that rejects everything would prove nothing).
    assert accounted["accepted"] > 0.3 * N_MESSAGES and estimates > 500
    assert accounted["undecodable"] + sum(v for k, v in accounted.items()
                                          if k.startswith("adapter:")) > 1000
    assert len(window) >= 4  # several distinct window rules fired
