"""The input side shared by estimator_node and postdive_node.

`OrderedInputs` subscribes to the five input topics (docs/topics.md), converts each
message with `msg_adapters.ros`, holds the samples in a `ReorderBuffer` and hands them
to the node's `take(stream, sample)` in measurement-time order. It counts every
message: received per topic, rejected per ``<topic>:<reason>`` (malformed, late, or
refused by the node's `take` with one of the package's errors), so that
received = accepted + rejected + held for ordering.

Pressure becomes depth (UNESCO 1983) at the latitude of the latest GPS fix taken, like
`io.bag.read_dive_bag` (which uses the bag's first fix; over a dive the difference is
below 1e-8 relative), or a fallback latitude before any fix.
"""

from __future__ import annotations

import time
from collections import Counter
from typing import Callable

from geometry_msgs.msg import TwistWithCovarianceStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, Imu, NavSatFix, PointCloud2

from ..errors import GliderAdcpNavError
from .reorder import ReorderBuffer
from .runtime import INPUT_QOS, RejectionCounter, rejection_reason

#: input topic -> (message class, DiveRecord stream name)
INPUTS = {
    "adcp/ensemble": (PointCloud2, "ensembles"),
    "attitude": (Imu, "attitudes"),
    "pressure": (FluidPressure, "depths"),
    "ttw_velocity": (TwistWithCovarianceStamped, "ttw"),
    "gps/fix": (NavSatFix, "gps_fixes"),
}
STREAM_TOPIC = {stream: topic for topic, (_cls, stream) in INPUTS.items()}


class OrderedInputs:
    """Subscriptions + conversion + time ordering + accounting for one node."""

    def __init__(self, node: Node, take: Callable[[str, object], None], *,
                 reorder_window_s: float, idle_flush_s: float, fallback_latitude_deg: float):
        from msg_adapters import ros

        self._ros = ros
        self._take = take
        self.latitude_deg = fallback_latitude_deg
        self.rejections = RejectionCounter(node)
        self.received: Counter = Counter()
        self.accepted: Counter = Counter()
        self._idle_flush_s = idle_flush_s
        self._reorder = ReorderBuffer(reorder_window_s)
        self._last_arrival = time.monotonic()
        self._converters = {
            "ensembles": ros.ensemble_from_msg,
            "attitudes": ros.attitude_from_msg,
            "depths": lambda msg: ros.depth_from_msg(msg, self.latitude_deg),
            "ttw": ros.ttw_from_msg,
            "gps_fixes": ros.gps_fix_from_msg,
        }
        for topic, (cls, stream) in INPUTS.items():
            node.create_subscription(cls, topic, lambda msg, s=stream: self._on_message(s, msg),
                                     INPUT_QOS)
        # Idle flushing follows the wall clock: with use_sim_time the node clock stops
        # when a replay does, and the last inputs must still be taken.
        node.create_timer(idle_flush_s / 2, self.flush_if_idle,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    @property
    def held(self) -> int:
        return len(self._reorder)

    def reject(self, stream: str, error: GliderAdcpNavError) -> None:
        self.rejections.reject(rejection_reason(STREAM_TOPIC.get(stream, stream), error), error)

    def _on_message(self, stream: str, msg) -> None:
        self.received[stream] += 1
        self._last_arrival = time.monotonic()
        try:
            sample = self._converters[stream](msg)
        except GliderAdcpNavError as exc:
            self.reject(stream, exc)
            return
        # Pressure is converted again when taken, at the latitude known by then.
        item = msg if stream == "depths" else sample
        if not self._reorder.push(sample.time_s, stream, item):
            self.rejections.reject(f"{STREAM_TOPIC[stream]}:late",
                                   f"{stream} sample at {sample.time_s:.3f} s arrived after "
                                   f"inputs up to {self._reorder.released_until_s:.3f} s were "
                                   "taken (reorder_window_s too short?)")
            return
        self._release(self._reorder.pop_ready())

    def flush_if_idle(self) -> None:
        if self.held and time.monotonic() - self._last_arrival >= self._idle_flush_s:
            self.flush()

    def flush(self) -> None:
        self._release(self._reorder.flush())

    def _release(self, items) -> None:
        for _time_s, stream, item in items:
            try:
                sample = self._converters["depths"](item) if stream == "depths" else item
                if stream == "gps_fixes":
                    self.latitude_deg = sample.latitude_deg
                self._take(stream, sample)
            except GliderAdcpNavError as exc:
                self.reject(stream, exc)
                continue
            self.accepted[stream] += 1

    def diagnostics_values(self) -> dict:
        values = {f"received.{STREAM_TOPIC[s]}": n for s, n in sorted(self.received.items())}
        values.update({f"accepted.{STREAM_TOPIC[s]}": n
                       for s, n in sorted(self.accepted.items())})
        values.update({f"rejected.{r}": n for r, n in sorted(self.rejections.counts.items())})
        values["rejected.total"] = self.rejections.total
        values["held_for_ordering"] = self.held
        return values
