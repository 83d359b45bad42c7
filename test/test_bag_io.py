"""glider_adcp_nav.io.bag: MCAP dive bags written and read with rosbags (no rclpy).

The synthetic record is built here (a 200 m V dive, 30 s ensembles of 6 cells) so the
test does not depend on the simulator. Round-trip tolerances: float32 ADCP fields
compare exactly to their float32 rounding; depth goes through pressure and back
(UNESCO 1983 Newton inverse, < 1e-9 m); attitude through a quaternion (< 1e-12 rad).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from glider_adcp_nav import seawater
from glider_adcp_nav.dive import DiveRecord
from glider_adcp_nav.errors import DataFileError
from glider_adcp_nav.io.bag import (
    FALLBACK_LATITUDE_DEG,
    BagRecorder,
    iter_bag_raw,
    read_dive_bag,
    write_dive_bag,
)
from glider_adcp_nav.types import AdcpEnsemble, Attitude, DepthSample, GpsFix, TtwSample
from msg_adapters import bag as adapters
from msg_adapters import time_ns_from_time_s

T0 = 1.75e9 + 0.123456789


def synthetic_record(seed=3, with_gps=True, n_depth=81) -> DiveRecord:
    rng = np.random.default_rng(seed)
    t = T0 + 15.0 * np.arange(n_depth)
    depth = 200.0 * (1 - np.abs(np.linspace(-1, 1, n_depth)))
    depths = tuple(DepthSample(ti, zi) for ti, zi in zip(t, depth))
    ens = []
    for ti in t[1::2]:
        zg = float(np.interp(ti, t, depth))
        n = 6
        vel = rng.normal(0, 0.1, (3, n))
        vel[0, rng.integers(n)] = np.nan  # one missing cell per ensemble
        ens.append(AdcpEnsemble(ti + 0.5, zg + 2.0 * np.arange(1, n + 1), 2.0 * np.arange(1, n + 1),
                                vel[0], vel[1], vel[2], rng.uniform(0, 1, n)))
    att = tuple(Attitude(ti + 0.25, rng.uniform(-3, 3), rng.uniform(-0.5, 0.5),
                         rng.uniform(-0.2, 0.2)) for ti in t)
    ttw = tuple(TtwSample(ti + 0.75, *rng.normal(0, 0.2, 2)) for ti in t[::3])
    fixes = (GpsFix(T0 - 60.0, 47.6, -122.4, 4.0), GpsFix(t[-1] + 60.0, 47.61, -122.38, 6.0)) \
        if with_gps else ()
    return DiveRecord(ensembles=tuple(ens), depths=depths, attitudes=att, ttw=ttw,
                      gps_fixes=fixes, metadata={"glider": "sg171", "dive": "7"})


def assert_same_record(got: DiveRecord, want: DiveRecord):
    assert len(got.ensembles) == len(want.ensembles)
    for g, w in zip(got.ensembles, want.ensembles):
        assert g.time_s == w.time_s
        for attr in ("cell_depth_m", "cell_range_m", "velocity_east_m_s", "velocity_north_m_s",
                     "velocity_up_m_s", "quality"):
            np.testing.assert_array_equal(getattr(g, attr),
                                          getattr(w, attr).astype(np.float32).astype(float))
    assert [d.time_s for d in got.depths] == [d.time_s for d in want.depths]
    np.testing.assert_allclose(got.depth_m, want.depth_m, rtol=0, atol=1e-9)
    assert len(got.attitudes) == len(want.attitudes)
    for g, w in zip(got.attitudes, want.attitudes):
        assert g.time_s == w.time_s
        for attr in ("yaw_rad", "pitch_rad", "roll_rad"):
            assert abs(math.remainder(getattr(g, attr) - getattr(w, attr), 2 * math.pi)) < 1e-12
    np.testing.assert_equal([tuple(vars(s).values()) for s in got.ttw],
                            [tuple(vars(s).values()) for s in want.ttw])
    assert got.gps_fixes == want.gps_fixes
    assert got.metadata == want.metadata


@pytest.fixture(scope="module")
def record() -> DiveRecord:
    return synthetic_record()


@pytest.fixture(scope="module")
def written(record, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("bags") / "dive7"
    write_dive_bag(record, path, namespace="sg171")
    return path


def test_round_trip(record, written):
    got, rejected = read_dive_bag(written, namespace="/sg171")
    assert rejected == {}
    assert_same_record(got, record)


def test_bag_layout_is_mcap_with_header_stamps_as_bag_time(record, written):
    meta = yaml.safe_load((written / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap" and meta["version"] == 9
    topics = {t["topic_metadata"]["name"]: t["message_count"]
              for t in meta["topics_with_message_count"]}
    assert topics == {"/sg171/adcp/ensemble": len(record.ensembles),
                      "/sg171/attitude": len(record.attitudes),
                      "/sg171/pressure": len(record.depths),
                      "/sg171/ttw_velocity": len(record.ttw),
                      "/sg171/gps/fix": len(record.gps_fixes)}
    assert meta["custom_data"]["glider"] == "sg171"
    raw = list(iter_bag_raw(written))
    assert len(raw) == sum(topics.values())
    times = [r[2] for r in raw]
    assert times == sorted(times)
    expected = sorted(time_ns_from_time_s(t) for t, _, _ in record.iter_samples())
    assert times == expected
    for _topic, msgtype, time_ns, data in raw:
        msg = adapters.deserialize(data, msgtype)
        assert adapters.time_ns_from_stamp(msg.header.stamp) == time_ns


def test_bare_mcap_file_reads_and_other_tools_read_our_bags(record, written):
    """The .mcap file alone reads too (no metadata.yaml: metadata is lost), and the
    independent mcap + mcap-ros2-support decoder reads every message with its stamp."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (mcap,) = written.glob("*.mcap")
    got, rejected = read_dive_bag(mcap, namespace="sg171")
    assert rejected == {} and got.metadata == {}
    assert [e.time_s for e in got.ensembles] == [e.time_s for e in record.ensembles]
    with mcap.open("rb") as f:
        decoded = [(ch.topic, msg.log_time, m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)
                   for _s, ch, msg, m in make_reader(
                       f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    assert len(decoded) == len(list(iter_bag_raw(written)))
    assert all(log_time == stamp for _t, log_time, stamp in decoded)


def test_reads_sqlite3_bags_too(record, written, tmp_path):
    """`ros2 bag record`'s default storage on older set-ups is sqlite3: same reader."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    path = tmp_path / "sqlite"
    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conns = {}
        for topic, msgtype, time_ns, data in iter_bag_raw(written):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype,
                                                     typestore=adapters.TYPESTORE)
            writer.write(conns[topic], time_ns, data)
    got, rejected = read_dive_bag(path, namespace="sg171")
    assert rejected == {}
    assert_same_record(got, DiveRecord(**{k: getattr(record, k) for k in (
        "ensembles", "depths", "attitudes", "ttw", "gps_fixes")}))  # no custom metadata


def test_a_vehicle_s_recording_is_read_under_its_namespace(record, written, tmp_path):
    """No namespace given: the one the inputs are under (process and navigate read a
    `namespace:=sg171` recording); the inputs of two gliders in one bag are refused."""
    got, rejected = read_dive_bag(written)
    assert rejected == {}
    assert_same_record(got, record)
    from glider_adcp_nav.io.bag import BagRecorder

    two = tmp_path / "two"
    with BagRecorder(two) as rec:
        for topic, msgtype, time_ns, data in iter_bag_raw(written):
            rec.write_raw(topic, msgtype, time_ns, data)
            rec.write_raw(topic.replace("/sg171/", "/sg265/"), msgtype, time_ns, data)
    with pytest.raises(DataFileError, match=r"several namespaces \(/sg171, /sg265\)"):
        read_dive_bag(two)
    assert_same_record(read_dive_bag(two, namespace="sg265")[0], DiveRecord(**{
        k: getattr(record, k) for k in ("ensembles", "depths", "attitudes", "ttw",
                                        "gps_fixes")}))  # (raw copies: no metadata)


def test_wrong_namespace_finds_no_dive(written):
    with pytest.raises(DataFileError, match=r"dive7: bag does not hold a dive: .*depth"):
        read_dive_bag(written, namespace="sg999")


def test_without_gps_uses_the_fallback_latitude_both_ways(tmp_path):
    rec = synthetic_record(with_gps=False)
    write_dive_bag(rec, tmp_path / "b")
    got, rejected = read_dive_bag(tmp_path / "b")
    assert rejected == {}
    assert_same_record(got, rec)
    first_pressure = next(r for r in iter_bag_raw(tmp_path / "b") if r[0] == "/pressure")
    msg = adapters.deserialize(first_pressure[3], first_pressure[1])
    # Absolute pressure: sea pressure plus one standard atmosphere (docs/topics.md).
    want = seawater.pressure_from_depth(rec.depths[0].depth_m, FALLBACK_LATITUDE_DEG) * 1e4
    assert msg.fluid_pressure == float(want) + 101325.0


def test_pressure_uses_latitude_of_first_fix(tmp_path):
    """A recorded bag: pressure converted at the earliest fix's latitude, whatever the
    order the fixes were written in."""
    path = tmp_path / "rec"
    pressure_pa = 1.5e6  # 150 dbar (sea pressure)
    with BagRecorder(path) as rec:
        for i, lat in ((2, 10.0), (1, 80.0)):  # written out of time order
            msg = adapters.gps_fix_to_msg(GpsFix(T0 + i, lat, 0.0))
            rec.write_raw("/gps/fix", msg.__msgtype__, 1, adapters.serialize(msg))
        for i in range(3):
            msg = adapters.depth_to_msg(DepthSample(T0 + 10 + i, 0.0), 0.0)
            # A bag recorded from a driver: absolute pressure, one standard atmosphere
            msg.fluid_pressure = pressure_pa * (i + 1) + 101325.0
            rec.write_raw("/pressure", msg.__msgtype__, 1, adapters.serialize(msg))
    got, rejected = read_dive_bag(path)
    assert rejected == {"gps_fixes/reordered": 1}
    want = seawater.depth_from_pressure(pressure_pa / 1e4 * np.arange(1, 4), 80.0)
    np.testing.assert_array_equal(got.depth_m, want)
    # The surface pressure can be given: here as if the bag carried sea pressure
    got0, _ = read_dive_bag(path, pressure_offset_pa=0.0)
    assert np.all(got0.depth_m - got.depth_m > 10.0)


def test_bags_of_this_package_without_the_offset_key_carry_sea_pressure():
    from glider_adcp_nav.io.bag import bag_pressure_offset_pa
    assert bag_pressure_offset_pa({"glider_adcp_nav.pressure_offset_pa": "101325.0"}) == 101325.0
    assert bag_pressure_offset_pa({"glider_adcp_nav.pressure_latitude_deg": "45.0"}) == 0.0
    assert bag_pressure_offset_pa({}) == 101325.0


def test_rejected_messages_are_counted_never_raised(tmp_path, record):
    """Out-of-order, duplicate, invalid, undecodable and wrongly typed messages."""
    path = tmp_path / "messy"
    ser = adapters.serialize
    with BagRecorder(path) as rec:
        for d in record.depths[:10]:
            rec.write_raw("/pressure", "sensor_msgs/msg/FluidPressure",
                          time_ns_from_time_s(d.time_s), ser(adapters.depth_to_msg(d, 47.6)))
        # a duplicate depth and an out-of-order ensemble pair
        d = record.depths[3]
        rec.write_raw("/pressure", "sensor_msgs/msg/FluidPressure",
                      time_ns_from_time_s(d.time_s), ser(adapters.depth_to_msg(d, 47.6)))
        # (bag times are receive times here, later than the stamps and in write order)
        e1, e2 = record.ensembles[1], record.ensembles[0]
        for i, e in enumerate((e1, e2)):
            rec.write_raw("/adcp/ensemble", "sensor_msgs/msg/PointCloud2",
                          time_ns_from_time_s(e1.time_s + 1 + i),
                          ser(adapters.ensemble_to_msg(e)))
        # invalid: NaN TTW, wrong frame ensemble, zero stamp attitude, GPS with no fix
        bad_ttw = adapters.ttw_to_msg(TtwSample(T0, 0.1, 0.1))
        bad_ttw.twist.twist.linear.x = math.nan
        rec.write_raw("/ttw_velocity", bad_ttw.__msgtype__, 5, ser(bad_ttw))
        bad_ens = adapters.ensemble_to_msg(record.ensembles[2], frame_id="odom")
        rec.write_raw("/adcp/ensemble", bad_ens.__msgtype__, 5, ser(bad_ens))
        bad_att = adapters.attitude_to_msg(record.attitudes[0])
        bad_att.header.stamp.sec = 0
        bad_att.header.stamp.nanosec = 0
        rec.write_raw("/attitude", bad_att.__msgtype__, 5, ser(bad_att))
        no_fix = adapters.gps_fix_to_msg(record.gps_fixes[0])
        no_fix.status.status = -1
        rec.write_raw("/gps/fix", no_fix.__msgtype__, 5, ser(no_fix))
        # undecodable bytes and a wrongly typed message on an input topic
        rec.write_raw("/ttw_velocity", "geometry_msgs/msg/TwistWithCovarianceStamped", 6,
                      b"\x00\x01\x00\x00garbage")
        imu = adapters.attitude_to_msg(record.attitudes[0])
        rec.write_raw("/pressure", imu.__msgtype__, 7, ser(imu))
        # an output topic: ignored, not counted
        table = adapters.profile_to_table(_profile())
        rec.write_raw("/current_profile/table", table.__msgtype__, 8, ser(table))
    got, rejected = read_dive_bag(path)
    assert rejected == {"depths/duplicate": 1, "ensembles/reordered": 1,
                        "ttw/invalid_value": 1, "ttw/undecodable": 1,
                        "ensembles/wrong_frame_id": 1, "attitudes/bad_stamp": 1,
                        "gps_fixes/no_data": 1, "depths/wrong_msgtype": 1}
    assert [e.time_s for e in got.ensembles] == [e2.time_s, e1.time_s]
    assert len(got.depths) == 10


def _profile():
    from glider_adcp_nav.types import CurrentProfile
    return CurrentProfile(T0, [5.0, 10.0], [0.1, 0.2], [0.0, 0.1], [0.01, 0.01],
                          [0.01, 0.01], [3, 4], "window")


def test_recorder_raw_round_trip_and_qos(tmp_path):
    path = tmp_path / "raw"
    msgs = [("/sg171/dive/path", adapters.track_to_path(_track(), 47.0, -122.0)),
            ("/sg171/current_profile", adapters.profile_to_cloud(_profile())),
            ("/diagnostics", adapters.diagnostics_to_msg("n", 0, "ok", {"a": 1}, T0))]
    written = []
    with BagRecorder(path) as rec:
        for i, (topic, msg) in enumerate(msgs):
            item = (topic, msg.__msgtype__, 10 + i, adapters.serialize(msg))
            rec.write_raw(*item)
            written.append(item)
        assert rec.message_count == 3
    assert list(iter_bag_raw(path)) == written
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
           for t in meta["topics_with_message_count"]}
    assert qos["/sg171/dive/path"][0]["durability"] == "transient_local"  # latched replays latched
    assert qos["/sg171/current_profile"][0]["durability"] == "volatile"
    with pytest.raises(DataFileError, match="recorder is closed"):
        rec.write_raw(*written[0])


def _track():
    from glider_adcp_nav.estimators.result import Track
    n = 4
    return Track(*([T0 + np.arange(n)] + [np.linspace(0, 10, n)] * 9))


def test_recorder_errors(tmp_path):
    with BagRecorder(tmp_path / "r") as rec:
        with pytest.raises(DataFileError, match="unknown message type 'my_msgs/msg/Nope'"):
            rec.write_raw("/x", "my_msgs/msg/Nope", 1, b"")
        for bad in (0, -5, 1.5):
            with pytest.raises(DataFileError, match="must be a positive int"):
                rec.write_raw("/x", "std_msgs/msg/Float64MultiArray", bad, b"")
    with pytest.raises(DataFileError, match=r"r: bag path already exists"):
        BagRecorder(tmp_path / "r")
    with pytest.raises(DataFileError, match=r"r: bag path already exists"):
        write_dive_bag(synthetic_record(n_depth=5), tmp_path / "r")


def test_failed_write_leaves_no_partial_bag(tmp_path):
    late = DepthSample(2**31 + 100.0, 5.0)  # after 2038: no int32 ROS stamp
    rec = DiveRecord(ensembles=(), depths=(DepthSample(T0, 1.0), late))
    with pytest.raises(Exception, match="does not fit a ROS stamp"):
        write_dive_bag(rec, tmp_path / "late")
    assert not (tmp_path / "late").exists()


def test_missing_truncated_and_corrupt_bags(written, tmp_path):
    import shutil
    with pytest.raises(DataFileError, match=r"nothing_here: no such bag"):
        read_dive_bag(tmp_path / "nothing_here")
    broken = tmp_path / "broken"
    shutil.copytree(written, broken)
    mcap = next(broken.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])  # truncated: a recorder killed mid-write
    for reader in (read_dive_bag, lambda p: list(iter_bag_raw(p))):
        with pytest.raises(DataFileError, match=r"broken: cannot open bag"):
            reader(broken)
    mcap.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 4)  # corrupt body
    with pytest.raises(DataFileError, match=r"broken"):
        read_dive_bag(broken)
    (broken / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9")
    with pytest.raises(DataFileError, match=r"broken: cannot open bag"):
        read_dive_bag(broken)
    (broken / "metadata.yaml").unlink()
    with pytest.raises(DataFileError, match=r"broken: cannot open bag"):
        read_dive_bag(broken)
