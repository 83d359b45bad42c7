"""Replays a bag's recorded messages *raw* (serialized CDR, never deserialised).

Timing: message i is published at wall time ``start + (t_i - t_0) / rate``; ``rate: 0``
publishes as fast as the subscribers keep up: inputs are reliable keep-all, so the DDS
history holds what a subscriber has not yet taken and nothing is dropped, and the
nodes put the topics back in time order (`nodes.reorder`); the pace is capped at
``max_messages_per_s`` so that the transport is not flooded. With
``clock: true`` it also publishes /clock with the bag time, for ``use_sim_time`` graphs.

Topic names from the bag are published relative (leading ``/`` removed) so the node's
namespace applies: ``--ros-args -r __ns:=/sg171`` replays a bag into glider sg171's graph.
With ``exit_when_done`` (default) the node exits 0 after the last message has been
acknowledged by every matched subscriber.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from rclpy._rclpy_pybind11 import RCLError
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from ..config import ConfigBase, setting
from ..errors import DataFileError
from .runtime import declare_config, spin_node

#: Topics that stay absolute whatever the namespace (ROS-wide by convention).
GLOBAL_TOPICS = ("/clock", "/diagnostics", "/tf", "/tf_static", "/rosout")


@dataclass(frozen=True)
class ReplayConfig(ConfigBase):
    bag: str = setting("", "bag directory (rosbag2, MCAP) to replay; empty = idle")
    rate: float = setting(1.0, "replay speed as a multiple of real time; 0 = as fast as "
                               "the subscribers keep up (paced by max_messages_per_s)",
                          minimum=0.0)
    max_messages_per_s: float = setting(
        300.0, "with rate 0, publish at most this many messages per second: about what "
               "estimator_node takes on a paper-like dive (~140/s, ~210x real time). The "
               "subscribers queue everything (keep-all, nothing lost), but a much faster "
               "flood overflows the DDS transport (whose repair delays a topic by "
               "seconds) and long queues slow the estimator down (2000/s: ~105x)", "1/s",
        minimum=0.0)
    clock: bool = setting(False, "publish /clock with the bag time (for use_sim_time)")
    topics: tuple = setting((), "topics to replay (as named in the bag, relative, or under "
                                "the node namespace; one the bag lacks is an error); "
                                "empty = all")
    wait_for_subscribers_s: float = setting(
        10.0, "before starting, wait up to this long until every replayed topic has a "
              "subscriber (0 = start at once)", "s", minimum=0.0)
    min_subscribers: int = setting(
        1, "subscribers every replayed topic must have before the replay starts (the "
           "number of nodes consuming the bag: messages sent before a subscriber is "
           "matched are lost to it)", minimum=0)
    exit_when_done: bool = setting(True, "exit (status 0) when the bag is finished")
    publish_retry_s: float = setting(
        60.0, "a message the transport refuses (the subscribers do not keep up: the "
              "reliable writer's history is full) is retried for up to this long before "
              "the replay fails", "s")

    def __post_init__(self):
        self.check_positive("rate", "wait_for_subscribers_s", allow_zero=True)
        self.check_positive("max_messages_per_s", "publish_retry_s")
        self.check_integer("min_subscribers")


def message_class(msgtype: str):
    """The rclpy class for a type name such as ``sensor_msgs/msg/PointCloud2``
    (`msg_adapters.ros.message_class`); DataFileError naming the type otherwise."""
    from msg_adapters import MessageAdapterError, ros

    try:
        return ros.message_class(msgtype)
    except MessageAdapterError as exc:
        raise DataFileError(msgtype, f"unknown message type {msgtype!r}") from exc


def relative_topic(topic: str) -> str:
    return topic if topic in GLOBAL_TOPICS else topic.lstrip("/")


def chosen_topics(names, bag_topics, namespace: str = "/") -> set | None:
    """The bag topics `names` select (None: all when `names` is empty). A name matches
    a bag topic as recorded (``/gps/fix``), relative (``gps/fix``) or as it is published
    under the node's namespace (``/sg171/gps/fix``); a name matching none is an error
    that lists the bag's topics (replaying nothing would look like success)."""
    if not names:
        return None
    prefix = namespace.rstrip("/") + "/"
    by_name = {}
    for topic in bag_topics:
        published = relative_topic(topic)
        for alias in (topic, published, published if published.startswith("/")
                      else prefix + published):
            by_name[alias] = topic
    unknown = [n for n in names if n not in by_name]
    if unknown:
        raise DataFileError(", ".join(unknown), "not a topic of the bag; its topics: "
                                                + ", ".join(sorted(bag_topics)))
    return {by_name[n] for n in names}


class ReplayNode(Node):
    """Publishes a bag's messages raw with their recorded timing."""

    def __init__(self, **kwargs):
        super().__init__("replay", **kwargs)
        self.config = declare_config(self, ReplayConfig)
        self.published = 0
        self.stopped_early = False  # the context was shut down before the bag's end
        self.publish_retries = 0    # writes refused by a full writer history, retried
        self._failing_since = None
        self.done = not self.config.bag
        self._replay_pubs = {}
        self._messages = iter(())
        self._pending = None
        self._start_wall = None
        self._t0_ns = None
        self._last_clock_ns = None
        self._clock_pub = None
        if self.done:
            self.get_logger().info("no bag parameter set: idle")
            return
        self._open()

    # --- set-up -------------------------------------------------------------------------
    def _open(self):
        from msg_adapters import ros

        from ..io.bag import bag_topic_types, iter_bag_raw

        topics = bag_topic_types(self.config.bag)
        wanted = chosen_topics(self.config.topics, topics, self.get_namespace())
        for topic, msgtype in topics.items():
            if wanted is not None and topic not in wanted:
                continue
            # What our input publishers offer (reliable keep-all): a reliable
            # subscriber loses nothing of a flood, a best-effort one still connects.
            self._replay_pubs[topic] = self.create_publisher(
                message_class(msgtype), relative_topic(topic), ros.qos_profile("input"))
        if self.config.clock:
            self._clock_pub = self.create_publisher(
                Clock, "/clock", QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                                            reliability=ReliabilityPolicy.RELIABLE))
        self._messages = (m for m in iter_bag_raw(self.config.bag) if m[0] in self._replay_pubs)
        self._wait_deadline = time.monotonic() + self.config.wait_for_subscribers_s
        self.get_logger().info(f"replaying {self.config.bag} ({len(self._replay_pubs)} topics) "
                               f"at rate {self.config.rate or 'max'}")

    def _subscribers_ready(self) -> bool:
        if time.monotonic() >= self._wait_deadline:
            self.get_logger().warning("starting although not every topic has "
                                      f"{self.config.min_subscribers} subscriber(s)")
            return True
        n = self.config.min_subscribers
        return all(p.get_subscription_count() >= n for p in self._replay_pubs.values())

    # --- publishing ---------------------------------------------------------------------
    def step(self) -> float | None:
        """Publish every message due now; return seconds until the next one is due
        (None when the bag is finished)."""
        if self.done:
            return None
        if self._start_wall is None:
            if not self._subscribers_ready():
                return 0.05
            self._start_wall = time.monotonic()
        rate = self.config.rate
        budget_end = time.monotonic() + 0.05  # stay responsive to SIGINT during a flood
        while True:
            if not self.context.ok():
                # SIGINT/SIGTERM shut the context down between two messages: publishing
                # now raises RCLError ("cannot publish data"). Stop, nothing is owed.
                self._stopped()
                return None
            if self._pending is None:
                self._pending = next(self._messages, None)
                if self._pending is None:
                    self._finish()
                    return None
            topic, _msgtype, time_ns, data = self._pending
            if self._t0_ns is None:
                self._t0_ns = time_ns
            if rate > 0:
                due = self._start_wall + (time_ns - self._t0_ns) * 1e-9 / rate
            else:
                due = self._start_wall + self.published / self.config.max_messages_per_s
            wait = due - time.monotonic()
            if wait > 0:
                return wait
            if time.monotonic() > budget_end:
                return 0.0
            try:
                self._publish(topic, time_ns, data)
            except RCLError as exc:
                if not self.context.ok():
                    self._stopped()  # the shutdown came between the check and publish
                    return None
                return self._back_pressure(exc)
            self._pending = None
            self._failing_since = None

    def _publish(self, topic, time_ns, data):
        if self._clock_pub is not None and (self._last_clock_ns is None
                                            or time_ns > self._last_clock_ns):
            clock = Clock()
            clock.clock.sec, clock.clock.nanosec = divmod(int(time_ns), 1_000_000_000)
            self._clock_pub.publish(clock)
            self._last_clock_ns = time_ns
        self._replay_pubs[topic].publish(data)
        self.published += 1

    def _back_pressure(self, exc) -> float:
        """A reliable keep-all writer whose history is full (subscribers that do not keep
        up) fails the write after its blocking time: "cannot publish data". Keep the
        message and try again shortly (nothing is dropped; the replay just slows down);
        give up only when it fails for `publish_retry_s`."""
        now = time.monotonic()
        if self._failing_since is None:
            self._failing_since = now
            self.get_logger().warning(f"subscribers are not keeping up ({exc}); retrying")
        elif now - self._failing_since > self.config.publish_retry_s:
            raise DataFileError(self.config.bag, f"could not publish for "
                                f"{self.config.publish_retry_s:.0f} s: {exc}") from exc
        self.publish_retries += 1
        return 0.01

    def _stopped(self):
        if not self.done:
            self.done = True
            self.stopped_early = True
            self.get_logger().warning(f"replay stopped by shutdown after "
                                      f"{self.published} messages")

    def _finish(self):
        self.done = True
        # A reliable writer keeps what a reader has not acknowledged; leaving before the
        # acknowledgements arrive could lose the tail of a flood.
        from rclpy.duration import Duration

        unacked = [topic for topic, pub in self._replay_pubs.items()
                   if self.context.ok()
                   and not pub.wait_for_all_acked(Duration(seconds=10.0))]
        if unacked:
            self.get_logger().warning(f"not acknowledged by every subscriber: {unacked}")
        self.get_logger().info(f"replay finished: {self.published} messages")


def spin_replay(executor, node: ReplayNode) -> None:
    """Spin until the bag is done (or forever when idle / exit_when_done is false)."""
    while node.context.ok():
        wait = node.step()
        if node.stopped_early or (wait is None and node.config.exit_when_done
                                  and node.config.bag):
            return
        executor.spin_once(timeout_sec=0.5 if wait is None else min(wait, 0.5))


def main(args=None) -> int:
    return spin_node(ReplayNode, args, spin=spin_replay)


if __name__ == "__main__":
    raise SystemExit(main())
