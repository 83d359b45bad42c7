"""Records chosen topics *raw* (serialized CDR) into an MCAP rosbag2 directory.

Types are discovered from the graph (a topic is subscribed once a publisher of it
appears), so the recorder needs no list of types. Each message is written with the
node clock's time at reception: with ``use_sim_time`` and a replay publishing /clock
that is the replayed measurement time (the wall clock until the first /clock). The bag is
closed on shutdown (SIGINT included); a crash or kill -9 loses at most the last
``flush_period_s`` (the MCAP chunk is closed and synced that often, metadata.yaml kept
current: `io.bag.BagRecorder`), and the reader recovers the rest.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile

from msg_adapters import OUTPUT_TOPICS

from ..config import ConfigBase, setting
from .replay_node import message_class
from .runtime import declare_config, spin_node, topic_publisher

#: What the recorder records by default: every output of the estimator and post-dive nodes.
DEFAULT_TOPICS = OUTPUT_TOPICS


@dataclass(frozen=True)
class RecorderConfig(ConfigBase):
    output: str = setting("", "bag directory to create (must not exist); empty = idle")
    topics: tuple = setting(DEFAULT_TOPICS, "topics to record (relative names take the "
                                            "node's namespace)")
    discovery_period_s: float = setting(0.2, "how often to look for publishers of topics "
                                             "not yet subscribed", "s", minimum=0.0)
    flush_period_s: float = setting(
        2.0, "close the MCAP chunk and sync the file at least this often (wall clock): "
             "what a crash can lose", "s", minimum=0.0)

    def __post_init__(self):
        self.check_positive("discovery_period_s", "flush_period_s")
        self.check("topics", all(isinstance(t, str) and t for t in self.topics),
                   "must be a list of topic names")


class RecorderNode(Node):
    """Subscribes raw to the chosen topics and writes every message to an MCAP bag."""

    def __init__(self, **kwargs):
        super().__init__("recorder", **kwargs)
        self.config = declare_config(self, RecorderConfig)
        self.counts: dict[str, int] = {}
        self.lost = 0  # messages received after the bag could no longer be written
        self.failure: str | None = None  # why (a full disk, a vanished directory)
        self._recorder = None
        self._recorded_subs = {}
        self._diagnostics = topic_publisher(self, "/diagnostics")
        self.create_timer(1.0, self.publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        if not self.config.output:
            self.get_logger().info("no output parameter set: idle")
            return
        from ..io.bag import BagRecorder

        self._recorder = BagRecorder(self.config.output,
                                     flush_period_s=self.config.flush_period_s)
        self._wanted = [self.resolve_topic_name(t) for t in self.config.topics]
        self._discover()
        # Wall clock: with use_sim_time the ROS clock stands still until a /clock arrives.
        self._discovery_timer = self.create_timer(
            self.config.discovery_period_s, self._discover,
            clock=Clock(clock_type=ClockType.STEADY_TIME))
        # Also when the input is quiet (a write flushes when the period is over).
        self._flush_timer = self.create_timer(
            self.config.flush_period_s, self._flush,
            clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"recording {len(self._wanted)} topics to {self.config.output}")

    def _flush(self):
        if self._recorder is not None:
            try:
                self._recorder.flush()
            except OSError as exc:
                self._stop(exc)

    def _stop(self, exc: OSError) -> None:
        """The bag cannot be written any more: keep what is on disk (a reader recovers
        it: docs/reliability.md), count what arrives from now on, say so (ERROR)."""
        self.failure = f"recording stopped: {exc}"
        self.get_logger().error(f"{self.failure}; {sum(self.counts.values())} messages "
                                "written before, later ones are counted as lost")
        recorder, self._recorder = self._recorder, None
        try:
            recorder.close()
        except Exception:  # noqa: BLE001 (the writer after a failed write: any error)
            pass  # the footer cannot be written either: the bag reads as truncated

    def publish_diagnostics(self) -> None:
        from msg_adapters import ros

        level, message = (2, f"{self.failure}; {self.lost} message(s) lost") \
            if self.failure else (0, "idle" if not self.config.output else "recording")
        values = {f"recorded.{t}": n for t, n in sorted(self.counts.items())}
        values["lost"] = self.lost
        self._diagnostics.publish(ros.diagnostics_to_msg(
            f"{self.get_fully_qualified_name()}: recorder", level, message, values, None,
            hardware_id=self.get_namespace()))

    def _discover(self):
        types = dict(self.get_topic_names_and_types())
        for topic in self._wanted:
            if topic in self._recorded_subs or topic not in types:
                continue
            msgtype = types[topic][0]
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            # A transient-local reader does not match volatile writers: take the latched
            # QoS only when every publisher is latched (e.g. prior_profile).
            latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                          for i in infos)
            from msg_adapters import ros

            qos = ros.qos_profile("latched" if latched else "input")
            self._recorded_subs[topic] = self.create_subscription(
                message_class(msgtype), topic,
                lambda data, t=topic, m=msgtype: self._record(t, m, data),
                QoSProfile(history=qos.history, depth=qos.depth, reliability=qos.reliability,
                           durability=qos.durability),
                raw=True)

    def _record(self, topic: str, msgtype: str, data: bytes):
        if self._recorder is None:
            self.lost += 1
            return
        stamp_ns = self.get_clock().now().nanoseconds
        if stamp_ns <= 0:  # use_sim_time before the first /clock: the wall clock instead
            stamp_ns = time.time_ns()
        try:
            self._recorder.write_raw(topic, msgtype, stamp_ns, data)
        except OSError as exc:
            self.lost += 1
            self._stop(exc)
            return
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def close(self):
        if self._recorder is not None:
            recorder, self._recorder = self._recorder, None
            try:
                recorder.close()
            except OSError as exc:
                self.get_logger().error(f"bag {self.config.output} not closed: {exc}")
                return
            total = sum(self.counts.values())
            self.get_logger().info(f"bag {self.config.output} closed: {total} messages")

    def destroy_node(self):
        self.close()
        return super().destroy_node()


def main(args=None) -> int:
    return spin_node(RecorderNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
