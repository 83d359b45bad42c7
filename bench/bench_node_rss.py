"""Node memory over a long mission: estimator_node + postdive_node RSS must not grow.

A simulated mission (default 700 consecutive dives of the short `downlooking_shallow`
scenario, generated one dive at a time) is fed in-process: every sample becomes its
rclpy message (msg_adapters.ros) and goes through the nodes' own input path
(conversion, reorder buffer, worker thread, estimator / dive buffer), without DDS in
between (DDS would only add its own, bounded, queues). The post-dive prior reaches the
estimator over DDS as in the graph. The process RSS is sampled after each dive; the
script prints it every `--every` dives and the growth per 100 dives over the second half
(after the allocator and caches have warmed up).

    .venv/bin/python bench/bench_node_rss.py [--dives 700] [--every 50]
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


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dives", type=int, default=700)
    parser.add_argument("--every", type=int, default=50)
    parser.add_argument("--scenario", default="downlooking_shallow")
    parser.add_argument("--max-depth", type=float, default=200.0,
                        help="window profile grid depth (m); the scenario dives to 150 m")
    args = parser.parse_args()
    os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="bench_rss_"))

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from glider_adcp_nav.io.bag import pressure_latitude_deg
    from glider_adcp_nav.nodes.estimator_node import EstimatorNode
    from glider_adcp_nav.nodes.graph import quiet_domain_id
    from glider_adcp_nav.nodes.postdive_node import PostDiveNode
    from glider_adcp_nav.simulation import iter_mission, load_scenario
    from msg_adapters import ros as adapters

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=quiet_domain_id())
    estimator = EstimatorNode(context=ctx, parameter_overrides=[
        Parameter("estimator.max_depth_m", value=args.max_depth)])
    postdive = PostDiveNode(context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(estimator)
    executor.add_node(postdive)
    builders = {"ensembles": adapters.ensemble_to_msg, "attitudes": adapters.attitude_to_msg,
                "ttw": adapters.ttw_to_msg, "gps_fixes": adapters.gps_fix_to_msg}
    rss, started = [], time.monotonic()
    samples = 0
    print(f"{'dive':>5} {'RSS MB':>8} {'samples':>9} {'wall s':>7} {'est. p99 ms':>11}")
    try:
        for k, dive in enumerate(iter_mission(load_scenario(args.scenario), args.dives, 1)):
            record = dive.record
            lat = pressure_latitude_deg(record.gps_fixes)
            for _t, stream, sample in record.iter_samples():
                msg = (adapters.depth_to_msg(sample, lat) if stream == "depths"
                       else builders[stream](sample))
                for node in (estimator, postdive):
                    node.inputs._on_message(stream, msg)
                samples += 1
                if samples % 200 == 0:
                    executor.spin_once(timeout_sec=0)
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline and (
                    estimator.inputs.held or postdive.inputs.held or postdive._solutions
                    or postdive.dives_completed < k):
                executor.spin_once(timeout_sec=0.05)
            rss.append(rss_mb())
            if k % args.every == 0 or k == args.dives - 1:
                p99 = estimator.diagnostics_values().get("update_ms.p99", float("nan"))
                print(f"{k:5d} {rss[-1]:8.1f} {samples:9d} {time.monotonic() - started:7.0f} "
                      f"{p99:11.2f}", flush=True)
    finally:
        executor.shutdown()
        estimator.destroy_node()
        postdive.destroy_node()
        rclpy.try_shutdown(context=ctx)
    half = len(rss) // 2
    if len(rss) - half >= 2:
        slope = np.polyfit(np.arange(half, len(rss)), rss[half:], 1)[0] * 100
        print(f"RSS {rss[0]:.1f} MB after dive 0, {rss[-1]:.1f} MB after dive {len(rss) - 1}; "
              f"second-half growth {slope:+.2f} MB per 100 dives; "
              f"{postdive.dives_completed} dives solved, rejected "
              f"{estimator.inputs.rejections.total} / {postdive.inputs.rejections.total}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
