"""Resume after a restart (issue #14): the estimator is killed with SIGKILL mid-dive; a new
one resumes from the checkpoint, loses the inputs of the dead time, and still gives the
surfacing estimate of an uninterrupted run within 5 m. Before #14 a restart was a cold
start: that dive's surfacing estimate was gone (NO_FIX). Two levels: the real
`estimator_node` process (its console entry point, real rclpy, the dive published by
this test), and a child running the window and `nodes.checkpoint` (exact, fast)."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
from collections import Counter

import pytest
from test_sliding_window import ADD
from test_statespace import small_scenario

from glider_adcp_nav.estimators.sliding_window import SlidingWindowConfig, SlidingWindowEstimator
from glider_adcp_nav.io.bag import read_dive_bag, write_dive_bag
from glider_adcp_nav.nodes import checkpoint
from glider_adcp_nav.simulation import simulate_dive

CONFIG = dict(max_depth_m=150.0)

# The child: the estimator node's worker loop without ROS. It reports each sample index
# once taken, and the index of each saved checkpoint, then waits to be killed mid-dive.
_CHILD = textwrap.dedent("""
    import sys, time
    from glider_adcp_nav.estimators.sliding_window import (SlidingWindowConfig,
                                                           SlidingWindowEstimator)
    from glider_adcp_nav.io.bag import read_dive_bag
    from glider_adcp_nav.nodes import checkpoint
    record, _ = read_dive_bag(sys.argv[1])
    est = SlidingWindowEstimator(SlidingWindowConfig(max_depth_m=150.0))
    add = dict(ensembles="add_ensemble", depths="add_depth", attitudes="add_attitude",
               ttw="add_ttw", gps_fixes="add_gps_fix")
    stop = int(sys.argv[3])
    for i, (t, stream, sample) in enumerate(record.iter_samples()):
        getattr(est, add[stream])(sample)
        if stream == "ensembles":
            est.estimate()
        if i % 25 == 0:
            checkpoint.save(est, sys.argv[2])
            print("saved", i, flush=True)
        if i == stop:
            print("stopped", i, flush=True)
            time.sleep(3600)
""")


def surfacing_estimate(est, samples, fix_time_s):
    """Feed samples; the estimate made just before the post-dive fix (the surfacing
    estimate the node publishes)."""
    out = None
    for t, stream, sample in samples:
        if stream == "gps_fixes" and t == fix_time_s:
            out = est.estimate().state
        getattr(est, ADD[stream])(sample)
    return out


@pytest.fixture(scope="module")
def dive():
    return simulate_dive(small_scenario(), seed=21)


def test_kill_9_mid_dive_then_resume_gives_the_same_surfacing_estimate(dive, tmp_path):
    bag = tmp_path / "dive.mcap-bag"
    write_dive_bag(dive.record, bag)
    record, _ = read_dive_bag(bag)
    samples = list(record.iter_samples())
    post_fix = record.post_dive_fix.time_s
    t0, t1 = record.submerged_interval_s
    kill_at = next(i for i, (t, _s, _x) in enumerate(samples) if t > 0.5 * (t0 + t1))
    ckpt = tmp_path / "window.npz"
    child = subprocess.Popen([sys.executable, "-c", _CHILD, str(bag), str(ckpt), str(kill_at)],
                             stdout=subprocess.PIPE, text=True)
    saved = None
    try:
        for line in child.stdout:
            word, index = line.split()
            if word == "saved":
                saved = int(index)
            else:
                break
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.wait()
    assert saved is not None and saved < kill_at
    assert not (tmp_path / "window.npz.tmp").exists() or ckpt.exists()

    config = SlidingWindowConfig(**CONFIG)
    resumed, why = checkpoint.load(ckpt, config)
    assert resumed is not None, why
    # The restarted node gets the inputs from the kill on (those in between are lost).
    ok, note = checkpoint.Resume(resumed, 900.0).decide(samples[kill_at + 1][0])
    assert ok, note
    after = surfacing_estimate(resumed, samples[kill_at + 1:], post_fix)
    clean = surfacing_estimate(SlidingWindowEstimator(config), samples, post_fix)
    cold = surfacing_estimate(SlidingWindowEstimator(config), samples[kill_at + 1:], post_fix)
    assert after is not None and after.position_anchored
    gap = math.hypot(after.east_m - clean.east_m, after.north_m - clean.north_m)
    assert gap < 5.0, gap
    # What the checkpoint saves: a cold start has no anchored position at the surfacing.
    assert not cold.position_anchored


def test_checkpoint_of_another_dive_or_config_is_not_resumed(dive, tmp_path):
    est = SlidingWindowEstimator(SlidingWindowConfig(**CONFIG))
    for _t, stream, sample in list(dive.record.iter_samples())[:200]:
        getattr(est, ADD[stream])(sample)
    path = tmp_path / "c.npz"
    checkpoint.save(est, path)
    loaded, why = checkpoint.load(path, SlidingWindowConfig(**CONFIG))
    assert loaded is not None, why
    assert not checkpoint.Resume(loaded, 900.0).decide(est.newest_time_s + 86400.0)[0]
    other, why = checkpoint.load(path, SlidingWindowConfig(max_depth_m=200.0))
    assert other is None and "configuration" in why
    whole = path.read_bytes()
    # (an empty or cut file raised EOFError / BadZipFile: the node crash-looped)
    for blob in (b"not a checkpoint", b"", whole[:len(whole) // 2], whole[:10]):
        path.write_bytes(blob)
        loaded, why = checkpoint.load(path, SlidingWindowConfig(**CONFIG))
        assert loaded is None and "not usable" in why
    assert checkpoint.load(tmp_path / "missing.npz", SlidingWindowConfig(**CONFIG))[0] is None


def test_a_failed_save_leaves_no_temporary_file(dive, tmp_path, monkeypatch):
    """On a full disk the half-written `<path>.tmp` would keep it full."""
    est = SlidingWindowEstimator(SlidingWindowConfig(**CONFIG))
    path = tmp_path / "c.npz"

    def full(*_args, **_kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(checkpoint.os, "fsync", full)
    with pytest.raises(OSError):
        checkpoint.save(est, path)
    assert not (tmp_path / "c.npz.tmp").exists() and not path.exists()


# --- the real estimator_node ------------------------------------------------------------

class _NodeFeed:
    """This test's side of a real estimator_node process: publishes a bag's messages raw
    (reliable keep-all, as a replay does) under a namespace of its own, keeps the node's
    `fix` outputs and its diagnostics."""

    def __init__(self, ros, bag, namespace: str):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.event_handler import PublisherEventCallbacks
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import NavSatFix

        from glider_adcp_nav.io.bag import bag_topic_types as bag_topics
        from glider_adcp_nav.io.bag import iter_bag_raw
        from glider_adcp_nav.nodes.replay_node import message_class
        from msg_adapters.ros import qos_profile

        self.ros, self.namespace = ros, namespace
        node = ros.add(rclpy.create_node("resume_feeder", namespace=namespace,
                                         context=ros.context))
        self.readers: Counter = Counter()  # readers matched, per topic, ever
        self.pubs = {t: node.create_publisher(
            message_class(m), t.lstrip("/"), qos_profile("input"),
            event_callbacks=PublisherEventCallbacks(
                matched=lambda info, t=t: self._matched(t, info)))
            for t, m in bag_topics(bag).items()}
        self.messages = list(iter_bag_raw(bag))
        keep = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
        self.fixes = []
        node.create_subscription(NavSatFix, "fix", self.fixes.append, keep)
        self.status = {}
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, keep)

    def _on_diag(self, msg):
        from msg_adapters import ros as adapters

        for status in adapters.diagnostics_from_msg(msg):
            if f"/{self.namespace}/" in status["name"] + "/" and "estimator" in status["name"]:
                self.status = {k: v for k, v in status["values"].items()}

    def value(self, key, default=0.0) -> float:
        return float(self.status.get(key, default))

    def _matched(self, topic, info) -> None:
        self.readers[topic] += max(info.current_count_change, 0)

    def connected(self, readers_before: Counter) -> bool:
        """Both halves of DDS discovery done for a node started after `readers_before`:
        each topic's writer matched one more reader (a SIGKILLed node's reader stays
        matched until its lease ends, so a count alone would not tell), and the node's
        diagnostics say each of its input subscriptions matched a publisher. Until then
        a message can be dropped by one side and resent seconds later, so late."""
        return all(self.readers[t] > readers_before[t] for t in self.pubs) and all(
            self.value(f"publishers.{t.lstrip('/')}") >= 1 for t in self.pubs)

    def publish(self, start: int, stop: int, per_s: float = 250.0) -> None:
        """Messages [start, stop) at about `per_s`, spinning in between."""
        for k, (topic, _msgtype, _t, data) in enumerate(self.messages[start:stop]):
            self.pubs[topic].publish(data)
            if k % 10 == 9:
                self.ros.spin_for(10.0 / per_s)

    def taken(self, n: int) -> bool:
        """Every one of n messages received by the node and out of its reorder buffer."""
        got = sum(float(v) for k, v in self.status.items() if k.startswith("received."))
        return got >= n and self.value("held_for_ordering", 1.0) == 0.0


def _surfacing_fix(fixes, post_fix_time_s: float):
    """The node's `fix` output just before it took the post-dive fix: the newest stamp
    before it (the node publishes the estimate of the data before the fix first)."""
    before = [m for m in fixes
              if m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec < post_fix_time_s]
    return before[-1] if before else None


def _run_node(procs, name, namespace, params, overrides):
    from glider_adcp_nav.nodes.graph import _ros_args

    from rosutil import VENV_BIN

    return procs.start(name, [str(VENV_BIN / "estimator_node")]
                       + _ros_args(namespace, params, [overrides]))


@pytest.mark.slow
def test_kill_9_of_the_estimator_node_then_restart_resumes_the_dive(ros, dive, tmp_path):
    from glider_adcp_nav.geodesy import LocalTangentPlane
    from glider_adcp_nav.nodes.graph import reliable_input_overrides, write_overrides_file

    from rosutil import ChildProcesses, child_env

    bag = tmp_path / "dive.mcap-bag"
    write_dive_bag(dive.record, bag)
    record, _ = read_dive_bag(bag)
    post_fix = record.post_dive_fix.time_s
    t0, t1 = record.submerged_interval_s
    procs = ChildProcesses(child_env(ros.domain_id, tmp_path / "roslog"), tmp_path)
    results = {}
    try:
        for run in ("uninterrupted", "killed"):
            namespace = f"resume{os.getpid()}{run}"
            overrides = write_overrides_file(tmp_path / f"{run}.yaml",
                                             reliable_input_overrides(namespace))
            params = {"estimator.max_depth_m": CONFIG["max_depth_m"],
                      "checkpoint_path": str(tmp_path / f"{run}.npz"),
                      "checkpoint_period_s": 0.2, "diagnostics_period_s": 0.2,
                      # Held until the input is idle, then taken in order: the topics
                      # of a flood at 250 messages/s skew by more than a minute of
                      # measurement time on a loaded machine (late rejections would then
                      # change the estimate; this test is about the checkpoint).
                      "reorder_window_s": 3600.0, "idle_flush_s": 2.0}
            feed = _NodeFeed(ros, bag, namespace)
            before = Counter(feed.readers)
            _run_node(procs, run, namespace, params, overrides)
            assert ros.spin_until(lambda: feed.connected(before), 60), procs.log(run)
            n = len(feed.messages)
            mid = next(i for i, m in enumerate(feed.messages) if m[2] * 1e-9 > 0.5 * (t0 + t1))
            if run == "killed":
                feed.publish(0, mid)
                # Every message taken and the state saved since: the checkpoint holds the
                # window up to the kill (what is lost is then what arrives while no node
                # runs).
                assert ros.spin_until(lambda: feed.taken(mid) and feed.value(
                    "checkpoints_saved") >= 1 and feed.value(
                    "checkpoint_unsaved_samples", 1.0) == 0, 60), feed.status
                procs.procs[run].kill()           # SIGKILL mid-dive
                procs.procs[run].wait()
                lost = 5                          # sent while nobody listened: gone
                before = Counter(feed.readers)
                feed.status = {}
                _run_node(procs, run + "2", namespace, params, overrides)
                assert ros.spin_until(lambda: feed.connected(before), 60), \
                    procs.log(run + "2")
                feed.publish(mid + lost, n)
                assert ros.spin_until(lambda: feed.taken(n - mid - lost), 120), feed.status
                assert feed.value("resumed_from_checkpoint") == 1, procs.log(run + "2")
            else:
                feed.publish(0, n)
                assert ros.spin_until(lambda: feed.taken(n), 120), feed.status
            results[run] = _surfacing_fix(feed.fixes, post_fix)
    finally:
        procs.stop()
    clean, resumed = results["uninterrupted"], results["killed"]
    assert clean is not None and resumed is not None
    # No dive lost: the resumed node's surfacing estimate is a position fix (a cold start
    # has none: NO_FIX), within 5 m of the uninterrupted node's.
    assert resumed.status.status >= 0 and clean.status.status >= 0
    east, north = LocalTangentPlane(clean.latitude, clean.longitude).to_enu(
        resumed.latitude, resumed.longitude)
    assert math.hypot(float(east), float(north)) < 5.0
