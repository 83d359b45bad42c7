"""Resume after a restart (issue #14): a process running the window and saving checkpoints
(`nodes.checkpoint`, as estimator_node does) is killed with SIGKILL mid-dive; a new one
resumes from the checkpoint, loses the inputs of the dead time, and still gives the
surfacing estimate of an uninterrupted run within 5 m. Before #14 a restart was a cold
start: that dive's surfacing estimate was gone (NO_FIX)."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap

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
    path.write_bytes(b"not a checkpoint")
    assert checkpoint.load(path, SlidingWindowConfig(**CONFIG))[0] is None
    assert checkpoint.load(tmp_path / "missing.npz", SlidingWindowConfig(**CONFIG))[0] is None
