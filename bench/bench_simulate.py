#!/usr/bin/env python3
"""Simulator speed and bag size.

    .venv/bin/python bench/bench_simulate.py [--mission-dives 700]

Prints: the time to simulate a 6 h dive with 15 s ensembles (target < 2 s), the time to
write it as an MCAP bag and its size, the truth file size, and the time and peak memory
of generating a mission of consecutive real-time-subset dives lazily (iter_mission).
"""

from __future__ import annotations

import argparse
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path


def six_hour_scenario():
    from glider_adcp_nav.simulation import load_scenario

    # 1000 m at 9.35 cm/s both ways + ramp + turn: 6.0 h submerged, 15 s ensembles
    return load_scenario("paper_like").replace(
        name="bench_6h", max_depth_m=1000.0, descent_speed_m_s=0.0935,
        ascent_speed_m_s=0.0935, ensemble_interval_s=15.0)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mission-dives", type=int, default=700)
    args = parser.parse_args(argv)

    from glider_adcp_nav.cli.simulate import write_simulated_dive
    from glider_adcp_nav.simulation import iter_mission, load_scenario, simulate_dive

    scenario = six_hour_scenario()
    times = []
    for seed in range(3):
        t0 = time.perf_counter()
        dive = simulate_dive(scenario, seed)
        times.append(time.perf_counter() - t0)
    print(f"simulate 6 h / 15 s dive: {min(times):.3f} s (best of 3; target < 2 s); "
          f"{dive.truth.duration_s / 3600:.2f} h submerged; {dive.record.describe()}")

    out = Path(tempfile.mkdtemp(prefix="bench_simulate_"))
    try:
        t0 = time.perf_counter()
        bag, truth = write_simulated_dive(dive, out, "bench_6h")
        elapsed = time.perf_counter() - t0
        size = sum(p.stat().st_size for p in bag.rglob("*") if p.is_file())
        print(f"write bag + truth: {elapsed:.2f} s; bag {size / 1e6:.2f} MB, "
              f"truth {truth.stat().st_size / 1e6:.2f} MB")
    finally:
        shutil.rmtree(out)

    rt = load_scenario("realtime_subset")
    t0 = time.perf_counter()
    n = ensembles = 0
    for d in iter_mission(rt, args.mission_dives, seed=1):
        n += 1
        ensembles += len(d.record.ensembles)
    elapsed = time.perf_counter() - t0
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"mission of {n} realtime_subset dives (lazy): {elapsed:.1f} s "
          f"({1e3 * elapsed / n:.0f} ms/dive), {ensembles} ensembles, "
          f"{(d.truth.time_s[-1] - rt.record_start_time_s) / 86400:.1f} days; "
          f"peak RSS {peak_mb:.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
