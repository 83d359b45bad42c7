"""The error type of the message adapters.

`MessageAdapterError` is raised for every message that cannot become a core type (or a
core value that cannot become a message). It carries a short, stable `reason` key
(``"wrong_type"``, ``"missing_field"``, ``"wrong_frame_id"``, ``"bad_stamp"``,
``"wrong_fields"``, ``"length_mismatch"``, ``"empty"``, ``"invalid_value"``,
``"no_data"``) that nodes and the bag reader use to count rejected messages, and a
readable message naming the message type and field. When a core `ValidationError`
is the cause it is chained (``raise ... from exc``).
"""

from __future__ import annotations

from glider_adcp_nav.errors import GliderAdcpNavError

REASONS = ("wrong_type", "missing_field", "wrong_frame_id", "bad_stamp", "wrong_fields",
           "length_mismatch", "empty", "invalid_value", "no_data")


class MessageAdapterError(GliderAdcpNavError, ValueError):
    """A ROS message (or a value for one) is malformed.

    Attributes:
        reason: one of `REASONS`, a stable key for counters (diagnostics, bag reader).
        msgtype: the ROS type name involved (e.g. ``"sensor_msgs/msg/Imu"``), or "".
    """

    def __init__(self, message: str, *, reason: str = "invalid_value", msgtype: str = ""):
        if reason not in REASONS:
            raise ValueError(f"unknown MessageAdapterError reason {reason!r}")
        super().__init__(f"{msgtype}: {message}" if msgtype else message)
        self.reason = reason
        self.msgtype = msgtype
