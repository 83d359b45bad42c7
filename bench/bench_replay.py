"""Replay throughput through the running graph (target: >= 200x real time, paper-like dive).

A simulated paper-like dive (4.2 h, 750 m, 15 s ensembles: ~11k messages) is written to
a bag and replayed through estimator_node + postdive_node (separate processes) and the
recorder, at each requested rate. For each rate it prints the wall time from the first
message to "both nodes have taken every message", the achieved speed (bag span / that
time), and the rejected counts (a rate the graph cannot sustain shows up as late inputs
or as an achieved speed below the requested one).

    .venv/bin/python bench/bench_replay.py [--rates 200 400 0] [--scenario paper_like]
        [--dives 30] [--executor events] [--worst N]

With ``--dives N`` the bag is an N-dive mission (latency under load, issue #14). It also
prints the estimator's update p99 and max, every node process's CPU time and peak RSS
(from /proc, read just before it is stopped), and the odometry latency: the arrival of
each odometry in this process minus that of the ensemble with its stamp. That latency
includes the reorder hold (`reorder_window_s` / rate of wall time: 0.5 s by default);
``--reorder-window-s 0`` orders by the topics' watermark alone, so it measures the
processing (late rejections show whether the topics stayed in order). Even then an
ensemble at t waits for the first depth, attitude and TTW samples at or after t (the
watermark: the glider's depth and velocity at t are interpolated between samples), i.e.
for (their stamp - t) / rate of wall time; "beyond the ordering wait" subtracts that
(from the bag's stamps, the replay on schedule), leaving what the graph adds.
``--worst N`` lists the N largest latencies with where they fall in the mission.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from glider_adcp_nav.dive import DiveRecord  # noqa: E402
from glider_adcp_nav.io.bag import write_dive_bag  # noqa: E402
from glider_adcp_nav.nodes.graph import run_graph  # noqa: E402
from glider_adcp_nav.simulation import load_scenario, simulate_dive, simulate_mission  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rates", type=float, nargs="+", default=[200.0, 400.0, 0.0],
                        help="replay rates (0 = as fast as the subscribers keep up)")
    parser.add_argument("--scenario", default="paper_like")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--dives", type=int, default=1, help="dives in the bag (a mission)")
    parser.add_argument("--reorder-window-s", type=float, default=None,
                        help="the nodes' reorder_window_s (default: run_graph's, 0.5 s of "
                             "wall time at the rate; 0: order by the topics' watermark "
                             "only, so the latency is the processing, not the hold)")
    parser.add_argument("--executor", choices=("single", "events"), default="single",
                        help="the nodes' executor (GLIDER_ADCP_NAV_EXECUTOR)")
    parser.add_argument("--worst", type=int, default=0,
                        help="also list the N largest odometry latencies: where in the "
                             "mission they fall")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench_replay_"))
    os.environ.setdefault("ROS_LOG_DIR", str(work / "roslog"))
    if args.dives > 1:
        dives = simulate_mission(load_scenario(args.scenario), args.dives, args.seed)
        record, _ = DiveRecord.from_unsorted(**{
            s: [x for d in dives for x in getattr(d.record, s)]
            for s in ("ensembles", "depths", "attitudes", "ttw", "gps_fixes")})
    else:
        record = simulate_dive(load_scenario(args.scenario), args.seed).record
    bag = work / "dive"
    write_dive_bag(record, bag)
    span_s = record.depths[-1].time_s - record.depths[0].time_s
    n = sum(len(getattr(record, s)) for s in ("ensembles", "depths", "attitudes", "ttw",
                                               "gps_fixes"))
    print(f"{args.scenario} seed {args.seed}: {record.describe()}; {n} messages over "
          f"{span_s:.0f} s")
    print(f"{'rate':>6} {'replay s':>9} {'taken s':>8} {'speed':>8} {'msg/s':>7}  rejected "
          "(estimator / postdive)")
    for rate in args.rates:
        cpu_before = time.process_time()
        window = {} if args.reorder_window_s is None else {
            "reorder_window_s": args.reorder_window_s}
        run = run_graph(bag, work / f"rate{rate:g}", rate=rate, latency=True,
                        finish_timeout_s=600.0, estimator_params=dict(window),
                        postdive_params=dict(window), executor=args.executor)
        rejected = [run.diagnostics[n]["values"].get("rejected.total", "?") for n in run.nodes]
        speed = span_s / run.processing_wall_s
        replay_s = span_s / rate if rate else float("nan")
        print(f"{rate or 'max':>6} {replay_s:9.1f} {run.processing_wall_s:8.1f} {speed:7.0f}x "
              f"{n / run.processing_wall_s:7.0f}  {' / '.join(rejected)}")
        est = run.diagnostics["estimator"]["values"]
        usage = run.process_usage.get("estimator", {})
        print(f"       estimator update (last 1000 samples) p50 "
              f"{float(est.get('update_ms.p50', 'nan')):.2f} ms, p99 "
              f"{float(est.get('update_ms.p99', 'nan')):.2f} ms, max "
              f"{float(est.get('update_ms.max', 'nan')):.1f} ms wall; p99 "
              f"{float(est.get('update_cpu_ms.p99', 'nan')):.2f} ms, max "
              f"{float(est.get('update_cpu_ms.max', 'nan')):.1f} ms CPU; estimator CPU "
              f"{usage.get('cpu_s', float('nan')):.1f} s, peak RSS "
              f"{usage.get('peak_rss_mib', float('nan')):.0f} MiB; post-dive solve "
              f"{float(run.diagnostics['postdive']['values'].get('last_solve_seconds')):.2f} s")
        print("       CPU s (peak RSS MiB) by process: " + ", ".join(
            f"{name} {u['cpu_s']:.1f} ({u['peak_rss_mib']:.0f})"
            for name, u in sorted(run.process_usage.items()) if u)
            + f"; this process {time.process_time() - cpu_before:.1f}")
        if run.odometry_latency_s:
            stamps = np.array(list(run.odometry_latency_s))
            lat = np.array(list(run.odometry_latency_s.values())) * 1e3
            print(f"       odometry latency (ensemble arrival -> odometry arrival, "
                  f"{lat.size} ensembles): {_percentiles(lat)}")
            if rate:
                beyond = lat - ordering_wait_s(record, stamps) / rate * 1e3
                print(f"       beyond the ordering wait: {_percentiles(beyond)}")
            if args.worst:
                print(_worst(record, stamps, lat, args.worst))
    print(f"(bags and logs in {work})")
    return 0


def _worst(record: DiveRecord, stamps_s: np.ndarray, latency_ms: np.ndarray, n: int) -> str:
    """The n largest latencies, each with where it falls: measurement seconds after the
    last GPS fix before it and after the ensemble before it."""
    fixes = np.array([f.time_s for f in record.gps_fixes])
    ensembles = np.array([e.time_s for e in record.ensembles])
    lines = [f"       the {n} largest latencies (ms: s after the last fix, s after the "
             "previous ensemble):"]
    for i in np.argsort(latency_ms)[::-1][:n]:
        t = stamps_s[i]
        fix = fixes[fixes < t]
        before = ensembles[ensembles < t]
        lines.append(f"         {latency_ms[i]:6.1f}: "
                     f"{t - fix[-1] if fix.size else float('nan'):7.0f} s, "
                     f"{t - before[-1] if before.size else float('nan'):5.0f} s")
    return "\n".join(lines)


def ordering_wait_s(record: DiveRecord, stamps_s: np.ndarray) -> np.ndarray:
    """Measurement time (s) each ensemble stamp waits for the depth, attitude and TTW
    samples that bracket it: max over those streams of (first stamp >= t) - t."""
    wait = np.zeros(stamps_s.size)
    for stream in ("depths", "attitudes", "ttw"):
        times = np.sort([x.time_s for x in getattr(record, stream)])
        i = np.minimum(np.searchsorted(times, stamps_s - 1e-6), times.size - 1)
        wait = np.maximum(wait, times[i] - stamps_s)
    return wait


def _percentiles(ms: np.ndarray) -> str:
    return (f"p50 {np.percentile(ms, 50):.1f} ms, p99 {np.percentile(ms, 99):.1f} ms, "
            f"max {ms.max():.1f} ms")


if __name__ == "__main__":
    raise SystemExit(main())
