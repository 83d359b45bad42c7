#!/usr/bin/env python3
"""Message adapter and dive-bag speed.

    .venv/bin/python bench/bench_adapters.py

Prints microseconds per conversion on both front ends (rclpy, rosbags) for the input
messages and the estimator's per-update outputs (a 30-cell ensemble, a 100-bin profile
cloud and table, odometry, diagnostics), and the time to write and read an MCAP bag
of a synthetic 6 h dive (1440 ensembles of 30 cells, 1 Hz depth and attitude).
Targets: every conversion well under 1 ms (the estimator updates at ~1 Hz per
ensemble), a 6 h dive bag read in under 10 s.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

T0 = 1.75e9


def per_call_us(func, *args, repeat=2000):
    func(*args)
    start = time.perf_counter()
    for _ in range(repeat):
        func(*args)
    return (time.perf_counter() - start) / repeat * 1e6


def samples():
    from glider_adcp_nav.types import (
        AdcpEnsemble,
        Attitude,
        CurrentProfile,
        DepthSample,
        GliderState,
        GpsFix,
        TtwSample,
    )
    n = 30
    ens = AdcpEnsemble(T0, np.arange(n) * 2.0 + 10, np.arange(n) * 2.0 + 1, np.full(n, 0.1),
                       np.full(n, -0.1), np.zeros(n), np.ones(n))
    nb = 100
    prof = CurrentProfile(T0, np.arange(nb) * 10.0 + 5, np.full(nb, 0.1), np.zeros(nb),
                          np.full(nb, 0.01), np.full(nb, 0.01), np.arange(nb), "window")
    att = Attitude(T0, 0.3, -0.3, 0.02)
    state = GliderState(T0, 100.0, 200.0, 300.0, 0.2, 0.1, np.eye(4), True, 47.0, -122.0, att)
    return dict(ens=ens, prof=prof, att=att, depth=DepthSample(T0, 300.0),
                ttw=TtwSample(T0, 0.2, 0.1), fix=GpsFix(T0, 47.0, -122.0), state=state)


def bench_conversions():
    from msg_adapters import bag, ros
    s = samples()
    print(f"{'conversion':34s} {'rclpy us':>9s} {'rosbags us':>11s}")
    rows = [
        ("ensemble_to_msg (30 cells)", lambda m: (m.ensemble_to_msg, s["ens"])),
        ("ensemble_from_msg", lambda m: (m.ensemble_from_msg, m.ensemble_to_msg(s["ens"]))),
        ("attitude_from_msg", lambda m: (m.attitude_from_msg, m.attitude_to_msg(s["att"]))),
        ("depth_from_msg", lambda m: (lambda x: m.depth_from_msg(x, 47.0),
                                      m.depth_to_msg(s["depth"], 47.0))),
        ("ttw_from_msg", lambda m: (m.ttw_from_msg, m.ttw_to_msg(s["ttw"]))),
        ("gps_fix_from_msg", lambda m: (m.gps_fix_from_msg, m.gps_fix_to_msg(s["fix"]))),
        ("profile_to_cloud (100 bins)", lambda m: (m.profile_to_cloud, s["prof"])),
        ("profile_to_table (100 bins)", lambda m: (m.profile_to_table, s["prof"])),
        ("state_to_odometry", lambda m: (m.state_to_odometry, s["state"])),
        ("profile_markers (100 bins)", lambda m: (m.profile_markers, s["prof"])),
        ("diagnostics_to_msg (20 keys)", lambda m: (
            lambda v: m.diagnostics_to_msg("n", 0, "ok", v, T0),
            {f"k{i}": i * 0.5 for i in range(20)})),
    ]
    for label, make in rows:
        times = []
        for m in (ros, bag):
            func, arg = make(m)
            times.append(per_call_us(func, arg, repeat=300 if "markers" in label else 2000))
        print(f"{label:34s} {times[0]:9.1f} {times[1]:11.1f}")


def bench_bag():
    from glider_adcp_nav.dive import DiveRecord
    from glider_adcp_nav.io.bag import read_dive_bag, write_dive_bag
    from glider_adcp_nav.types import AdcpEnsemble, Attitude, DepthSample, GpsFix

    duration, n = 6 * 3600, 30
    t = T0 + np.arange(duration, dtype=float)
    depth = 1000.0 * (1 - np.abs(np.linspace(-1, 1, t.size)))
    rng = np.random.default_rng(0)
    ens = tuple(AdcpEnsemble(ti + 0.5, depth[i] + 2.0 * np.arange(1, n + 1),
                             2.0 * np.arange(1, n + 1), *rng.normal(0, 0.1, (3, n)),
                             np.ones(n)) for i, ti in enumerate(t) if i % 15 == 0)
    rec = DiveRecord(ensembles=ens, depths=tuple(map(DepthSample, t, depth)),
                     attitudes=tuple(Attitude(ti + 0.2, 0.1, -0.3, 0.0) for ti in t),
                     gps_fixes=(GpsFix(T0 - 10, 47.0, -122.0),))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "dive"
        start = time.perf_counter()
        write_dive_bag(rec, path)
        w = time.perf_counter() - start
        size = sum(f.stat().st_size for f in path.iterdir()) / 1e6
        start = time.perf_counter()
        got, rejected = read_dive_bag(path)
        r = time.perf_counter() - start
    n_msgs = len(rec.ensembles) + len(rec.depths) + len(rec.attitudes) + 1
    print(f"6 h dive bag: {n_msgs} messages, {size:.1f} MB; write {w:.2f} s, "
          f"read {r:.2f} s ({len(got.ensembles)} ensembles back, rejected {dict(rejected)})")


if __name__ == "__main__":
    bench_conversions()
    bench_bag()
