"""The topic table of docs/topics.md, in code: names, message types, frames, QoS.

Nodes create publishers/subscriptions from `TOPICS` and `QOS_PROFILES`; the bag writer
and reader use the same names. Names are relative (a node namespace such as ``/sg171``
prefixes them) except ``/diagnostics``; `topic_name(name, namespace)` gives the
absolute name used in bags.
"""

from __future__ import annotations

from typing import NamedTuple


class TopicSpec(NamedTuple):
    """(message type, default frame_id, QoS profile name) of one topic."""

    msgtype: str
    frame_id: str
    qos: str


class QosSpec(NamedTuple):
    """A QoS profile by value."""

    reliability: str  # "reliable" | "best_effort"
    durability: str  # "volatile" | "transient_local"
    history: str  # "keep_last" | "keep_all"
    depth: int  # keep_last depth (0 with keep_all)


#: QoS profiles by name. "input": reliable keep-all, so a replay flood or a long
#: post-dive solve never drops a measurement silently; "stream": periodic outputs, a
#: short history; "latched": once-per-dive outputs a late subscriber (the estimator for
#: `prior_profile`, RViz) must still receive.
QOS_PROFILES = {
    "input": QosSpec("reliable", "volatile", "keep_all", 0),
    "stream": QosSpec("reliable", "volatile", "keep_last", 50),
    "latched": QosSpec("reliable", "transient_local", "keep_last", 1),
    "diagnostics": QosSpec("reliable", "volatile", "keep_last", 50),
}

ADCP_ENSEMBLE = "adcp/ensemble"
ATTITUDE = "attitude"
PRESSURE = "pressure"
TTW_VELOCITY = "ttw_velocity"
GPS_FIX = "gps/fix"
CURRENT_PROFILE = "current_profile"
CURRENT_PROFILE_TABLE = "current_profile/table"
ODOMETRY = "odometry"
FIX = "fix"
DIVE_PROFILES = "dive/profiles"
DIVE_PROFILES_TABLE = "dive/profiles/table"
DIVE_PATH = "dive/path"
PRIOR_PROFILE = "prior_profile"
MARKERS = "markers"
DIAGNOSTICS = "/diagnostics"

MAP_FRAME = "map"
BASE_FRAME = "base_link"
GPS_FRAME = "gps"

TOPICS: dict[str, TopicSpec] = {
    # inputs
    ADCP_ENSEMBLE: TopicSpec("sensor_msgs/msg/PointCloud2", MAP_FRAME, "input"),
    ATTITUDE: TopicSpec("sensor_msgs/msg/Imu", BASE_FRAME, "input"),
    PRESSURE: TopicSpec("sensor_msgs/msg/FluidPressure", BASE_FRAME, "input"),
    TTW_VELOCITY: TopicSpec("geometry_msgs/msg/TwistWithCovarianceStamped", MAP_FRAME, "input"),
    GPS_FIX: TopicSpec("sensor_msgs/msg/NavSatFix", GPS_FRAME, "input"),
    # outputs
    CURRENT_PROFILE: TopicSpec("sensor_msgs/msg/PointCloud2", MAP_FRAME, "stream"),
    CURRENT_PROFILE_TABLE: TopicSpec("std_msgs/msg/Float64MultiArray", "", "stream"),
    ODOMETRY: TopicSpec("nav_msgs/msg/Odometry", MAP_FRAME, "stream"),
    FIX: TopicSpec("sensor_msgs/msg/NavSatFix", BASE_FRAME, "stream"),
    DIVE_PROFILES: TopicSpec("sensor_msgs/msg/PointCloud2", MAP_FRAME, "latched"),
    DIVE_PROFILES_TABLE: TopicSpec("std_msgs/msg/Float64MultiArray", "", "latched"),
    DIVE_PATH: TopicSpec("nav_msgs/msg/Path", MAP_FRAME, "latched"),
    PRIOR_PROFILE: TopicSpec("sensor_msgs/msg/PointCloud2", MAP_FRAME, "latched"),
    MARKERS: TopicSpec("visualization_msgs/msg/MarkerArray", MAP_FRAME, "stream"),
    DIAGNOSTICS: TopicSpec("diagnostic_msgs/msg/DiagnosticArray", "", "diagnostics"),
}

#: The input topics and the DiveRecord stream each one fills.
INPUT_STREAMS = {ADCP_ENSEMBLE: "ensembles", ATTITUDE: "attitudes", PRESSURE: "depths",
                 TTW_VELOCITY: "ttw", GPS_FIX: "gps_fixes"}


def topic_name(name: str, namespace: str = "") -> str:
    """Absolute topic name of `name` under `namespace` ("" or "sg171" or "/sg171").

    Absolute names (``/diagnostics``) ignore the namespace, as in ROS name resolution.
    """
    if name.startswith("/"):
        return name
    ns = namespace.strip("/")
    return f"/{ns}/{name}" if ns else f"/{name}"
