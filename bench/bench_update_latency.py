"""Per-sample update time of the sliding window in-process (no ROS): add_* plus, after each
ensemble and fix, estimate() -- what estimator_node's `update_ms` measures, without the
graph -- wall and CPU (thread) time, overall and per stream, with the load average.
Run it with and without OPENBLAS_NUM_THREADS=1 to see the BLAS-thread contention
(issue #14); estimator_node itself limits BLAS to one thread.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_update_latency.py [--scenario S]
                                                                        [--dives N]

CPU time per update is the figure to compare across runs on a shared machine: the wall
p99 follows the other processes (the load average is printed before and after).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from glider_adcp_nav.estimators.sliding_window import SlidingWindowConfig, SlidingWindowEstimator  # noqa: E402
from glider_adcp_nav.simulation import iter_mission, load_scenario  # noqa: E402

ADD = {"ensembles": "add_ensemble", "depths": "add_depth", "attitudes": "add_attitude",
       "ttw": "add_ttw", "gps_fixes": "add_gps_fix"}


def _line(label: str, wall_ms: np.ndarray, cpu_ms: np.ndarray) -> str:
    return (f"{label:<10} n {wall_ms.size:6d}  wall p50 {np.percentile(wall_ms, 50):7.3f} "
            f"p99 {np.percentile(wall_ms, 99):7.2f} max {wall_ms.max():7.1f} ms | CPU p50 "
            f"{np.percentile(cpu_ms, 50):7.3f} p99 {np.percentile(cpu_ms, 99):7.2f} "
            f"mean {cpu_ms.mean():6.3f} ms")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="realtime_subset")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--dives", type=int, default=1)
    args = parser.parse_args()
    print(f"load average before: {os.getloadavg()[0]:.2f}; OPENBLAS_NUM_THREADS="
          f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
    est = SlidingWindowEstimator(SlidingWindowConfig())
    wall, cpu, streams = [], [], []
    for dive in iter_mission(load_scenario(args.scenario), args.dives, args.seed):
        for _t, stream, sample in dive.record.iter_samples():
            w0, c0 = time.perf_counter(), time.thread_time()
            getattr(est, ADD[stream])(sample)
            if stream in ("ensembles", "gps_fixes"):
                est.estimate()
            cpu.append(time.thread_time() - c0)
            wall.append(time.perf_counter() - w0)
            streams.append(stream)
    wall_ms, cpu_ms, streams = np.array(wall) * 1e3, np.array(cpu) * 1e3, np.array(streams)
    print(f"{args.scenario} seed {args.seed}, {args.dives} dive(s): total wall "
          f"{wall_ms.sum() / 1e3:.1f} s, CPU {cpu_ms.sum() / 1e3:.1f} s")
    print(_line("all", wall_ms, cpu_ms))
    for stream in ADD:
        sel = streams == stream
        if sel.any():
            print(_line(stream, wall_ms[sel], cpu_ms[sel]))
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
