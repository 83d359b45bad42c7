"""Crash safety (issue #14): kill -9 of a recording leaves a bag the reader recovers
(every message up to the last flush, "truncated: N recovered"), which `process` accepts.
Before #14 a killed recorder left a 0-byte MCAP, or one without footer or metadata.yaml
that nothing would read."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings

import pytest
from test_bag_io import synthetic_record

from glider_adcp_nav.errors import DataFileError
from glider_adcp_nav.io.bag import (
    BagRecorder,
    TruncatedBagWarning,
    iter_bag_raw,
    read_dive_bag,
    recover_mcap,
    write_dive_bag,
)
from glider_adcp_nav.io.load import load_dives

# The child writes the record's messages raw, slowly, as the recorder node does, and
# prints the message count after every flush: what must survive the kill.
_CHILD = textwrap.dedent("""
    import sys, time
    from glider_adcp_nav.io.bag import BagRecorder, iter_bag_raw
    messages = list(iter_bag_raw(sys.argv[1]))
    rec = BagRecorder(sys.argv[2], flush_period_s=0.3)
    flushed = rec.flush
    def flush():
        flushed()
        print(rec.message_count, flush=True)
    rec.flush = flush
    while True:
        for topic, msgtype, t, data in messages:
            rec.write_raw(topic, msgtype, t, data)
            time.sleep(0.002)
        messages = [(a, b, t + 10**13, d) for a, b, t, d in messages]
""")


@pytest.fixture()
def source_bag(tmp_path):
    path = tmp_path / "source.mcap-bag"
    write_dive_bag(synthetic_record(), path)
    return path


def test_kill_9_mid_recording_recovers_every_flushed_message(source_bag, tmp_path):
    out = tmp_path / "killed.mcap-bag"
    child = subprocess.Popen([sys.executable, "-c", _CHILD, str(source_bag), str(out)],
                             stdout=subprocess.PIPE, text=True)
    flushed = []
    try:
        while len(flushed) < 4:  # a few flush periods into the recording
            line = child.stdout.readline()
            assert line, "the recording child ended early"
            flushed.append(int(line))
        time.sleep(0.1)  # mid-chunk
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.wait()
    assert (out / "metadata.yaml").is_file()  # written early, kept current
    with pytest.warns(TruncatedBagWarning, match=r"truncated: \d+ recovered"):
        raw = list(iter_bag_raw(out))
    assert len(raw) >= flushed[-1] > 0
    messages, complete = recover_mcap(out)
    assert not complete and len(messages) == len(raw)
    with pytest.warns(TruncatedBagWarning):
        record, rejected = read_dive_bag(out)
    assert rejected["bag/truncated_recovered"] == len(raw)
    assert len(record.depths) > 0


def test_truncated_bag_without_metadata_is_accepted_by_load_and_process(source_bag, tmp_path,
                                                                        capsys):
    out = tmp_path / "cut.mcap-bag"
    rec = BagRecorder(out, flush_period_s=1e9)
    raw = list(iter_bag_raw(source_bag))
    for i, (topic, msgtype, t, data) in enumerate(raw):
        rec.write_raw(topic, msgtype, t, data)
        if i == len(raw) // 2:
            rec.flush()
    # The process dies here: no close, and metadata.yaml lost too (the old recorder).
    rec._writer.storage.bio.flush()
    (out / "metadata.yaml").unlink()
    mcap = next(out.glob("*.mcap"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        records = load_dives(out)
    assert any(issubclass(w.category, TruncatedBagWarning) for w in caught)
    assert len(records) == 1 and records[0].depths
    from glider_adcp_nav.cli import main
    with pytest.warns(TruncatedBagWarning, match="truncated"):  # the CLI shows it on stderr
        code = main(["process", str(out), "--output", str(tmp_path / "dive.nc")])
    assert code == 0, capsys.readouterr()
    assert (tmp_path / "dive.nc").is_file()
    assert mcap.stat().st_size > 0
    # replay takes its topics from the messages recovered (it refused the bag:
    # "cannot open bag: File end magic is invalid")
    from glider_adcp_nav.io.bag import bag_topic_types

    with pytest.warns(TruncatedBagWarning):
        topics = bag_topic_types(out)
    assert topics == {t: m for t, m, _ns, _d in raw}


def test_a_zero_byte_recording_is_a_clear_error(tmp_path):
    out = tmp_path / "empty.mcap-bag"
    out.mkdir()
    (out / "empty.mcap-bag.mcap").write_bytes(b"")
    with pytest.raises(DataFileError):
        read_dive_bag(out)


def test_kill_9_of_the_recorder_node_mid_stream(tmp_path):
    """The recorder node itself, as a process, killed with SIGKILL while messages flow:
    the bag holds every message published more than a flush period before the kill."""
    import rclpy
    from sensor_msgs.msg import NavSatFix

    from glider_adcp_nav.nodes.graph import _ros_args
    from msg_adapters.ros import qos_profile
    INPUT_QOS = qos_profile("input")
    from rosutil import VENV_BIN, ChildProcesses, RosTestContext, child_env

    ros = RosTestContext()
    out = tmp_path / "recorded"
    procs = ChildProcesses(child_env(ros.domain_id, tmp_path), tmp_path)
    try:
        node = ros.add(rclpy.create_node("gps_driver", context=ros.context))
        pub = node.create_publisher(NavSatFix, "gps/fix", INPUT_QOS)
        proc = procs.start("recorder", [str(VENV_BIN / "recorder_node")] + _ros_args(
            "", {"output": str(out), "topics": ["gps/fix"], "flush_period_s": 0.5}))
        assert ros.spin_until(lambda: pub.get_subscription_count() >= 1, 30), \
            procs.log("recorder")
        sent = 0
        for i in range(300):
            msg = NavSatFix()
            msg.header.stamp.sec, msg.header.frame_id = 1_700_000_000 + i, "base_link"
            msg.latitude, msg.longitude = 47.0 + 1e-6 * i, -122.0
            pub.publish(msg)
            sent += 1
            ros.spin_for(0.01)
        ros.spin_for(1.5)  # three flush periods: all of it is on disk
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    finally:
        procs.stop()
        ros.close()
    with pytest.warns(TruncatedBagWarning, match=f"truncated: {sent} recovered"):
        raw = list(iter_bag_raw(out))
    assert len(raw) == sent and all(t == "/gps/fix" for t, *_ in raw)


def test_a_recorder_that_cannot_write_says_so_and_counts_what_it_loses(ros, tmp_path):
    """A full disk ended the recorder with an OSError traceback from its flush timer and
    nothing in /diagnostics: now it stops writing, keeps what is on disk, counts the
    messages lost and reports ERROR."""
    from rclpy.parameter import Parameter

    from glider_adcp_nav.nodes.recorder_node import RecorderNode
    from msg_adapters import ros as adapters

    node = ros.add(RecorderNode(context=ros.context, parameter_overrides=[
        Parameter("output", value=str(tmp_path / "bag"))]))
    node._record("/odometry", "nav_msgs/msg/Odometry", b"\x00\x01\x00\x00")

    def full(*_args):
        raise OSError(28, "No space left on device")

    node._recorder.write_raw = full
    for _ in range(3):
        node._record("/odometry", "nav_msgs/msg/Odometry", b"\x00\x01\x00\x00")
    node._flush()  # the timer after the failure: no exception
    assert node.counts == {"/odometry": 1} and node.lost == 3
    got = []
    node._diagnostics.publish = got.append
    node.publish_diagnostics()
    (status,) = adapters.diagnostics_from_msg(got[0])
    assert status["level"] == 2 and "No space left on device" in status["message"]
    assert "3 message(s) lost" in status["message"] and status["values"]["lost"] == "3"
