"""The bundled bags (bags/) are what bags/regenerate.py makes today.

Regenerates every golden bag into tmp_path and compares the decoded content with the
committed one: every message's topic, type and bag time, the bag's custom metadata,
every decoded sample of the DiveRecord and every truth variable. Values are compared
decoded, with a tolerance (`RTOL`, `ATOL`), never as serialized bytes, so a numpy or
BLAS upgrade that moves the last bits of a simulated value does not fail it; a
simulator change that alters the bags does, until `bags/regenerate.py` is rerun and
the bags committed.
"""

import dataclasses
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from glider_adcp_nav.io.bag import iter_bag_raw, read_dive_bag
from glider_adcp_nav.io.truth import read_truth_netcdf
from glider_adcp_nav.simulation import TRUTH_ARRAYS, DiveTruth

BAGS = Path(__file__).resolve().parents[1] / "bags"

#: Decoded values agree to 1e-6 relative or 1e-9 absolute (SI units: 1e-9 m/s, m, rad,
#: s): far below any sensor's resolution (ADCP ~1 mm/s, pressure ~1 cm), far above
#: the last-bit changes of a library upgrade.
RTOL, ATOL = 1e-6, 1e-9
#: Bag times (ns) come from float seconds: a last-bit change moves them by < 1 us.
TIME_TOL_NS = 1000
TIME_TOL_S = TIME_TOL_NS * 1e-9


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


def assert_samples_close(a, b, what):
    """Two sequences of core sample dataclasses agree field by field (RTOL/ATOL)."""
    assert len(a) == len(b), what
    if not a:
        return
    for name in (f.name for f in dataclasses.fields(a[0])):
        x = [getattr(s, name) for s in a]
        y = [getattr(s, name) for s in b]
        if isinstance(x[0], (str, bytes)) or x[0] is None:
            assert x == y, f"{what}.{name}"
            continue
        # epoch times (~1.7e9 s): absolute tolerance only
        rtol, atol = (0.0, TIME_TOL_S) if name.endswith("time_s") else (RTOL, ATOL)
        for k, (u, v) in enumerate(zip(x, y)):
            np.testing.assert_allclose(np.asarray(u, float), np.asarray(v, float),
                                       rtol=rtol, atol=atol, equal_nan=True,
                                       err_msg=f"{what}[{k}].{name}")


@pytest.mark.slow
@pytest.mark.parametrize("stem", _stems())
def test_regenerated_messages_have_the_same_topics_types_and_times(regenerated, stem):
    committed = list(iter_bag_raw(BAGS / f"{stem}.mcap-bag"))
    fresh = list(iter_bag_raw(regenerated / f"{stem}.mcap-bag"))
    assert len(committed) == len(fresh) > 1000
    for a, b in zip(committed, fresh):
        assert a[:2] == b[:2]
        assert abs(a[2] - b[2]) <= TIME_TOL_NS, f"{stem}: message on {a[0]} at {a[2]} ns"


@pytest.mark.slow
@pytest.mark.parametrize("stem", _stems())
def test_regenerated_record_and_truth_agree(regenerated, stem):
    rec_a, rej_a = read_dive_bag(BAGS / f"{stem}.mcap-bag")
    rec_b, rej_b = read_dive_bag(regenerated / f"{stem}.mcap-bag")
    assert not rej_a and not rej_b  # a simulated bag has nothing to reject
    assert rec_a.metadata == rec_b.metadata
    assert rec_a.metadata["source"] == "simulation"
    for stream in ("ensembles", "depths", "attitudes", "ttw", "gps_fixes"):
        assert_samples_close(getattr(rec_a, stream), getattr(rec_b, stream),
                             f"{stem}.{stream}")
    truth_a = read_truth_netcdf(BAGS / f"{stem}_truth.nc")
    truth_b = read_truth_netcdf(regenerated / f"{stem}_truth.nc")
    for name in TRUTH_ARRAYS:
        np.testing.assert_allclose(getattr(truth_a, name), getattr(truth_b, name),
                                   rtol=RTOL, atol=ATOL, equal_nan=True, err_msg=name)
    for name in DiveTruth.scalar_names():
        a, b = getattr(truth_a, name), getattr(truth_b, name)
        if isinstance(a, float):
            assert a == pytest.approx(b, rel=RTOL, abs=ATOL, nan_ok=True), name
        else:
            assert a == b, name
    # (values one by one: pytest.approx cannot compare the lists inside the dict, and a
    # newer numpy moves the fine-structure lists by an ulp)
    field_a, field_b = truth_a.current_field.to_dict(), truth_b.current_field.to_dict()
    assert field_a.keys() == field_b.keys()
    for name, a in field_a.items():
        if isinstance(a, bool):
            assert a == field_b[name], name
        else:
            np.testing.assert_allclose(a, field_b[name], rtol=RTOL, atol=ATOL, err_msg=name)


def test_the_tolerance_catches_a_changed_value():
    """A decoded change bigger than the tolerance fails the comparison."""
    from glider_adcp_nav.types import DepthSample

    t = 1.7e9
    a = [DepthSample(t, 10.0), DepthSample(t + 5, 20.0)]
    b = [DepthSample(t, 10.0), DepthSample(t + 5, 20.0 * (1 + 1e-9))]
    assert_samples_close(a, b, "depths")
    with pytest.raises(AssertionError, match=r"depths\[1\]\.depth_m"):
        assert_samples_close(a, [DepthSample(t, 10.0), DepthSample(t + 5, 20.001)], "depths")
    with pytest.raises(AssertionError, match=r"depths\[1\]\.time_s"):
        assert_samples_close(a, [DepthSample(t, 10.0), DepthSample(t + 5.001, 20.0)], "depths")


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
