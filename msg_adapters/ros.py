"""The rclpy front end: conversions between core types and rclpy message objects.

Same function names as `msg_adapters.bag` (see `frontend`); `qos_profile(name)` gives the
rclpy QoSProfile of a topic's QoS (docs/topics.md). Importing this module imports the
rclpy message packages, not rclpy itself; rclpy.init is never needed for conversions.
"""

from __future__ import annotations

from .errors import MessageAdapterError
from .frontend import public_api
from .kits import RclpyKit
from .topics import QOS_PROFILES, TOPICS

KIT = RclpyKit()
_api = public_api(KIT)
globals().update(_api)


def qos_profile(name: str, *, offered: bool = False):
    """rclpy QoSProfile of a QoS profile name (QOS_PROFILES) or of a topic name in TOPICS:
    the profile our nodes use on it, or with `offered` what a publisher of an input
    topic in this package offers (replay)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    if name in TOPICS:
        name = TOPICS[name].publisher_qos if offered else TOPICS[name].qos
    spec = QOS_PROFILES[name]
    return QoSProfile(
        history={"keep_last": HistoryPolicy.KEEP_LAST,
                 "keep_all": HistoryPolicy.KEEP_ALL}[spec.history], depth=spec.depth,
        reliability={"reliable": ReliabilityPolicy.RELIABLE,
                     "best_effort": ReliabilityPolicy.BEST_EFFORT}[spec.reliability],
        durability={"volatile": DurabilityPolicy.VOLATILE,
                    "transient_local": DurabilityPolicy.TRANSIENT_LOCAL}[spec.durability])


def message_class(msgtype: str):
    """rclpy class of a type name such as "sensor_msgs/msg/Imu" (or "pkg/Name");
    MessageAdapterError(reason "wrong_type") when no such type is installed."""
    parts = str(msgtype).split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    try:
        if len(parts) != 3 or parts[1] != "msg":
            raise ValueError("not pkg/msg/Name")
        return KIT._class("/".join(parts))
    except (ImportError, AttributeError, ValueError) as exc:
        raise MessageAdapterError(f"unknown message type {msgtype!r} ({exc})",
                                  reason="wrong_type") from exc


__all__ = sorted(_api) + ["KIT", "message_class", "qos_profile"]
