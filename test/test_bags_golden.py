"""The bundled bags (bags/) are exactly what bags/regenerate.py makes today.

Regenerates every golden bag into tmp_path and compares the decoded content with the
committed one: every message (topic, type, bag time, CDR bytes), the bag's custom
metadata, the decoded DiveRecord and every truth variable. A simulator change that
alters the bags fails here until `bags/regenerate.py` is rerun and the bags committed.
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from glider_adcp_nav.io.bag import iter_bag_raw, read_dive_bag
from glider_adcp_nav.io.truth import read_truth_netcdf
from glider_adcp_nav.simulation import TRUTH_ARRAYS, DiveTruth

BAGS = Path(__file__).resolve().parents[1] / "bags"


def _regenerate_module():
    spec = importlib.util.spec_from_file_location("bags_regenerate", BAGS / "regenerate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


REGEN = _regenerate_module()


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    out = tmp_path_factory.mktemp("bags")
    REGEN.regenerate(out)
    return out


def _stems():
    return REGEN.stems()


def test_every_golden_bag_is_committed_and_documented():
    readme = (BAGS / "README.md").read_text()
    for stem in _stems():
        assert (BAGS / f"{stem}.mcap-bag" / "metadata.yaml").is_file(), stem
        assert (BAGS / f"{stem}_truth.nc").is_file(), stem
        assert stem in readme


@pytest.mark.parametrize("stem", _stems())
def test_regenerated_messages_are_identical(regenerated, stem):
    committed = list(iter_bag_raw(BAGS / f"{stem}.mcap-bag"))
    fresh = list(iter_bag_raw(regenerated / f"{stem}.mcap-bag"))
    assert len(committed) == len(fresh) > 1000
    for a, b in zip(committed, fresh):
        assert a[:3] == b[:3]
        assert bytes(a[3]) == bytes(b[3]), f"{stem}: message on {a[0]} at {a[2]} ns differs"


@pytest.mark.parametrize("stem", _stems())
def test_regenerated_record_and_truth_are_identical(regenerated, stem):
    rec_a, rej_a = read_dive_bag(BAGS / f"{stem}.mcap-bag")
    rec_b, rej_b = read_dive_bag(regenerated / f"{stem}.mcap-bag")
    assert not rej_a and not rej_b  # a simulated bag has nothing to reject
    assert rec_a.metadata == rec_b.metadata
    assert rec_a.metadata["source"] == "simulation"
    np.testing.assert_array_equal(rec_a.cell_velocity_east_m_s, rec_b.cell_velocity_east_m_s)
    np.testing.assert_array_equal(rec_a.depth_m, rec_b.depth_m)
    truth_a = read_truth_netcdf(BAGS / f"{stem}_truth.nc")
    truth_b = read_truth_netcdf(regenerated / f"{stem}_truth.nc")
    for name in TRUTH_ARRAYS:
        np.testing.assert_array_equal(getattr(truth_a, name), getattr(truth_b, name), name)
    for name in DiveTruth.scalar_names():
        assert getattr(truth_a, name) == getattr(truth_b, name), name
    assert truth_a.current_field.to_dict() == truth_b.current_field.to_dict()


@pytest.mark.parametrize("stem", _stems())
def test_header_stamps_equal_bag_times_and_topics_follow_the_contract(stem):
    from msg_adapters import bag as adapters

    expected_types = {"/adcp/ensemble": "sensor_msgs/msg/PointCloud2",
                      "/attitude": "sensor_msgs/msg/Imu",
                      "/pressure": "sensor_msgs/msg/FluidPressure",
                      "/ttw_velocity": "geometry_msgs/msg/TwistWithCovarianceStamped",
                      "/gps/fix": "sensor_msgs/msg/NavSatFix"}
    seen = set()
    last = {}
    for topic, msgtype, time_ns, data in iter_bag_raw(BAGS / f"{stem}.mcap-bag"):
        assert expected_types[topic] == msgtype
        seen.add(topic)
        stamp = adapters.deserialize(bytes(data), msgtype).header.stamp
        assert stamp.sec * 1_000_000_000 + stamp.nanosec == time_ns, topic
        assert time_ns > last.get(topic, -1), topic  # strictly increasing per topic
        last[topic] = time_ns
    assert seen == set(expected_types)
