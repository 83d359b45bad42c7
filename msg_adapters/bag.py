"""The rosbags front end: conversions between core types and rosbags message objects
(ROS 2 Jazzy type store), so bags are written and read without rclpy.

Same function names as `msg_adapters.ros` (see `frontend`), plus `serialize`/
`deserialize` (CDR) and `bag_qos(name)` (the rosbags Qos written into bag metadata).
"""

from __future__ import annotations

from rosbags.typesys import Stores, get_typestore

from .frontend import public_api
from .kits import RosbagsKit
from .topics import QOS_PROFILES, TOPICS

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
KIT = RosbagsKit(TYPESTORE)
_api = public_api(KIT)
globals().update(_api)


def serialize(msg) -> bytes:
    """CDR bytes of a rosbags message."""
    return bytes(TYPESTORE.serialize_cdr(msg, msg.__msgtype__))


def deserialize(data: bytes, msgtype: str):
    """rosbags message of CDR bytes (raises whatever rosbags raises on bad data)."""
    return TYPESTORE.deserialize_cdr(data, msgtype)


def bag_qos(name: str):
    """rosbags `Qos` of a QoS profile name or topic name, for bag metadata (so that
    `ros2 bag play` republishes latched topics as transient-local and inputs reliable):
    what a publisher of the topic offers."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    if name in TOPICS:
        name = TOPICS[name].publisher_qos
    spec = QOS_PROFILES[name]
    zero = QosTime(0, 0)
    history = {"keep_last": QosHistory.KEEP_LAST, "keep_all": QosHistory.KEEP_ALL}
    return Qos(history[spec.history], spec.depth,
               {"reliable": QosReliability.RELIABLE,
                "best_effort": QosReliability.BEST_EFFORT}[spec.reliability],
               {"volatile": QosDurability.VOLATILE,
                "transient_local": QosDurability.TRANSIENT_LOCAL}[spec.durability],
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)


__all__ = sorted(_api) + ["KIT", "TYPESTORE", "bag_qos", "deserialize", "serialize"]
