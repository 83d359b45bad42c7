"""msg_adapters: the only place converting ROS messages <-> glider_adcp_nav core types.

Two front ends with the same function names, one implementation (`convert` and the
output modules, building messages through a kit from `kits`):

- `msg_adapters.ros`: rclpy message classes (nodes).
- `msg_adapters.bag`: rosbags type-store classes (bag I/O without rclpy).

This package module imports neither: it re-exports the kit-free API (errors, the topic
table, time conversions, PointCloud2 helpers). The contract is docs/topics.md.
"""

from .convert import (
                      ENSEMBLE_FIELDS,
                      time_ns_from_stamp,
                      time_ns_from_time_s,
                      time_s_from_stamp,
                      time_s_from_time_ns,
)
from .errors import REASONS, MessageAdapterError
from .fields import pack_columns, read_columns
from .kits import RclpyKit, RosbagsKit, msgtype_of
from .topics import (
                      INPUT_STREAMS,
                      OUTPUT_TOPICS,
                      QOS_PROFILES,
                      TOPICS,
                      QosSpec,
                      TopicSpec,
                      topic_name,
)

__all__ = [
    "ENSEMBLE_FIELDS", "INPUT_STREAMS", "MessageAdapterError", "OUTPUT_TOPICS", "QOS_PROFILES",
    "QosSpec",
    "REASONS", "RclpyKit", "RosbagsKit", "TOPICS", "TopicSpec", "msgtype_of", "pack_columns",
    "read_columns", "time_ns_from_stamp", "time_ns_from_time_s", "time_s_from_stamp",
    "time_s_from_time_ns", "topic_name",
]
