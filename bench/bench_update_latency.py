"""Per-sample update time of the sliding window in-process (no ROS): add_* plus, after each
ensemble and fix, estimate() -- what estimator_node's `update_ms` measures, without the
graph. Run it with and without OPENBLAS_NUM_THREADS=1 to see the BLAS-thread contention
(issue #14); estimator_node itself limits BLAS to one thread.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_update_latency.py [--scenario S]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from glider_adcp_nav.estimators.sliding_window import SlidingWindowConfig, SlidingWindowEstimator  # noqa: E402
from glider_adcp_nav.simulation import load_scenario, simulate_dive  # noqa: E402

ADD = {"ensembles": "add_ensemble", "depths": "add_depth", "attitudes": "add_attitude",
       "ttw": "add_ttw", "gps_fixes": "add_gps_fix"}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="realtime_subset")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    record = simulate_dive(load_scenario(args.scenario), args.seed).record
    est = SlidingWindowEstimator(SlidingWindowConfig())
    times = []
    for _t, stream, sample in record.iter_samples():
        started = time.perf_counter()
        getattr(est, ADD[stream])(sample)
        if stream in ("ensembles", "gps_fixes"):
            est.estimate()
        times.append(time.perf_counter() - started)
    ms = np.array(times) * 1e3
    print(f"{args.scenario} seed {args.seed}: {ms.size} samples; update p50 "
          f"{np.percentile(ms, 50):.3f} ms, p99 {np.percentile(ms, 99):.2f} ms, max "
          f"{ms.max():.1f} ms, total {ms.sum() / 1e3:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
