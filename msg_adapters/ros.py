"""The rclpy front end: conversions between core types and rclpy message objects.

Same function names as `msg_adapters.bag` (see `frontend`); `qos_profile(name)` gives the
rclpy QoSProfile of a topic's QoS (docs/topics.md). Importing this module imports the
rclpy message packages, not rclpy itself; rclpy.init is never needed for conversions.
"""

from __future__ import annotations

from .frontend import public_api
from .kits import RclpyKit
from .topics import QOS_PROFILES, TOPICS

KIT = RclpyKit()
_api = public_api(KIT)
globals().update(_api)


def qos_profile(name: str):
    """rclpy QoSProfile of a QoS profile name ("input", "stream", "latched",
    "diagnostics") or of a topic name in TOPICS."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    if name in TOPICS:
        name = TOPICS[name].qos
    spec = QOS_PROFILES[name]
    return QoSProfile(
        history={"keep_last": HistoryPolicy.KEEP_LAST,
                 "keep_all": HistoryPolicy.KEEP_ALL}[spec.history], depth=spec.depth,
        reliability={"reliable": ReliabilityPolicy.RELIABLE,
                     "best_effort": ReliabilityPolicy.BEST_EFFORT}[spec.reliability],
        durability={"volatile": DurabilityPolicy.VOLATILE,
                    "transient_local": DurabilityPolicy.TRANSIENT_LOCAL}[spec.durability])


def message_class(msgtype: str):
    """rclpy class of a type name such as "sensor_msgs/msg/Imu"."""
    return KIT._class(msgtype)


__all__ = sorted(_api) + ["KIT", "message_class", "qos_profile"]
