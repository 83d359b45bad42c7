"""The reorder buffer: measurement-time order across topics that arrive skewed."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from glider_adcp_nav.nodes.reorder import EVENTS, ReorderBuffer


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def _streams(rng):
    """Per-stream time-ordered samples with different rates (s): depth 5, ADCP 15, GPS 3."""
    depths = [("depths", t) for t in np.arange(0.0, 3000.0, 5.0)]
    ensembles = [("ensembles", t + 2.0) for t in np.arange(0.0, 3000.0, 15.0)]
    fixes = [("gps_fixes", t) for t in (-100.0, 3100.0, 3200.0)]
    return {"depths": depths, "ensembles": ensembles, "gps_fixes": fixes}


def test_round_robin_delivery_of_a_flood_comes_out_in_time_order():
    # A replay flood taken one message per topic per round: the ADCP stream runs ahead of
    # the depth stream by most of the dive, far beyond any window.
    clock = FakeClock()
    buf = ReorderBuffer(window_s=10.0, idle_s=0.5, clock=clock,
                        expected=("gps_fixes", "depths", "ensembles"))
    streams = _streams(np.random.default_rng(1))
    out, late = [], 0
    for batch in itertools.zip_longest(*streams.values()):
        clock.t += 0.001  # a round of the executor: every pending topic is active
        for item in batch:
            if item is None:
                continue
            stream, t = item
            late += not buf.push(t, stream, t)
            out += [(t_, s) for t_, s, _x in buf.pop_ready()]
    clock.t += 1.0  # the bag ends: every stream falls silent
    out += [(t_, s) for t_, s, _x in buf.flush()]
    expected = sorted(((t, s) for items in streams.values() for s, t in items),
                      key=lambda x: (x[0], ("gps_fixes", "depths", "ensembles").index(x[1])))
    assert late == 0
    assert out == expected


def test_a_silent_stream_does_not_hold_the_others_and_late_samples_are_refused():
    clock = FakeClock()
    buf = ReorderBuffer(window_s=10.0, idle_s=0.5, clock=clock,
                        expected=("gps_fixes", "depths"))
    assert buf.push(0.0, "gps_fixes", "fix")
    clock.t = 1.0  # GPS silent from now on (under water)
    for k in range(1, 40):
        clock.t += 0.01
        buf.push(float(k), "depths", k)
    released = [t for t, _s, _x in buf.pop_ready()]
    # Only the window holds the depth stream back (the GPS stream is idle).
    assert released == [float(k) for k in range(0, 30)]
    assert not buf.push(5.0, "attitudes", "old")  # older than what was released: late
    assert buf.push(35.0, "attitudes", "new")


def test_streams_not_yet_seen_hold_release_back_at_the_start():
    clock = FakeClock()
    buf = ReorderBuffer(window_s=0.0, idle_s=0.5, clock=clock)
    for t in range(100):  # a burst of one topic before any other topic's first message
        buf.push(float(t), "ensembles", t)
    assert list(buf.pop_ready()) == []
    buf.push(3.0, "depths", "d3")  # not late
    clock.t = 0.6  # the other expected streams stayed silent: no longer waited for
    assert [x for _t, _s, x in buf.pop_ready()][:5] == [0, 1, 2, "d3", 3]


def test_an_active_lagging_stream_holds_release_back():
    clock = FakeClock()
    buf = ReorderBuffer(window_s=0.0, idle_s=0.5, clock=clock,
                        expected=("attitudes", "ensembles"))
    buf.push(10.0, "attitudes", "a10")
    for t in (11.0, 50.0, 100.0):
        buf.push(t, "ensembles", t)
    # The attitude stream is active and has only reached 10 s: nothing later goes out.
    assert [x for _t, _s, x in buf.pop_ready()] == ["a10"]
    buf.push(60.0, "attitudes", "a60")
    assert [x for _t, _s, x in buf.pop_ready()] == [11.0, 50.0, "a60"]
    clock.t = 1.0  # both silent: the window alone applies
    assert [x for _t, _s, x in buf.pop_ready()] == [100.0]


def test_a_dive_vouches_for_the_gps_the_last_fix_holds_only_the_surface_data():
    clock = FakeClock()
    buf = ReorderBuffer(window_s=0.0, idle_s=0.5, clock=clock,
                        expected=("gps_fixes", "depths"))
    buf.push(0.0, "gps_fixes", "fix")
    for t in (2.0, 4.0):  # still at the surface: another fix may come
        buf.push(t, "depths", t)
    assert [x for _t, _s, x in buf.pop_ready()] == ["fix"]
    buf.push(6.0, "depths", 6.0)
    buf.vouch("gps_fixes", 6.0)  # 6 m deep: no fix can come from there
    assert [x for _t, _s, x in buf.pop_ready()] == [2.0, 4.0, 6.0]
    assert clock.t == 0.0  # released without waiting for the GPS to fall idle
    assert not buf.push(5.0, "gps_fixes", "late fix")
    buf.vouch("attitudes", 100.0)  # a stream never seen: nothing to advance
    buf.push(8.0, "depths", 8.0)  # each deep sample vouches only up to its own time
    assert list(buf.pop_ready()) == []
    buf.vouch("gps_fixes", 8.0)
    assert [x for _t, _s, x in buf.pop_ready()] == [8.0]
    # A vouch is not an arrival: the GPS stream still falls idle on the wall clock.
    clock.t = 0.6
    buf.push(9.0, "depths", 9.0)
    assert [x for _t, _s, x in buf.pop_ready()] == [9.0]


def test_events_wait_for_the_data_and_never_advance_its_clock():
    clock = FakeClock()
    buf = ReorderBuffer(window_s=0.0, idle_s=0.5, clock=clock, expected=("depths",))
    buf.push(100.0, "depths", "d100")
    assert buf.push(1e9, EVENTS, "far future prior")
    assert [x for _t, _s, x in buf.pop_ready()] == ["d100"]
    assert buf.push(101.0, "depths", "d101")  # not late: the event did not move the clock
    buf.push(100.5, EVENTS, "prior")
    assert [x for _t, _s, x in buf.pop_ready()] == ["prior", "d101"]
    assert [x for _t, _s, x in buf.flush()] == ["far future prior"]


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="window_s"):
        ReorderBuffer(-1.0)
    with pytest.raises(ValueError, match="idle_s"):
        ReorderBuffer(1.0, idle_s=0.0)
