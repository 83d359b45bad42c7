"""The post-dive node: at each surfacing, the whole-dive solutions and the next prior.

It buffers the inputs of the current dive (time-ordered through `ReorderBuffer`). The
dive ends at the first GPS fix taken after the glider was deeper than
``end_of_dive_depth_m``; the node then builds the dive's `DiveRecord` (from the
previous surfacing fix, the pre-dive fix, up to and including this fix), runs
`solve_two_profile_inverse` and `solve_state_space` on it and publishes

- ``dive/profiles`` (+ ``dive/profiles/table``): descent and ascent profiles of the
  two-profile inverse (latched),
- ``dive/path``: the state-space smoother's track (latched),
- ``prior_profile`` (latched, TRANSIENT_LOCAL): the profile handed to the estimator
  node as the next dive's prior (label "prior").

The surfacing fix and any later samples start the next dive's buffer. Stamps are
measurement times (the post-dive fix). Rejections and solver failures are counted by
reason in /diagnostics.
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque
from concurrent.futures import ThreadPoolExecutor

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Float64MultiArray

from ..dive import DiveRecord
from ..errors import GliderAdcpNavError
from ..estimators.inverse import InverseConfig
from ..estimators.mission import DiveEndDetector, solve_post_dive
from ..estimators.statespace import StateSpaceConfig
from .inputs import INPUTS, OrderedInputs
from .runtime import LATCHED_QOS, OUTPUT_QOS, declare_config, spin_node
from .settings import PostDiveNodeConfig


class DiveBufferFull(GliderAdcpNavError):
    """The dive buffer is full: a sample was refused (counted, never a crash)."""

    reason = "dive_buffer_full"


class DiveBuffer:
    """The samples of the dive in progress, by stream (bounded by `max_samples`)."""

    def __init__(self, max_samples: int):
        self.max_samples = max_samples
        self.clear()

    def clear(self):
        self.streams = {stream: [] for _cls, stream in INPUTS.values()}
        self.size = 0

    def add(self, stream: str, sample) -> bool:
        if self.size >= self.max_samples:
            return False
        self.streams[stream].append(sample)
        self.size += 1
        return True

    def record(self, metadata) -> tuple[DiveRecord, Counter]:
        return DiveRecord.from_unsorted(metadata=metadata, **self.streams)


class PostDiveNode(Node):
    """Whole-dive inverse and smoother at each surfacing; prior for the next dive."""

    def __init__(self, **kwargs):
        super().__init__("postdive", **kwargs)
        from msg_adapters import ros

        self._ros = ros
        self.config = declare_config(self, PostDiveNodeConfig)
        self.inverse_config = declare_config(self, InverseConfig, "inverse.")
        self.statespace_config = declare_config(self, StateSpaceConfig, "statespace.")
        self.failures: Counter = Counter()
        self.dives_submitted = 0
        self.dives_completed = 0
        self.last_solve_seconds = math.nan
        self.prior = None
        # The whole-dive solves take seconds: a worker thread runs them so the inputs of
        # the next dive keep flowing in order (a stalled executor would hand them over in
        # bursts, topic by topic, beyond the reorder window).
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="postdive-solve")
        self._solutions: deque = deque()
        self._handover = None
        self._dive_end = DiveEndDetector(self.config.end_of_dive_depth_m)
        self.map_datum_deg = None
        if not math.isnan(self.config.datum_latitude_deg):
            self.map_datum_deg = (self.config.datum_latitude_deg, self.config.datum_longitude_deg)
        self._buffer = DiveBuffer(self.config.max_samples_per_dive)

        self._pub_profiles = self.create_publisher(PointCloud2, "dive/profiles", LATCHED_QOS)
        self._pub_table = self.create_publisher(Float64MultiArray, "dive/profiles/table",
                                                LATCHED_QOS)
        self._pub_path = self.create_publisher(Path, "dive/path", LATCHED_QOS)
        self._pub_prior = self.create_publisher(PointCloud2, "prior_profile", LATCHED_QOS)
        self._pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", OUTPUT_QOS)
        self.inputs = OrderedInputs(self, self._take, reorder_window_s=self.config.reorder_window_s,
                                    idle_flush_s=self.config.idle_flush_s,
                                    fallback_latitude_deg=self.config.pressure_latitude_deg)
        # Diagnostics follow the wall clock even with use_sim_time: a replay at R x would
        # otherwise publish them R times as often, and stop with the replay.
        self.create_timer(self.config.diagnostics_period_s, self.publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.create_timer(0.05, self._publish_solutions,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    # --- inputs -------------------------------------------------------------------------
    def _take(self, stream: str, sample) -> None:
        if stream == "gps_fixes" and self.map_datum_deg is None:
            self.map_datum_deg = (sample.latitude_deg, sample.longitude_deg)
        if not self._buffer.add(stream, sample):
            raise DiveBufferFull(f"more than {self._buffer.max_samples} samples in one dive "
                                 "(no surfacing fix?)")
        if self._dive_end.observe(stream, sample):
            self._end_of_dive(sample)

    # --- end of dive --------------------------------------------------------------------
    def _end_of_dive(self, fix) -> None:
        """Hand the dive to the solver thread; the next dive starts buffering at once."""
        metadata = {"source": "postdive_node", "dive_index": str(self.dives_submitted)}
        try:
            record, removed = self._buffer.record(metadata)
        except GliderAdcpNavError as exc:
            self.failures[type(exc).__name__] += 1
            self.get_logger().error(f"dive {self.dives_submitted} not solved: {exc}")
        else:
            for reason, n in removed.items():
                self.inputs.rejections.add(f"dive:{reason}", n)
            self._solutions.append(self._pool.submit(self._solve, record, fix))
        self.dives_submitted += 1
        # The surfacing fix is the next dive's pre-dive fix.
        self._buffer.clear()
        self._buffer.add("gps_fixes", fix)

    def _solve(self, record: DiveRecord, fix):
        """Solver thread: both solutions and the next prior (no ROS calls here). One
        worker, so dives are solved in order and each gets the previous dive's prior."""
        started = time.perf_counter()
        result = solve_post_dive(record, fix, self.inverse_config, self.statespace_config,
                                 self._handover, self.config.prior_method)
        self._handover = result.handover
        return (record, fix, result.inverse, result.statespace, result.handover.profile,
                time.perf_counter() - started)

    def _publish_solutions(self) -> None:
        """Executor thread: publish every finished solution, in dive order."""
        while self._solutions and self._solutions[0].done():
            future = self._solutions.popleft()
            self.dives_completed += 1
            try:
                record, fix, inverse, statespace, prior, seconds = future.result()
            except GliderAdcpNavError as exc:
                self.failures[type(exc).__name__] += 1
                self.get_logger().error(f"post-dive solution failed: {exc}")
                continue
            self.last_solve_seconds = seconds
            self._publish(record, fix, inverse, statespace, prior)

    def _publish(self, record, fix, inverse, statespace, prior) -> None:
        ros = self._ros
        frame = self.config.map_frame
        self._pub_profiles.publish(ros.profiles_to_cloud(inverse.profiles, frame_id=frame))
        self._pub_table.publish(ros.profiles_to_table(inverse.profiles))
        self._pub_path.publish(ros.track_to_path(
            statespace.track, statespace.datum_latitude_deg, statespace.datum_longitude_deg,
            map_datum_deg=self.map_datum_deg, frame_id=frame))
        self.prior = prior
        self._pub_prior.publish(ros.profile_to_cloud(prior, frame_id=frame))
        self.get_logger().info(
            f"dive {self.dives_completed - 1} ended at {fix.time_s:.0f} s: {record.describe()}; "
            f"TTW scale {statespace.ttw_scale:.3f}, solved in {self.last_solve_seconds:.2f} s")

    def destroy_node(self):
        self._pool.shutdown(wait=False, cancel_futures=True)
        return super().destroy_node()

    # --- diagnostics --------------------------------------------------------------------
    def diagnostics_values(self) -> dict:
        values = self.inputs.diagnostics_values()
        values.update({f"failed.{k}": n for k, n in sorted(self.failures.items())})
        values["dives_completed"] = self.dives_completed
        values["dives_solving"] = len(self._solutions)
        values["dive_buffer.samples"] = self._buffer.size
        values["last_solve_seconds"] = self.last_solve_seconds
        return values

    def publish_diagnostics(self) -> None:
        level = DiagnosticStatus.ERROR if self.failures else DiagnosticStatus.OK
        message = (f"{sum(self.failures.values())} post-dive solution(s) failed"
                   if self.failures else f"{self.dives_completed} dive(s) processed")
        name = f"{self.get_fully_qualified_name()}: post-dive"
        self._pub_diag.publish(self._ros.diagnostics_to_msg(name, level, message,
                                                            self.diagnostics_values(), None))


def main(args=None) -> int:
    return spin_node(PostDiveNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
