"""The input side shared by estimator_node and postdive_node.

`OrderedInputs` subscribes to the five input topics (docs/topics.md), converts each
message with `msg_adapters.ros`, holds the samples in a `ReorderBuffer` (watermark over
the active topics plus a measurement-time window) and hands them to the node's
`take(stream, sample)` in measurement-time order. It counts every
message: received per topic, rejected per ``<topic>:<reason>`` (malformed, late,
future -- stamped beyond `future_tolerance_s` ahead of the node clock, which would
otherwise release and so make late every later input -- or refused by the node's `take`
with one of the package's errors), so that received = accepted + rejected + held.

Receiving and processing are decoupled when `worker=True` (estimator_node): the
executor thread only converts and queues (tens of microseconds a message), so it drains
every topic's DDS queue promptly and the topics stay in step; a worker thread takes the
released samples in order and runs the estimator. Were the estimator run in the
executor thread, a slow update would leave the topics queued, and the executor, taking
one message per topic per round, would hand them over skewed by far more than any
reorder window (minutes of measurement time at a fast replay). Anything that must be
ordered with the samples (the prior profile) goes through the same queue (`submit`).
An unexpected exception in the worker (a bug) is re-raised in the executor thread.

Pressure becomes depth (UNESCO 1983) at the latitude of the first GPS fix taken, the
rule of `io.bag.read_dive_bag` (a bag's first fix), so a replayed bag gives the depths
the offline reader gives; before any fix, at a fallback latitude. (Over a mission the
latitude moves by well under a degree: < 1e-5 relative change of gravity.)
"""

from __future__ import annotations

import math
import queue
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from msg_adapters import INPUT_STREAMS

from ..dive import STREAMS, SUBMERGED_DEPTH_M
from ..errors import GliderAdcpNavError
from ..input_checks import future_stamp
from .health import InputHealth
from .reorder import EVENTS, ReorderBuffer
from .runtime import RejectionCounter, rejection_reason, topic_subscription

STREAM_TOPIC = {stream: topic for topic, stream in INPUT_STREAMS.items()}


class SampleRejected(GliderAdcpNavError):
    """A core estimator refused a sample (its `reason` key is counted)."""

    def __init__(self, reason: str, detail: str = ""):
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


class OrderedInputs:
    """Subscriptions + conversion + time ordering + accounting for one node.

    `config` is the node's `NodeInputConfig` (frames, pressure offset, ordering,
    diagnostics rules). The latest input variances (`depth_variance_m2`, NaN when the
    pressure input states none; `attitude_covariance`, None when the Imu states none)
    follow the samples taken, in order.
    """

    def __init__(self, node: Node, take: Callable[[str, object], None], config, *,
                 fallback_latitude_deg: float, worker: bool = False):
        from msg_adapters import ros

        self._ros = ros
        self._clock = node.get_clock()
        self._future_tolerance_s = config.future_tolerance_s
        self._take = take
        self.config = config
        self._fallback_latitude_deg = fallback_latitude_deg
        self.latitude_deg = fallback_latitude_deg
        self._have_fix = False
        self.depth_variance_m2 = math.nan
        self.attitude_covariance = None
        self.rejections = RejectionCounter(node)
        self.health = InputHealth(config)
        self.received: Counter = Counter()
        self.accepted: Counter = Counter()
        self._idle_flush_s = config.idle_flush_s
        self._reorder = ReorderBuffer(config.reorder_window_s, idle_s=config.idle_flush_s)
        self._last_arrival = time.monotonic()
        frames = config.input_frames()
        offset = config.pressure_offset_pa
        self._converters = {
            "ensembles": lambda msg: ros.ensemble_from_msg(msg, frames["ensembles"]),
            "attitudes": lambda msg: ros.attitude_from_msg(msg, frames["attitudes"]),
            "depths": lambda msg: ros.depth_from_msg(msg, self.latitude_deg, frames["depths"],
                                                     pressure_offset_pa=offset),
            "ttw": lambda msg: ros.ttw_from_msg(msg, frames["ttw"]),
            "gps_fixes": lambda msg: ros.gps_fix_from_msg(msg, frames["gps_fixes"]),
        }
        # Created in release order (GPS, depth, attitude, TTW, ADCP): a
        # SingleThreadedExecutor takes the ready subscriptions of one wake in creation
        # order, so a pre-dive fix and a deeper depth sample queued together come in
        # stamp order (the depth sample's vouch, below, would otherwise make the fix late).
        self._subscriptions = {
            topic: topic_subscription(node, topic, lambda msg, s=stream: self._on_message(s, msg),
                                      overridable=True)
            for topic, stream in sorted(INPUT_STREAMS.items(),
                                        key=lambda item: STREAMS.index(item[1]))}
        # Idle flushing follows the wall clock: with use_sim_time the node clock stops
        # when a replay does, and the last inputs must still be taken.
        node.create_timer(config.idle_flush_s / 2, self.flush_if_idle,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._queue: queue.Queue | None = None
        self._unfinished = 0  # put but not yet processed (queued or in progress)
        self._lock = threading.Lock()
        self._worker_error: BaseException | None = None
        if worker:
            # The worker's numpy-heavy updates hold the GIL for up to the switch interval
            # (5 ms by default) at a time; a shorter one lets the executor thread drain
            # the topics promptly in between.
            sys.setswitchinterval(min(sys.getswitchinterval(), 0.0005))
            self._queue = queue.Queue()
            self._thread = threading.Thread(target=self._work, name=f"{node.get_name()}-inputs",
                                            daemon=True)
            self._thread.start()

    @property
    def held(self) -> int:
        """Samples not yet taken: in the reorder buffer, queued or being processed."""
        return len(self._reorder) + self._unfinished

    def submit(self, func: Callable[[], None]) -> None:
        """Run `func` in order with the samples released so far (worker thread if any)."""
        if self._queue is None:
            func()
        else:
            self._put(func)

    def submit_at(self, time_s: float, func: Callable[[], None]) -> bool:
        """Run `func` after every sample up to `time_s` (measurement time) is taken, and
        before later ones. False if samples after `time_s` were already taken: then it
        runs now, after them."""
        if self._reorder.push(time_s, EVENTS, func):
            self._release(self._reorder.pop_ready())
            return True
        self.submit(func)
        return False

    def _put(self, item) -> None:
        with self._lock:
            self._unfinished += 1
        self._queue.put(item)

    def close(self) -> None:
        if self._queue is not None:
            self._queue.put(None)
            self._thread.join(timeout=5.0)
            self._queue = None

    def _work(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            try:
                item() if callable(item) else self._release_one(*item)
            except BaseException as exc:  # a bug: surface it in the executor thread
                self._worker_error = exc
                return
            finally:
                with self._lock:
                    self._unfinished -= 1

    def check_worker(self) -> None:
        """Re-raise, in the calling (executor) thread, an unexpected worker exception."""
        if self._worker_error is not None:
            raise RuntimeError("input worker thread failed") from self._worker_error

    def reject(self, stream: str, error: GliderAdcpNavError) -> None:
        reason = rejection_reason(STREAM_TOPIC.get(stream, stream), error)
        self.rejections.reject(reason, error)
        if stream in STREAM_TOPIC:
            self.health.outcome(True, STREAM_TOPIC[stream], reason)

    def reset(self, then: Callable[[], None]) -> None:
        """Restart the ordering (a new mission segment): what is held is taken first (no
        input is lost), then `then` runs in order with it (worker thread if any), and
        inputs older than those taken are accepted again."""
        self.flush()
        self._reorder = ReorderBuffer(self.config.reorder_window_s,
                                      idle_s=self.config.idle_flush_s)

        def reset_state():
            self.latitude_deg = self._fallback_latitude_deg
            self._have_fix = False
            self.depth_variance_m2 = math.nan
            self.attitude_covariance = None
            self.health.reset()
            then()

        self.submit(reset_state)

    def _on_message(self, stream: str, msg) -> None:
        self.received[stream] += 1
        self._last_arrival = time.monotonic()
        self.health.arrived()
        try:
            sample = self._converters[stream](msg)
        except GliderAdcpNavError as exc:
            self.reject(stream, exc)
            return
        if self.rejected_as_future(stream, sample.time_s):
            return
        # Pressure is converted again when taken, at the latitude known by then; the
        # message is kept for the input variances.
        if not self._reorder.push(sample.time_s, stream, (sample, msg)):
            behind = self._reorder.released_until_s - sample.time_s
            hint = "reorder_window_s too short?" \
                if behind <= 10.0 * max(self.config.reorder_window_s, 1.0) \
                else f"{behind:.0f} s behind: a clock or stamp error?"
            reason = f"{STREAM_TOPIC[stream]}:late"
            self.rejections.reject(reason,
                                   f"{stream} sample at {sample.time_s:.3f} s arrived after "
                                   f"inputs up to {self._reorder.released_until_s:.3f} s were "
                                   f"taken ({hint})")
            self.health.outcome(True, STREAM_TOPIC[stream], reason)
            return
        if stream == "depths" and sample.depth_m > SUBMERGED_DEPTH_M:
            self._reorder.vouch("gps_fixes", sample.time_s)  # no fix from under water
        self._release(self._reorder.pop_ready())

    def rejected_as_future(self, stream: str, time_s: float) -> bool:
        """Count and refuse a stamp too far ahead of the node clock (`future_stamp`)."""
        detail = future_stamp(time_s, self._clock.now().nanoseconds * 1e-9,
                              self._future_tolerance_s)
        if detail is None:
            return False
        reason = f"{STREAM_TOPIC.get(stream, stream)}:future"
        self.rejections.reject(reason, detail)
        if stream in STREAM_TOPIC:
            self.health.outcome(True, STREAM_TOPIC[stream], reason)
        return True

    def flush_if_idle(self) -> None:
        """Timer: everything once the input is idle; else what a stream falling silent
        (so no longer holding the watermark) has freed."""
        self.check_worker()
        if not len(self._reorder):
            return
        if time.monotonic() - self._last_arrival >= self._idle_flush_s:
            self.flush()
        else:
            self._release(self._reorder.pop_ready())

    def flush(self) -> None:
        self._release(self._reorder.flush())

    def _release(self, items) -> None:
        for time_s, stream, item in items:
            if self._queue is not None:
                self._put((time_s, stream, item))
            else:
                self._release_one(time_s, stream, item)

    def _release_one(self, _time_s, stream, item) -> None:
        if stream == EVENTS:
            item()
            return
        sample, msg = item
        try:
            if stream == "depths":
                sample = self._converters["depths"](msg)
                variance = self._ros.depth_variance_from_msg(
                    msg, self.latitude_deg, pressure_offset_pa=self.config.pressure_offset_pa)
            elif stream == "attitudes":
                covariance = self._ros.attitude_covariance_from_msg(msg)
            if stream == "gps_fixes" and not self._have_fix:
                self.latitude_deg = sample.latitude_deg
                self._have_fix = True
            self._take(stream, sample)
        except GliderAdcpNavError as exc:
            self.reject(stream, exc)
            return
        if stream == "depths":
            self.depth_variance_m2 = variance
        elif stream == "attitudes":
            self.attitude_covariance = covariance
        self.accepted[stream] += 1
        self.health.outcome(False, STREAM_TOPIC.get(stream, stream))
        self.health.taken(stream, sample.time_s,
                          sample.depth_m if stream == "depths" else None)

    def diagnostics_values(self) -> dict:
        values = {f"received.{STREAM_TOPIC[s]}": n for s, n in sorted(self.received.items())}
        values.update({f"accepted.{STREAM_TOPIC[s]}": n
                       for s, n in sorted(self.accepted.items())})
        values.update({f"rejected.{r}": n for r, n in sorted(self.rejections.counts.items())})
        values["rejected.total"] = self.rejections.total
        values["held_for_ordering"] = self.held
        # Publishers this node's input subscriptions have matched: 0 says a driver is not
        # connected (or its QoS is incompatible) before any data go missing.
        values.update({f"publishers.{topic}": sub.get_publisher_count()
                       for topic, sub in sorted(self._subscriptions.items())})
        values.update(self.health.values())
        return values


class InputNodeServices:
    """What estimator_node and postdive_node share on top of `OrderedInputs`: the
    ``~/reset`` service (a new mission segment: `inputs.reset`, then the node's
    `_new_mission` in order with the samples) and the run-time change of the dynamic
    parameters (the new config reaches the inputs and their health too). Mixed into a
    Node that has `inputs`, `config`, `_new_mission` and a `ROLE` for messages."""

    ROLE = "node"

    def _serve_mission(self) -> None:
        from std_srvs.srv import Trigger

        from .runtime import watch_dynamic_parameters

        self.create_service(Trigger, "~/reset", self._on_reset)
        watch_dynamic_parameters(self, lambda: self.config, self._apply_config)

    def _apply_config(self, config) -> None:
        self.config = config
        self.inputs.config = self.inputs.health.config = config

    def _on_reset(self, _request, response):
        self.resets += 1
        self.inputs.reset(self._new_mission)
        response.success = True
        response.message = f"{self.ROLE} reset ({self.resets} so far): new mission segment"
        self.get_logger().info(response.message)
        return response
