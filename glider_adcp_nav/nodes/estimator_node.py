"""The onboard estimator: a thin rclpy shell around `SlidingWindowEstimator`.

Subscribes to the input topics of docs/topics.md (ADCP ensemble, attitude, pressure,
TTW velocity, GPS fix) and the post-dive node's `prior_profile`; publishes the current
profile (PointCloud2 + readable table), odometry in the local ENU `map` frame, the
estimated NavSatFix, RViz markers and /diagnostics.

Every input goes: adapter (message -> core type) -> reorder buffer (measurement-time
order across topics, `inputs.OrderedInputs`) -> worker thread: core call -> adapter
(core -> message) -> publish. Only the package's own errors are caught (counted by
reason in /diagnostics, logged throttled); anything else is a bug and surfaces. The
estimate is published after every ADCP ensemble and GPS fix, and once more just before
each GPS fix is taken (the estimate on surfacing, made from the data before the fix).
The prior profile from postdive_node is applied in measurement-time order, after the
fix that ended the dive.
Output stamps are measurement times, so a replay with ``use_sim_time`` gives the same
messages as a live run. With ``checkpoint_path`` set the window state is saved there
atomically every ``checkpoint_period_s`` and, after a restart, resumed if the first input
belongs to the same dive (`checkpoint.Resume`); priors go through
`check_prior_profile` (anyone on the domain may publish one). Parameters: the fields of `SlidingWindowConfig` under
``estimator.`` and those of `EstimatorNodeConfig` (see config/estimator.yaml).
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque
from dataclasses import asdict

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import NavSatFix, PointCloud2
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from ..errors import GliderAdcpNavError
from . import checkpoint
from ..estimators.sliding_window import SlidingWindowConfig, SlidingWindowEstimator
from .inputs import OrderedInputs, SampleRejected
from .runtime import LATCHED_QOS, OUTPUT_QOS, declare_config, spin_node
from .settings import EstimatorNodeConfig


class EstimatorNode(Node):
    """Sliding-window current profile and navigation estimate, live."""

    def __init__(self, **kwargs):
        super().__init__("estimator", **kwargs)
        from msg_adapters import ros

        self._ros = ros
        self.config = declare_config(self, EstimatorNodeConfig)
        self.estimator_config = declare_config(self, SlidingWindowConfig, "estimator.")
        self.estimator = SlidingWindowEstimator(self.estimator_config)
        datum_set = not math.isnan(self.config.datum_latitude_deg)
        if datum_set:
            # Otherwise the estimator's datum is the first GPS fix it accepts.
            self.estimator.set_datum(self.config.datum_latitude_deg,
                                     self.config.datum_longitude_deg)
        self.estimate_failures: Counter = Counter()
        self.priors_received = 0
        self.priors_late = 0
        self.cells_dropped = 0
        self.update_seconds: deque = deque(maxlen=1000)
        self.latest = None
        self._last_publish_s = -math.inf
        self.checkpoints_saved = 0
        self.checkpoint_failures = 0
        self.resumed = False
        self._resume = None
        self._last_checkpoint = time.monotonic()
        if self.config.checkpoint_path:
            loaded, why = checkpoint.load(self.config.checkpoint_path, self.estimator_config)
            if loaded is None:
                self.get_logger().info(f"cold start: {why}")
            else:
                self._resume = checkpoint.Resume(loaded, self.config.checkpoint_resume_gap_s)

        self._pub_profile = self.create_publisher(PointCloud2, "current_profile", OUTPUT_QOS)
        self._pub_table = self.create_publisher(Float64MultiArray, "current_profile/table",
                                                OUTPUT_QOS)
        self._pub_odom = self.create_publisher(Odometry, "odometry", OUTPUT_QOS)
        self._pub_fix = self.create_publisher(NavSatFix, "fix", OUTPUT_QOS)
        self._pub_markers = self.create_publisher(MarkerArray, "markers", OUTPUT_QOS)
        self._pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", OUTPUT_QOS)
        self._feeders = {  # method names: a resumed estimator replaces self.estimator
            "ensembles": "add_ensemble",
            "attitudes": "add_attitude",
            "depths": "add_depth",
            "ttw": "add_ttw",
            "gps_fixes": "add_gps_fix",
        }
        fallback = (self.config.datum_latitude_deg if datum_set
                    else self.config.pressure_latitude_deg)
        self.inputs = OrderedInputs(self, self._take, reorder_window_s=self.config.reorder_window_s,
                                    idle_flush_s=self.config.idle_flush_s,
                                    fallback_latitude_deg=fallback,
                                    future_tolerance_s=self.config.future_tolerance_s,
                                    worker=True)
        self.create_subscription(PointCloud2, "prior_profile", self._on_prior, LATCHED_QOS)
        # Diagnostics follow the wall clock even with use_sim_time: a replay at R x would
        # otherwise publish them R times as often, and stop with the replay.
        self.create_timer(self.config.diagnostics_period_s, self.publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    # --- inputs -------------------------------------------------------------------------
    def _take(self, stream: str, sample) -> None:
        """One time-ordered sample: core call, then outputs (errors counted by inputs)."""
        started = time.perf_counter()
        if self._resume is not None:
            self._decide_resume(sample.time_s)
        try:
            if stream == "gps_fixes":
                # The estimate made from the data before the fix, published first: what
                # the glider believed on surfacing (the surfacing error).
                self._update_outputs(sample.time_s, force=True)
            outcome = getattr(self.estimator, self._feeders[stream])(sample)
            if not outcome.accepted:
                raise SampleRejected(outcome.reason.value, outcome.detail)
            self.cells_dropped += outcome.cells_dropped
            if stream in ("ensembles", "gps_fixes"):
                self._update_outputs(sample.time_s, force=stream == "gps_fixes")
        finally:
            # Update time: the core call plus the solve and the outputs it triggers.
            self.update_seconds.append(time.perf_counter() - started)
            self._maybe_checkpoint()

    def _decide_resume(self, first_time_s: float) -> None:
        """Worker thread, first input after the start: resume the saved window if it is
        the same dive, else start cold (the file is overwritten by the next save)."""
        ok, note = self._resume.decide(first_time_s)
        if ok:
            self.estimator = self._resume.estimator
            self.resumed = True
        self._resume = None
        self.get_logger().info(f"checkpoint: {note}" if ok else f"cold start: {note}")

    def _maybe_checkpoint(self) -> None:
        if not self.config.checkpoint_path or \
                time.monotonic() - self._last_checkpoint < self.config.checkpoint_period_s:
            return
        self._last_checkpoint = time.monotonic()
        try:
            checkpoint.save(self.estimator, self.config.checkpoint_path)
        except OSError as exc:
            self.checkpoint_failures += 1
            self.get_logger().warning(f"checkpoint not saved: {exc}",
                                      throttle_duration_sec=60.0)
            return
        self.checkpoints_saved += 1

    def _on_prior(self, msg) -> None:
        try:
            profile = self._ros.profile_from_cloud(msg)
        except GliderAdcpNavError as exc:
            self.inputs.reject("prior_profile", exc)
            return
        if self.inputs.rejected_as_future("prior_profile", profile.time_s):
            return
        # Applied in measurement-time order: after the surfacing fix the post-dive node
        # solved for (the prior's time), before anything later.
        if not self.inputs.submit_at(profile.time_s, lambda: self._set_prior(profile)):
            self.priors_late += 1

    def _set_prior(self, profile) -> None:
        """Worker thread, in order with the samples: the next dive starts from it, if it
        passes the checks (stamped at a fix this window took, agreeing with the recent
        priors: `check_prior_profile`; anyone on the domain can publish one)."""
        verdict = self.estimator.check_prior_profile(profile)
        if verdict.reason is not None:
            self.inputs.reject("prior_profile", SampleRejected(verdict.reason.value,
                                                               verdict.detail))
            return
        try:
            self.estimator.set_prior_profile(profile)
        except GliderAdcpNavError as exc:
            self.inputs.reject("prior_profile", exc)
            return
        self.priors_received += 1
        self.get_logger().info(f"prior profile set ({profile.n_bins} bins, "
                               f"{profile.time_s:.0f} s)")

    def destroy_node(self):
        self.inputs.close()
        return super().destroy_node()

    # --- outputs ------------------------------------------------------------------------
    def _update_outputs(self, time_s: float, force: bool = False) -> None:
        if not force and time_s - self._last_publish_s < self.config.publish_period_s:
            return
        try:
            estimate = self.estimator.estimate()
        except GliderAdcpNavError as exc:
            self.estimate_failures[type(exc).__name__] += 1
            self.get_logger().warning(f"no estimate yet: {exc}", throttle_duration_sec=10.0)
            return
        if self.latest is not None and estimate.state.time_s == self.latest.state.time_s \
                and not force:
            return
        self.latest = estimate
        self._last_publish_s = time_s
        self.publish_estimate(estimate)

    def publish_estimate(self, estimate) -> None:
        ros = self._ros
        frame = self.config.map_frame
        state = estimate.state
        self._pub_profile.publish(ros.profile_to_cloud(estimate.profile, frame_id=frame))
        self._pub_table.publish(ros.profile_to_table(estimate.profile))
        self._pub_odom.publish(ros.state_to_odometry(state, frame_id=frame,
                                                     child_frame_id=self.config.base_frame))
        # Before any GPS fix: status NO_FIX, NaN position, unknown covariance (the adapter).
        self._pub_fix.publish(ros.state_to_navsatfix(state, frame_id=self.config.base_frame))
        self._pub_markers.publish(ros.profile_markers(estimate.profile, state, frame_id=frame))

    def diagnostics_values(self) -> dict:
        values = self.inputs.diagnostics_values()
        values["priors_received"] = self.priors_received
        values["priors_after_later_samples"] = self.priors_late
        values.update({f"estimate_failed.{k}": n for k, n in self.estimate_failures.items()})
        if self.update_seconds:
            upd = np.array(tuple(self.update_seconds))  # tuple(): one atomic copy
            values["update_ms.p50"] = float(np.percentile(upd, 50) * 1e3)
            values["update_ms.p99"] = float(np.percentile(upd, 99) * 1e3)
            values["update_ms.max"] = float(upd.max() * 1e3)
        est = self.latest
        if est is not None:
            values["estimate.time_s"] = est.state.time_s
            values["estimate.position_anchored"] = int(est.state.position_anchored)
            values["estimate.ttw_scale"] = float(est.ttw_scale)
            values["estimate.update_seconds"] = float(est.update_seconds)
            values["estimate.ttw_scale_std"] = float(est.ttw_scale_std)
            values["estimate.window_states"] = est.n_states
            for key, value in asdict(est.innovation_stats).items():
                values[f"innovation.{key}"] = value
        values["adcp_cells_dropped"] = self.cells_dropped
        values.update({f"window_rollbacks.{k}": n for k, n in self.estimator.rollbacks.items()})
        values.update({f"window_restarts.{k}": n for k, n in self.estimator.restarts.items()})
        values["checkpoints_saved"] = self.checkpoints_saved
        values["checkpoint_failures"] = self.checkpoint_failures
        values["resumed_from_checkpoint"] = int(self.resumed)
        return values

    def publish_diagnostics(self) -> None:
        values = self.diagnostics_values()
        if self.latest is None:
            level, message = DiagnosticStatus.WARN, "no estimate yet"
        elif not self.latest.state.position_anchored:
            level, message = DiagnosticStatus.WARN, "no GPS fix yet: position not anchored"
        elif self.inputs.rejections.total:
            level, message = (DiagnosticStatus.OK,
                              f"{self.inputs.rejections.total} input(s) rejected")
        else:
            level, message = DiagnosticStatus.OK, "ok"
        stamp_s = self.latest.state.time_s if self.latest is not None else None
        name = f"{self.get_fully_qualified_name()}: sliding window"
        self._pub_diag.publish(self._ros.diagnostics_to_msg(name, level, message, values,
                                                            stamp_s))


def main(args=None) -> int:
    # One BLAS thread: the window's products are small; OpenBLAS's default threads
    # contend with the executor thread and the other nodes for the cores, which made the
    # update p99 15-34 ms under a fast replay (bench/bench_replay.py).
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        return spin_node(EstimatorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
