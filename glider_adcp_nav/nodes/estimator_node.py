"""The onboard estimator: a thin rclpy shell around `SlidingWindowEstimator`.

Subscribes to the input topics of docs/topics.md and the post-dive node's
hand-over (`prior_profile` + `prior_handover`, paired by stamp: `prior.HandoverPairing`);
publishes the current profile (PointCloud2 + readable table),
odometry in the local ENU map frame, the estimated NavSatFix, the map `datum`
(latched NavSatFix, whenever the estimator's datum is set or changes), RViz markers and
/diagnostics. Topics, types and QoS come from `msg_adapters.TOPICS`.

Every input goes: adapter (message -> core type) -> reorder buffer (measurement-time
order across topics, `inputs.OrderedInputs`) -> worker thread: core call -> adapter
(core -> message) -> publish. Only the package's own errors are caught (counted by
reason in /diagnostics, logged throttled). The estimate is published after every ADCP
ensemble and GPS fix, and once more just before each GPS fix is taken (the estimate on
surfacing, carried to the fix time: `SlidingWindowEstimator.predict`). At each fix that
ends a dive (`mission.DiveEndDetector`, ``end_of_dive_depth_m``) the map datum moves to
that fix unless ``datum_*_deg`` fix it, and the new `datum` is published latched.
Output stamps are measurement times, so a replay with ``use_sim_time`` gives the same
messages as a live run. With ``checkpoint_path`` set the window state is
saved there atomically every ``checkpoint_period_s`` and, after a restart, resumed if the
first input belongs to the same dive (`checkpoint.Resume`); hand-overs go through
`check_handover` (anyone on the domain may publish one) and `hand_over`. Parameters:
`SlidingWindowConfig` under
``estimator.`` and `EstimatorNodeConfig` (config/estimator.yaml); service ``~/reset``
(std_srvs/Trigger) restarts the mission state.
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque
from dataclasses import asdict

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from ..errors import GliderAdcpNavError
from ..estimators import forecast
from ..estimators.mission import DiveEndDetector
from ..estimators.prior import Handover
from ..estimators.sliding_window import SlidingWindowConfig, SlidingWindowEstimator
from ..input_checks import Rejection
from . import checkpoint
from .inputs import InputNodeServices, OrderedInputs, SampleRejected
from .prior import HandoverPairing
from .runtime import declare_config, spin_node, topic_publisher, topic_subscription
from .settings import EstimatorNodeConfig

#: DiveRecord stream -> the estimator's method taking it
FEEDERS = {"ensembles": "add_ensemble", "attitudes": "add_attitude", "depths": "add_depth",
           "ttw": "add_ttw", "gps_fixes": "add_gps_fix"}
#: A depth sample older than this (s) at the estimate's time no longer vouches for the
#: depth to its stated error (depth samples come every 5-20 s under water) ...
DEPTH_FRESH_S = 60.0
#: ... beyond it the depth variance grows as a glider can move vertically (m/s): the
#: pressure stream lost under water must not leave a frozen depth looking certain.
MAX_VERTICAL_SPEED_M_S = 0.5
OUTPUTS = ("current_profile", "current_profile/table", "odometry", "fix", "datum",
           "markers", "/diagnostics")


class EstimatorNode(InputNodeServices, Node):
    """Sliding-window current profile and navigation estimate, live."""

    ROLE = "estimator"

    def __init__(self, **kwargs):
        super().__init__("estimator", **kwargs)
        from msg_adapters import ros

        self._ros = ros
        self.config = declare_config(self, EstimatorNodeConfig)
        self.estimator_config = declare_config(self, SlidingWindowConfig, "estimator.")
        if self.estimator_config.post_dive_surface_layer_std_m_s \
                != SlidingWindowConfig().post_dive_surface_layer_std_m_s:
            # navigate's hand-over smoother uses it; on the vehicle the post-dive node's
            # own setting does
            self.get_logger().warning(
                "estimator.post_dive_surface_layer_std_m_s is not used on the vehicle: the "
                "post-dive node makes the hand-over (its handover_surface_layer_std_m_s); "
                "offline, navigate uses it")
        self.resets = 0
        self._new_mission()
        # (wall s, worker-thread CPU s) per sample: wall minus CPU is the time the worker
        # waited for a core or the GIL (other processes, the executor thread).
        self.update_seconds: deque = deque(maxlen=1000)
        self.checkpoints_saved = 0
        self.checkpoint_failures = 0
        self.resumed = False
        self._resume = None
        self.checkpoint_unsaved_samples = 0  # taken since the last save: lost by a kill
        self._checkpoint_error: str | None = None  # the last save's failure, until one works
        self._checkpoint_requested = False
        if self.config.checkpoint_path:
            loaded, why = checkpoint.load(self.config.checkpoint_path, self.estimator_config)
            if loaded is None:
                self.get_logger().info(f"cold start: {why}")
            else:
                self._resume = checkpoint.Resume(loaded, self.config.checkpoint_resume_gap_s)
        self._pub = {topic: topic_publisher(self, topic) for topic in OUTPUTS}
        datum_set = not math.isnan(self.config.datum_latitude_deg)
        fallback = (self.config.datum_latitude_deg if datum_set
                    else self.config.pressure_latitude_deg)
        self.inputs = OrderedInputs(self, self._take, self.config,
                                    fallback_latitude_deg=fallback, worker=True)
        if self.config.checkpoint_path:
            self.create_timer(self.config.checkpoint_period_s, self._request_checkpoint,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        topic_subscription(self, "prior_profile", self._on_prior)
        topic_subscription(self, "prior_handover", self._on_handover)
        self.create_timer(0.2, self._expire_handovers,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._serve_mission()  # ~/reset: the datum is chosen again
        # Diagnostics follow the wall clock even with use_sim_time: a replay at R x would
        # otherwise publish them R times as often, and stop with the replay.
        self.create_timer(self.config.diagnostics_period_s, self.publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _new_mission(self) -> None:
        """Fresh estimator and counters of a mission segment (start-up and ~/reset)."""
        self.estimator = SlidingWindowEstimator(self.estimator_config)
        if not math.isnan(self.config.datum_latitude_deg):
            # Otherwise the estimator's datum is the first GPS fix it accepts.
            self.estimator.set_datum(self.config.datum_latitude_deg,
                                     self.config.datum_longitude_deg)
        self.estimate_failures: Counter = Counter()
        self.publish_failures: Counter = Counter()   # outputs an adapter refused
        self.publish_error: str | None = None        # the last publish's failure, until one works
        self.estimate_error: str | None = None
        self.priors_received = 0
        self.priors_late = 0
        self.handovers_received = 0
        self.handovers_redelivered = 0   # latched pairs this window had taken already
        self.priors_without_handover = 0
        self._pairing = HandoverPairing(self.config.handover_wait_s)
        self.cells_dropped = 0
        self.latest = None
        self.datum_deg: tuple[float, float] | None = None
        self._depths: deque = deque(maxlen=2)  # (time_s, depth_m): the depth rate
        self._dive_end = DiveEndDetector(self.config.end_of_dive_depth_m)
        self.datum_moves = 0
        self._last_publish_s = -math.inf
        self._last_profile_s = -math.inf
        self._resume = None  # a reset mission never resumes an older checkpoint

    # --- inputs -------------------------------------------------------------------------
    def _take(self, stream: str, sample) -> None:
        """One time-ordered sample: core call, then outputs (errors counted by inputs)."""
        started, started_cpu = time.perf_counter(), time.thread_time()
        self._decide_resume(sample.time_s)
        try:
            if stream == "gps_fixes":
                # The estimate from the data before the fix, carried to its time by the
                # window's model (drifting at the surface), published first: what the
                # glider believed on surfacing (the surfacing error of `navigate`).
                self._update_outputs(sample.time_s, force=True, predict=True)
            outcome = getattr(self.estimator, FEEDERS[stream])(sample)
            if not outcome.accepted:
                raise SampleRejected(outcome.reason.value, outcome.detail)
            if self._dive_end.observe(stream, sample) and self._redatum_each_dive:
                # The map frame follows the glider: each dive in the tangent plane of
                # its pre-dive fix (docs/method.md §6, "Datum"); published latched next.
                self.estimator.move_datum(sample.latitude_deg, sample.longitude_deg)
                self.datum_moves += 1
            self.cells_dropped += outcome.cells_dropped
            if stream == "depths":
                self._depths.append((sample.time_s, sample.depth_m))
            if stream in ("ensembles", "gps_fixes"):
                self._update_outputs(sample.time_s, force=stream == "gps_fixes")
        finally:
            # Update time: the core call plus the solve and the outputs it triggers.
            self.update_seconds.append((time.perf_counter() - started,
                                        time.thread_time() - started_cpu))
            if self.config.checkpoint_path:
                self.checkpoint_unsaved_samples += 1

    @property
    def _redatum_each_dive(self) -> bool:
        """A datum set by parameter fixes the map frame for the mission."""
        return math.isnan(self.config.datum_latitude_deg)

    def _decide_resume(self, first_time_s: float) -> None:
        """Worker thread, first input after the start (a sample or a hand-over; later
        ones find nothing pending): resume the saved window if it is the same dive, else
        start cold (the file is overwritten by the next save)."""
        if self._resume is None:
            return
        ok, note = self._resume.decide(first_time_s)
        if ok:
            self.estimator = self._resume.estimator
            self.resumed = True
        self._resume = None
        self.get_logger().info(f"checkpoint: {note}" if ok else f"cold start: {note}")

    def _request_checkpoint(self) -> None:
        """Timer (every checkpoint_period_s, wall): save in the worker, in order with the
        samples, if any was taken since the last save. A timer rather than a check per
        sample, so the state after a burst of inputs (an idle flush) is saved too."""
        if self.checkpoint_unsaved_samples and not self._checkpoint_requested:
            self._checkpoint_requested = True
            self.inputs.submit(self._save_checkpoint)

    def _save_checkpoint(self) -> None:
        self._checkpoint_requested = False
        unsaved = self.checkpoint_unsaved_samples
        try:
            checkpoint.save(self.estimator, self.config.checkpoint_path)
        except OSError as exc:
            self.checkpoint_failures += 1
            self._checkpoint_error = str(exc)
            self.get_logger().warning(f"checkpoint not saved: {exc}",
                                      throttle_duration_sec=60.0)
            return
        self._checkpoint_error = None
        self.checkpoints_saved += 1
        self.checkpoint_unsaved_samples -= unsaved

    def _on_prior(self, msg) -> None:
        profile = self._decoded("prior_profile", msg, lambda m: self._ros.profile_from_cloud(
            m, frame_id=self.config.map_frame))
        scalars = None if profile is None else self._pairing.add_profile(profile,
                                                                         time.monotonic())
        if scalars is not None:
            self._submit_prior(profile, scalars)

    def _on_handover(self, msg) -> None:
        scalars = self._decoded("prior_handover", msg, self._ros.handover_from_msg)
        profile = None if scalars is None else self._pairing.add_scalars(scalars,
                                                                         time.monotonic())
        if profile is not None:
            self._submit_prior(profile, scalars)

    def _decoded(self, topic: str, msg, decode):
        """One half of a hand-over decoded, or None (malformed or future: counted)."""
        try:
            value = decode(msg)
        except GliderAdcpNavError as exc:
            self.inputs.reject(topic, exc)
            return None
        return None if self.inputs.rejected_as_future(topic, value.time_s) else value

    def _expire_handovers(self) -> None:
        """Timer: a profile whose scalars did not come goes on alone (the old behaviour);
        scalars whose profile did not come are dropped; both logged and counted."""
        profiles, lone = self._pairing.expired(time.monotonic())
        for scalars in lone:
            self.inputs.reject("prior_handover", SampleRejected(
                "no_profile", f"no prior_profile stamped {scalars.time_s:.3f} s"))
            self.get_logger().warning(f"hand-over scalars at {scalars.time_s:.0f} s without "
                                      "their prior_profile: dropped")
        for profile in profiles:
            self.priors_without_handover += 1
            self.get_logger().warning(
                f"prior profile at {profile.time_s:.0f} s without its prior_handover: the "
                "window keeps its own TTW scale and surface layer")
            self._submit_prior(profile, None)

    def _submit_prior(self, profile, scalars) -> None:
        # Applied in measurement-time order: after the surfacing fix the post-dive node
        # solved for (the prior's time), before anything later.
        if not self.inputs.submit_at(profile.time_s,
                                     lambda: self._set_prior(profile, scalars)):
            self.priors_late += 1

    def _set_prior(self, profile, scalars=None) -> None:
        """Worker thread, in order with the samples: the next dive starts from the
        hand-over (`scalars` None: the profile alone), if it passes the checks (stamped
        at a fix this window took, agreeing with the recent priors, plausible scalars:
        `check_handover`; anyone on the domain can publish one). A rejected hand-over
        is rejected whole."""
        # A latched pair re-delivered to a restarted node, which the saved window took
        # already: counted, not taken again, and the first sample decides the resume by
        # checkpoint_resume_gap_s (its stamp says nothing: a restart an hour into the
        # next dive gets the previous surfacing's pair; and a cold window would refuse
        # it, stamped at a fix it never took). A new pair (the node restarted at the
        # surface before it came) decides the resume by its stamp, the saved fixes'.
        window = self.estimator if self._resume is None else self._resume.estimator
        if window.levels.holds(profile):   # re-delivered: taken already
            self.handovers_redelivered += 1
            return
        self._decide_resume(profile.time_s)
        handover = None if scalars is None else scalars.with_profile(profile)
        verdict = (self.estimator.check_prior_profile(profile) if handover is None
                   else self.estimator.check_handover(handover))
        if verdict.reason is not None:
            topic = "prior_handover" if verdict.reason is Rejection.HANDOVER_IMPLAUSIBLE \
                else "prior_profile"
            self.inputs.reject(topic, SampleRejected(verdict.reason.value, verdict.detail))
            return
        try:  # (a profile alone is a hand-over that keeps the window's a and w)
            self.estimator.hand_over(Handover(profile) if handover is None else handover)
        except GliderAdcpNavError as exc:
            self.inputs.reject("prior_profile", exc)
            return
        self.priors_received += 1
        self.handovers_received += handover is not None
        if self.config.checkpoint_path:  # saved by the next checkpoint, samples or not
            self.checkpoint_unsaved_samples += 1
        scale = "" if handover is None or handover.ttw_scale is None else \
            f", TTW scale {handover.ttw_scale:.3f}"
        layer = "" if handover is None or handover.surface_layer is None else \
            f", surface layer {handover.surface_layer:.3f} m/s"
        self.get_logger().info(f"prior profile set ({profile.n_bins} bins, "
                               f"{profile.time_s:.0f} s{scale}{layer})")

    def destroy_node(self):
        self.inputs.close()
        return super().destroy_node()

    # --- outputs ------------------------------------------------------------------------
    def _update_outputs(self, time_s: float, force: bool = False,
                        predict: bool = False) -> None:
        if not force and time_s - self._last_publish_s < self.config.publish_period_s:
            return
        try:
            estimate = self.estimator.predict(time_s) if predict else self.estimator.estimate()
        except GliderAdcpNavError as exc:
            self.estimate_failures[type(exc).__name__] += 1
            self.estimate_error = str(exc)
            self.get_logger().warning(f"no estimate: {exc}", throttle_duration_sec=10.0)
            return
        self.estimate_error = None
        if self.latest is not None and estimate.state.time_s == self.latest.state.time_s \
                and not force:
            return
        self.latest = estimate
        self._last_publish_s = time_s
        with_profile = force or time_s - self._last_profile_s >= self.config.profile_period_s
        if with_profile:
            self._last_profile_s = time_s
        try:
            self.publish_estimate(estimate, with_profile=with_profile)
            self.publish_error = None
        except GliderAdcpNavError as exc:
            # The input that triggered it was taken: count the output that failed, not
            # a rejection of the input.
            self.publish_failures[type(exc).__name__] += 1
            self.publish_error = str(exc)
            self.get_logger().error(f"outputs not published: {exc}",
                                    throttle_duration_sec=10.0)

    def _depth_rate(self) -> tuple[float, float]:
        """(up velocity m/s, variance (m/s)^2) from the last two depth samples; NaN
        variance (unknown) before there are two."""
        if len(self._depths) < 2:
            return 0.0, math.nan
        (t0, z0), (t1, z1) = self._depths
        var = 2.0 * self._depth_variance() / (t1 - t0) ** 2
        return -(z1 - z0) / (t1 - t0), var

    def _depth_variance(self, time_s: float | None = None) -> float:
        """The depth's variance (m^2): the pressure message's own (or the default), grown
        with the last depth sample's age at `time_s` beyond DEPTH_FRESH_S while that
        sample was under water (at the surface a Seaglider takes none until it dives, and
        floats at the surface meanwhile)."""
        stated = self.inputs.depth_variance_m2
        var = stated if math.isfinite(stated) else self.config.default_depth_std_m ** 2
        if time_s is not None and self._depths:
            last_s, last_m = self._depths[-1]
            if last_m > self.config.submerged_depth_m:
                var += (MAX_VERTICAL_SPEED_M_S * max(time_s - last_s - DEPTH_FRESH_S,
                                                     0.0)) ** 2
        return var

    def _attitude_covariance(self) -> np.ndarray:
        """The Imu's orientation covariance (rad^2), with `default_attitude_std_rad` on
        each axis whose variance it leaves 0 ("not stated", docs/topics.md) or on all
        three when it states none: an output never carries 0 on a diagonal (the
        odometry adapter refuses it, and every output stopped on such an Imu)."""
        default = self.config.default_attitude_std_rad ** 2
        cov = self.inputs.attitude_covariance
        if cov is None:
            return np.eye(3) * default
        unstated = np.flatnonzero(np.diag(cov) == 0.0)
        if unstated.size:
            cov = np.array(cov, dtype=float)
            cov[unstated, :] = cov[:, unstated] = 0.0
            cov[unstated, unstated] = default
        return cov

    def publish_estimate(self, estimate, with_profile: bool = True) -> None:
        ros, config = self._ros, self.config
        frame = config.map_frame
        state = estimate.state
        depth_var = self._depth_variance(state.time_s)
        attitude_cov = self._attitude_covariance()
        up, up_var = self._depth_rate()
        self._publish_datum(state)
        # Odometry first: it is what a controller waits for; the profile can follow.
        self._pub["odometry"].publish(ros.state_to_odometry(
            state, frame_id=frame, child_frame_id=config.base_frame,
            depth_variance_m2=depth_var, attitude_covariance=attitude_cov,
            velocity_up_m_s=up, velocity_up_variance=up_var))
        # Before any GPS fix: status NO_FIX and an unknown (huge) variance (the adapter).
        self._pub["fix"].publish(ros.state_to_navsatfix(state, frame_id=config.fix_frame,
                                                        depth_variance_m2=depth_var))
        if not with_profile:
            return
        # (The profile, its table and markers cost more to build than the odometry.)
        self._pub["current_profile"].publish(ros.profile_to_cloud(estimate.profile,
                                                                  frame_id=frame))
        self._pub["current_profile/table"].publish(ros.profile_to_table(estimate.profile))
        self._pub["markers"].publish(ros.profile_markers(estimate.profile, state,
                                                         frame_id=frame))

    def _publish_datum(self, state) -> None:
        """Latched `datum`: the origin the estimate's map coordinates refer to, once per
        mission segment (and again whenever the core changes it)."""
        datum = (state.datum_latitude_deg, state.datum_longitude_deg)
        if not all(math.isfinite(v) for v in datum) or datum == self.datum_deg:
            return
        self.datum_deg = datum
        self._pub["datum"].publish(self._ros.datum_to_navsatfix(
            state.time_s, *datum, frame_id=self.config.map_frame))
        self.get_logger().info(f"map datum {datum[0]:.6f}, {datum[1]:.6f}")

    # --- diagnostics --------------------------------------------------------------------
    def diagnostics_values(self) -> dict:
        values = self.inputs.diagnostics_values()
        values["priors_received"] = self.priors_received
        values["priors_after_later_samples"] = self.priors_late
        values["handovers_received"] = self.handovers_received
        values["handovers_redelivered"] = self.handovers_redelivered
        values["priors_without_handover"] = self.priors_without_handover
        values["resets"] = self.resets
        values["datum_moves"] = self.datum_moves
        values.update({f"estimate_failed.{k}": n for k, n in self.estimate_failures.items()})
        values.update({f"publish_failed.{k}": n for k, n in self.publish_failures.items()})
        if self.update_seconds:
            upd = np.array(tuple(self.update_seconds)) * 1e3  # tuple(): one atomic copy
            for key, column in (("update_ms", upd[:, 0]), ("update_cpu_ms", upd[:, 1])):
                values[f"{key}.p50"] = float(np.percentile(column, 50))
                values[f"{key}.p99"] = float(np.percentile(column, 99))
                values[f"{key}.max"] = float(column.max())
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
        if self.datum_deg is not None:
            values["datum.latitude_deg"], values["datum.longitude_deg"] = self.datum_deg
        values.update(forecast.level_model_values(
            self.estimator.levels, self.estimator.last_forecast, self.estimator.config,
            None if est is None else est.state.time_s))
        values["adcp_cells_dropped"] = self.cells_dropped
        values.update({f"window_rollbacks.{k}": n for k, n in self.estimator.rollbacks.items()})
        values.update({f"window_restarts.{k}": n for k, n in self.estimator.restarts.items()})
        values["checkpoints_saved"] = self.checkpoints_saved
        values["checkpoint_unsaved_samples"] = self.checkpoint_unsaved_samples
        values["checkpoint_failures"] = self.checkpoint_failures
        values["resumed_from_checkpoint"] = int(self.resumed)
        return values

    def diagnostics_level(self) -> tuple[int, str]:
        """(level, message): ERROR when the latest estimate failed (after a first one) or
        the inputs are stale while submerged; WARN on a high rejection rate, before the
        first estimate and before the first GPS fix; else OK."""
        failure = warning = None
        if self.latest is None:
            warning = "no estimate yet" + (f": {self.estimate_error}"
                                           if self.estimate_error else "")
        elif self.estimate_error:
            failure = f"estimate failed: {self.estimate_error}"
        elif self.publish_error:
            failure = f"outputs not published: {self.publish_error}"
        elif not self.latest.state.position_anchored:
            warning = "no GPS fix yet: position not anchored"
        if self._checkpoint_error is not None:  # a restart would lose the dive
            saving = (f"checkpoints not saved ({self.checkpoint_unsaved_samples} samples "
                      f"unsaved): {self._checkpoint_error}")
            warning = saving if warning is None else f"{warning}; {saving}"
        total = self.inputs.rejections.total
        return self.inputs.health.status(
            failure, warning, ok=f"{total} input(s) rejected" if total else "ok")

    def publish_diagnostics(self) -> None:
        level, message = self.diagnostics_level()
        stamp_s = self.latest.state.time_s if self.latest is not None else None
        name = f"{self.get_fully_qualified_name()}: sliding window"
        self._pub["/diagnostics"].publish(self._ros.diagnostics_to_msg(
            name, level, message, self.diagnostics_values(), stamp_s,
            hardware_id=self.get_namespace()))


def main(args=None) -> int:
    # One BLAS thread: the window's products are small; OpenBLAS's default threads
    # contend with the executor thread and the other nodes for the cores, which made the
    # update p99 15-34 ms under a fast replay (bench/bench_replay.py).
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        return spin_node(EstimatorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
