"""The bag reader's vectorised path (msg_adapters.bulk) gives, message for message, what
decoding one message at a time gives: the same samples to the bit and the same
rejection counts, on the golden bags, a simulated dive, a fuzzed bag (corrupt bytes,
hostile values, wrong frames, NaN, bad stamps, big-endian messages), and a truncated
bag. Also: the fast path is really taken (most messages never reach the per-message
deserialiser), and the scalar and vectorised quaternion conversions agree exactly.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from test_fuzz import _malformed
from test_statespace import small_scenario

from glider_adcp_nav import frames
from glider_adcp_nav.dive import STREAMS
from glider_adcp_nav.io.bag import BagRecorder, TruncatedBagWarning, read_dive_bag, write_dive_bag
from glider_adcp_nav.simulation import simulate_mission
from msg_adapters import bag as adapters
from msg_adapters import time_ns_from_time_s

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = sorted((ROOT / "bags").glob("*.mcap-bag"))
LATITUDE = 47.0


def assert_identical(got, want) -> None:
    """Every sample of every stream equal to the bit (NaN where NaN) and the metadata."""
    for stream in STREAMS:
        a, b = getattr(got, stream), getattr(want, stream)
        assert len(a) == len(b), stream
        for x, y in zip(a, b):
            for key, value in vars(y).items():
                other = getattr(x, key)
                if isinstance(value, np.ndarray):
                    assert np.array_equal(other, value, equal_nan=True), (stream, key)
                else:
                    assert other == value or (math.isnan(other) and math.isnan(value)), \
                        (stream, key, other, value)
    assert dict(got.metadata) == dict(want.metadata)


def both_ways(path):
    record, rejected = read_dive_bag(path)
    reference, reference_rejected = read_dive_bag(path, vectorised=False)
    assert_identical(record, reference)
    assert rejected == reference_rejected
    return record, rejected


@pytest.fixture(scope="module")
def dives():
    return simulate_mission(small_scenario(), 2, seed=5)


@pytest.mark.parametrize("path", GOLDEN, ids=[p.name for p in GOLDEN])
def test_golden_bags_read_the_same_both_ways(path):
    record, rejected = both_ways(path)
    assert len(record.ensembles) > 10 and not rejected


def test_simulated_dive_reads_the_same_and_takes_the_fast_path(dives, tmp_path, monkeypatch):
    path = tmp_path / "dive.mcap-bag"
    write_dive_bag(dives[0].record, path)
    calls = []
    deserialize = adapters.deserialize
    monkeypatch.setattr(adapters, "deserialize",
                        lambda data, msgtype: calls.append(msgtype) or deserialize(data, msgtype))
    record, _ = read_dive_bag(path)
    n_messages = sum(len(getattr(record, s)) for s in STREAMS)
    # one template per stream (plus the few GPS fixes, read one by one); the rest in bulk
    assert len(calls) < 20 < n_messages
    monkeypatch.setattr(adapters, "deserialize", deserialize)
    assert_identical(record, read_dive_bag(path, vectorised=False)[0])


def _hostile(rng, msg, stream):
    """A message changed in one field the adapter checks (or leaves alone)."""
    kind = rng.integers(7)
    if kind == 0:
        msg.header.frame_id = "odom" if rng.random() < 0.5 else msg.header.frame_id + "x"
    elif kind == 1:
        msg.header.stamp.sec, msg.header.stamp.nanosec = 0, 0
    elif kind == 2:
        msg.header.stamp.nanosec = 1_500_000_000
    elif stream == "attitudes":
        if kind == 3:
            msg.orientation.w = 2.0  # not a unit quaternion
        elif kind == 4:
            msg.orientation_covariance[0] = -1.0
        elif kind == 5:
            msg.orientation.x = math.nan
        else:
            msg.angular_velocity.x = math.nan  # not read: still accepted
    elif stream == "depths":
        msg.fluid_pressure = [math.nan, math.inf, 1e12, -1e6][kind % 4]
    elif stream == "ttw":
        lin = msg.twist.twist.linear
        if kind == 3:
            lin.x = math.inf
        elif kind == 4:
            lin.z = math.nan  # allowed
        elif kind == 5:
            lin.y = 50.0  # beyond a plausible speed
        else:
            msg.twist.covariance[3] = math.nan  # not read: still accepted
    elif stream == "ensembles":
        data = msg.data.view("<f4").copy()
        data[rng.integers(data.size)] = [math.nan, math.inf, 1e6, -100.0][kind % 4]
        msg.data = data.view(np.uint8)
    return msg


def _write_fuzzed(record, path, rng, big_endian_every=0, fuzz=True, flush_every=0):
    builders = {"ensembles": adapters.ensemble_to_msg, "attitudes": adapters.attitude_to_msg,
                "depths": lambda d: adapters.depth_to_msg(d, LATITUDE),
                "ttw": adapters.ttw_to_msg, "gps_fixes": adapters.gps_fix_to_msg}
    topics = {"ensembles": "/adcp/ensemble", "attitudes": "/attitude", "depths": "/pressure",
              "ttw": "/ttw_velocity", "gps_fixes": "/gps/fix"}
    with BagRecorder(path) as rec:
        for k, (time_s, stream, sample) in enumerate(record.iter_samples()):
            msg = builders[stream](sample)
            roll = rng.random() if fuzz else 0.5
            if roll < 0.15 and stream != "gps_fixes":
                msg = _hostile(rng, msg, stream)
            little = not (big_endian_every and k % big_endian_every == 0)
            data = bytes(adapters.TYPESTORE.serialize_cdr(msg, msg.__msgtype__,
                                                          little_endian=little))
            if 0.15 <= roll < 0.25 and stream != "gps_fixes":
                data = _malformed(rng, data)
            if roll > 0.995:  # a duplicate and a late (reordered) copy
                rec.write_raw(topics[stream], msg.__msgtype__, time_ns_from_time_s(time_s),
                              data)
            rec.write_raw(topics[stream], msg.__msgtype__, time_ns_from_time_s(time_s), data)
            if flush_every and k % flush_every == 0:
                rec.flush()  # MCAP chunks a cut can leave whole


def test_fuzzed_bag_reads_the_same_both_ways(dives, tmp_path):
    rng = np.random.default_rng(20261216)
    path = tmp_path / "fuzzed"
    _write_fuzzed(dives[1].record, path, rng, big_endian_every=37)
    record, rejected = both_ways(path)
    reasons = {key.split("/")[1] for key in rejected}
    # the fuzz reached every kind of rejection the fast path has to hand over
    assert {"undecodable", "invalid_value", "wrong_frame_id", "bad_stamp", "no_data",
            "duplicate"} <= reasons
    assert len(record.attitudes) > 0.6 * len(dives[1].record.attitudes)


def test_all_big_endian_bag_reads_the_same_both_ways(dives, tmp_path):
    path = tmp_path / "big_endian"
    _write_fuzzed(dives[0].record, path, np.random.default_rng(3), big_endian_every=1,
                  fuzz=False)
    record, _ = both_ways(path)
    assert len(record.ensembles) == len(dives[0].record.ensembles)


def test_truncated_bag_reads_the_same_both_ways(dives, tmp_path):
    path = tmp_path / "cut"
    _write_fuzzed(dives[0].record, path, np.random.default_rng(4), flush_every=300)
    mcap = next(path.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) * 2 // 3])
    (path / "metadata.yaml").unlink()
    with pytest.warns(TruncatedBagWarning, match="truncated: [0-9]+ recovered"):
        record, rejected = read_dive_bag(path)
    with pytest.warns(TruncatedBagWarning):
        reference, reference_rejected = read_dive_bag(path, vectorised=False)
    assert_identical(record, reference)
    assert rejected == reference_rejected and rejected["bag/truncated_recovered"] > 0
    shutil.rmtree(path)


def test_other_types_and_layouts_go_message_by_message(dives, tmp_path):
    """A PointCloud2 with extra fields and one with a different layout in the same
    stream: each structure gets its own template, the results stay identical."""
    path = tmp_path / "mixed"
    ensembles = dives[0].record.ensembles
    with BagRecorder(path) as rec:
        for k, e in enumerate(ensembles):
            msg = adapters.ensemble_to_msg(e)
            if k % 3 == 1:  # quality first: the same length, other field offsets
                names = [f.name for f in msg.fields]
                order = names[-1:] + names[:-1]
                points = msg.data.view("<f4").reshape(-1, len(names))
                points = points[:, [names.index(n) for n in order]]
                msg.data = np.ascontiguousarray(points).view(np.uint8).reshape(-1)
                for field, name in zip(msg.fields, order):
                    field.name = name
            rec.write_raw("/adcp/ensemble", msg.__msgtype__, time_ns_from_time_s(e.time_s),
                          adapters.serialize(msg))
        for d in dives[0].record.depths:
            rec.write_raw("/pressure", "sensor_msgs/msg/FluidPressure",
                          time_ns_from_time_s(d.time_s),
                          adapters.serialize(adapters.depth_to_msg(d, LATITUDE)))
    record, rejected = both_ways(path)
    assert len(record.ensembles) == len(ensembles) and not rejected
    for got, want in zip(record.ensembles, ensembles):  # float32 in the bag
        assert np.array_equal(got.cell_depth_m, want.cell_depth_m.astype(np.float32))


def test_scalar_and_vectorised_quaternion_conversions_agree_exactly():
    rng = np.random.default_rng(7)
    q = rng.normal(size=(2000, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    vectorised = np.array(frames.attitudes_from_quaternions(*q.T)).T
    scalar = np.array([frames.attitude_from_quaternion(*row) for row in q])
    assert np.array_equal(vectorised, scalar)
    bad = q.copy()
    bad[::2] *= 1.01  # norm 1.01
    assert frames.unit_quaternions(*bad.T).tolist() == [k % 2 == 1 for k in range(2000)]
