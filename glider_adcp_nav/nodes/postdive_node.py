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
  node as the next dive's prior (label "prior"),
- ``prior_handover`` (latched): the rest of the same hand-over (TTW scale, surface
  layer, their stds, short-dive flag), stamped with the profile's time.

The surfacing fix and any later samples start the next dive's buffer. Stamps are
measurement times (the post-dive fix). The path is in the map frame of the estimator's
latched `datum` (the one in effect before the dive ended), else the
``datum_*_deg`` parameters, else this node's first GPS fix. Rejections and solver
failures are counted by reason in /diagnostics, whose level follows the latest dive
(ERROR after a failed solution, OK again after the next good one). Services:
``~/reset`` (std_srvs/Trigger: a new mission segment) and ``~/resolve_last_dive``
(solve the last dive again with its original prior and publish it again).

Samples pass the estimator's plausibility checks (`input_checks.InputGate`: GPS fixes
only at the surface, depth spikes, implausible fixes; the limits under ``checks.``)
before they are buffered. A dive whose solution is not trustworthy
(`input_checks.untrustworthy_solution`: a NaN profile, a bad status) is counted as failed
and publishes nothing, so it never becomes the next prior.
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_srvs.srv import Trigger

from msg_adapters import INPUT_STREAMS

from ..dive import DiveRecord
from ..errors import GliderAdcpNavError
from ..estimators.inverse import InverseConfig, solve_two_profile_inverse
from ..estimators.prior import handover_from_solutions
from ..estimators.statespace import StateSpaceConfig, solve_state_space
from ..estimators.window_types import SlidingWindowConfig
from ..input_checks import InputCheckConfig, InputGate, untrustworthy_solution
from .inputs import InputNodeServices, OrderedInputs, SampleRejected
from .runtime import declare_config, spin_node, topic_publisher, topic_subscription
from .settings import PostDiveNodeConfig

#: The window whose model makes the hand-over: the default one (navigate's).
_DEFAULT_WINDOW = SlidingWindowConfig()

#: `_solve`'s default prior: the one the previous dive's solution made
_PREVIOUS_DIVE = object()
OUTPUTS = ("dive/profiles", "dive/profiles/table", "dive/path", "prior_profile",
           "prior_handover", "/diagnostics")


class DiveBufferFull(GliderAdcpNavError):
    """The dive buffer is full: a sample was refused (counted, never a crash)."""

    reason = "dive_buffer_full"


class UntrustworthyDive(GliderAdcpNavError):
    """A dive's solution is not fit to publish (counted as a failure)."""

    reason = "untrustworthy"


class DiveBuffer:
    """The samples of the dive in progress, by stream (bounded by `max_samples`)."""

    def __init__(self, max_samples: int):
        self.max_samples = max_samples
        self.clear()

    def clear(self):
        self.streams = {stream: [] for stream in INPUT_STREAMS.values()}
        self.size = 0
        self.max_depth_m = -math.inf

    def add(self, stream: str, sample) -> bool:
        if self.size >= self.max_samples:
            return False
        self.streams[stream].append(sample)
        self.size += 1
        if stream == "depths":
            self.max_depth_m = max(self.max_depth_m, sample.depth_m)
        return True

    def drop_fixes(self) -> int:
        """Forget the buffered GPS fixes (overruled by the fixes that followed)."""
        n = len(self.streams["gps_fixes"])
        self.size -= n
        self.streams["gps_fixes"] = []
        return n

    def record(self, metadata) -> tuple[DiveRecord, Counter]:
        return DiveRecord.from_unsorted(metadata=metadata, **self.streams)


class PostDiveNode(InputNodeServices, Node):
    """Whole-dive inverse and smoother at each surfacing; prior for the next dive."""

    ROLE = "post-dive"

    def __init__(self, **kwargs):
        super().__init__("postdive", **kwargs)
        from msg_adapters import ros

        self._ros = ros
        self.config = declare_config(self, PostDiveNodeConfig)
        self.inverse_config = declare_config(self, InverseConfig, "inverse.")
        self.statespace_config = declare_config(self, StateSpaceConfig, "statespace.")
        self.checks_config = declare_config(self, InputCheckConfig, "checks.")
        self.resets = 0
        self.resolves = 0
        # The whole-dive solves take seconds: a worker thread runs them so the inputs of
        # the next dive keep flowing in order (a stalled executor would hand them over in
        # bursts, topic by topic, beyond the reorder window).
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="postdive-solve")
        self._solutions: deque = deque()
        self._buffer = DiveBuffer(self.config.max_samples_per_dive)
        self._new_mission()
        self._pub = {topic: topic_publisher(self, topic) for topic in OUTPUTS}
        self.inputs = OrderedInputs(self, self._take, self.config,
                                    fallback_latitude_deg=self.config.pressure_latitude_deg)
        topic_subscription(self, "datum", self._on_datum)
        self._serve_mission()
        self.create_service(Trigger, "~/resolve_last_dive", self._on_resolve)
        # Diagnostics follow the wall clock even with use_sim_time: a replay at R x would
        # otherwise publish them R times as often, and stop with the replay.
        self.create_timer(self.config.diagnostics_period_s, self.publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.create_timer(0.05, self._publish_solutions,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _new_mission(self) -> None:
        """Empty dive buffer, no prior, no datum (start-up and ~/reset)."""
        self.failures: Counter = Counter()
        self.dives_submitted = 0
        self.dives_completed = 0
        self.last_solve_seconds = math.nan
        self.last_dive_error: str | None = None
        self.prior = None
        self.last_handover = None
        self._solver_prior = None
        self._last_dive = None  # (record, fix, prior it was solved with): ~/resolve
        # A dive still being solved at a reset belongs to the old mission: its solution
        # is published but neither its prior nor its record carries over.
        self._mission = getattr(self, "_mission", 0) + 1
        self._buffer.clear()
        self.received_datums: list[tuple[float, float, float]] = []  # (time_s, lat, lon)
        self.first_fix_deg = None
        self.datum_source = "none"
        datum = None if math.isnan(self.config.datum_latitude_deg) else \
            (self.config.datum_latitude_deg, self.config.datum_longitude_deg)
        self._gate = InputGate(self.checks_config, self.statespace_config.gps_position_std_m,
                               datum=datum)

    # --- inputs -------------------------------------------------------------------------
    def _take(self, stream: str, sample) -> None:
        verdict = self._gate.check(stream, sample)
        if verdict.reason is not None:
            raise SampleRejected(verdict.reason.value, verdict.detail)
        if verdict.reanchor:
            # Later fixes overruled the ones buffered (and a first fix taken from them).
            self.inputs.rejections.add("gps/fix:overruled", self._buffer.drop_fixes())
            self.first_fix_deg = None
            self.get_logger().warning(f"GPS reference replaced: {verdict.detail}")
        if not self._buffer.add(stream, sample):
            raise DiveBufferFull(f"more than {self._buffer.max_samples} samples in one dive "
                                 "(no surfacing fix?)")
        self._gate.accept(stream, sample, verdict)
        if stream == "gps_fixes" and self.first_fix_deg is None:
            self.first_fix_deg = (sample.latitude_deg, sample.longitude_deg)
        if stream == "gps_fixes" and self._buffer.max_depth_m > self.config.end_of_dive_depth_m:
            self._end_of_dive(sample)

    def _on_datum(self, msg) -> None:
        try:
            datum = self._ros.datum_from_navsatfix(msg, frame_id=self.config.map_frame)
        except GliderAdcpNavError as exc:
            self.inputs.reject("datum", exc)
            return
        if datum not in self.received_datums:
            self.received_datums.append(datum)
            self.received_datums.sort()

    def map_datum_for(self, fix_time_s: float) -> tuple[tuple[float, float] | None, str]:
        """(lat, lon) of the map frame a dive ended by the fix at `fix_time_s` is
        published in, and where it came from."""
        if not math.isnan(self.config.datum_latitude_deg):
            return (self.config.datum_latitude_deg, self.config.datum_longitude_deg), "parameter"
        before = [d for d in self.received_datums if d[0] < fix_time_s]
        if before:
            return before[-1][1:], "topic"
        return self.first_fix_deg, "first_fix"

    # --- services -----------------------------------------------------------------------
    def _on_resolve(self, _request, response):
        last = self._last_dive
        if last is None:
            response.success = False
            response.message = "no dive solved yet"
            return response
        self.resolves += 1
        record, fix, prior_in = last
        self._solutions.append(self._pool.submit(self._solve, record, fix, self._mission,
                                                 prior_in))
        response.success = True
        response.message = (f"re-solving the dive that ended at {fix.time_s:.0f} s; the "
                            "outputs are published again when done")
        return response

    # --- end of dive --------------------------------------------------------------------
    def _end_of_dive(self, fix) -> None:
        """Hand the dive to the solver thread; the next dive starts buffering at once."""
        metadata = {"source": "postdive_node", "dive_index": str(self.dives_submitted)}
        try:
            record, removed = self._buffer.record(metadata)
        except GliderAdcpNavError as exc:
            self.failures[type(exc).__name__] += 1
            self.last_dive_error = f"dive {self.dives_submitted} not solved: {exc}"
            self.get_logger().error(self.last_dive_error)
        else:
            for reason, n in removed.items():
                self.inputs.rejections.add(f"dive:{reason}", n)
            self._solutions.append(self._pool.submit(self._solve, record, fix, self._mission))
        self.dives_submitted += 1
        # The surfacing fix is the next dive's pre-dive fix.
        self._buffer.clear()
        self._buffer.add("gps_fixes", fix)

    def _solve(self, record: DiveRecord, fix, mission: int, prior_in=_PREVIOUS_DIVE):
        """Solver thread: both solutions and the next prior (no ROS calls here). One
        worker, so dives are solved in order and each gets the previous dive's prior
        (`prior_in`: the one to use instead, on a re-solve)."""
        started = time.perf_counter()
        if prior_in is _PREVIOUS_DIVE:
            prior_in = self._solver_prior
        inverse = solve_two_profile_inverse(record, self.inverse_config)
        statespace = solve_state_space(record, self.statespace_config, prior=prior_in)
        # The hand-over's model is navigate's (the window's post_dive_config: its
        # measurement model, one profile, w on) with the other statespace.* settings
        # (grids, GPS error), so the vehicle's window starts from what `navigate` was
        # validated with; dive/* keep the statespace.* model that `process` uses.
        handing_config = replace(_DEFAULT_WINDOW.post_dive_config(self.statespace_config),
                                 surface_layer_std_m_s=self.config.handover_surface_layer_std_m_s)
        handing = statespace if handing_config == self.statespace_config else \
            solve_state_space(record, handing_config, prior=prior_in)
        # The hand-over needs only the solutions it is made from (navigate solves no
        # inverse for a "statespace" one); an untrustworthy one is never the next prior.
        # The others' products are withheld alone (`_publish`).
        needed = (handing, inverse) if self.config.prior_method == "inverse2" else (handing,)
        for solution in needed:
            trouble = untrustworthy_solution(solution)
            if trouble is not None:
                raise UntrustworthyDive(f"{record.describe()}: {trouble}")
        # The same hand-over as `navigate` (profile, TTW scale, surface layer, short-dive
        # flag from one solution): prior_profile + prior_handover.
        handover = handover_from_solutions(inverse, handing, self.config.prior_method,
                                           time_s=fix.time_s, max_depth_m=record.max_depth_m)
        prior = handover.profile
        if mission == self._mission:
            self._last_dive = (record, fix, prior_in)
            self._solver_prior = prior
        return record, fix, inverse, statespace, handover, time.perf_counter() - started

    def _publish_solutions(self) -> None:
        """Executor thread: publish every finished solution, in dive order."""
        while self._solutions and self._solutions[0].done():
            future = self._solutions.popleft()
            try:
                record, fix, inverse, statespace, handover, seconds = future.result()
            except GliderAdcpNavError as exc:
                self.dives_completed += 1
                self.failures[type(exc).__name__] += 1
                self.last_dive_error = f"post-dive solution failed: {exc}"
                self.get_logger().error(self.last_dive_error)
                continue
            self.dives_completed += 1
            self.last_dive_error = None
            self.last_solve_seconds = seconds
            self._publish(record, fix, inverse, statespace, handover)

    def _publish(self, record, fix, inverse, statespace, handover) -> None:
        ros = self._ros
        frame = self.config.map_frame
        datum, source = self.map_datum_for(fix.time_s)
        self.datum_source = source
        # A product never goes out from an untrustworthy solution; the hand-over (its
        # own solutions checked in _solve) still does.
        inverse_trouble, statespace_trouble = map(untrustworthy_solution, (inverse, statespace))
        if inverse_trouble is None:
            self._pub["dive/profiles"].publish(ros.profiles_to_cloud(inverse.profiles,
                                                                     frame_id=frame))
            self._pub["dive/profiles/table"].publish(ros.profiles_to_table(inverse.profiles))
        if statespace_trouble is None:
            self._pub["dive/path"].publish(ros.track_to_path(
                statespace.track, statespace.datum_latitude_deg,
                statespace.datum_longitude_deg, map_datum_deg=datum, frame_id=frame))
        withheld = [t for t in (inverse_trouble, statespace_trouble) if t is not None]
        if withheld:
            self.failures["UntrustworthyDive"] += 1
            self.last_dive_error = (f"{record.describe()}: not published: "
                                    + "; ".join(withheld) + " (the hand-over was made)")
            self.get_logger().error(self.last_dive_error)
        prior = handover.profile
        self.prior = prior
        self.last_handover = handover
        self._pub["prior_profile"].publish(ros.profile_to_cloud(prior, frame_id=frame))
        self._pub["prior_handover"].publish(ros.handover_to_msg(handover.scalars))
        short = " (short dive: its scale is not handed over)" if handover.short_dive else ""
        self.get_logger().info(
            f"dive {self.dives_completed - 1} ended at {fix.time_s:.0f} s: {record.describe()}; "
            f"TTW scale {statespace.ttw_scale:.3f}{short}, solved in "
            f"{self.last_solve_seconds:.2f} s")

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
        values["last_dive_ok"] = self.last_dive_error is None
        values["resets"] = self.resets
        values["resolves"] = self.resolves
        values["datum.source"] = self.datum_source
        return values

    def diagnostics_level(self) -> tuple[int, str]:
        """ERROR while the latest dive's solution failed (recovers with the next good
        dive) or the inputs are stale while submerged; WARN on a high rejection rate."""
        return self.inputs.health.status(
            self.last_dive_error, ok=f"{self.dives_completed} dive(s) processed")

    def publish_diagnostics(self) -> None:
        level, message = self.diagnostics_level()
        name = f"{self.get_fully_qualified_name()}: post-dive"
        last = self._last_dive  # (record, the fix that ended it, prior)
        self._pub["/diagnostics"].publish(self._ros.diagnostics_to_msg(
            name, level, message, self.diagnostics_values(),
            None if last is None else last[1].time_s, hardware_id=self.get_namespace()))


def main(args=None) -> int:
    return spin_node(PostDiveNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
