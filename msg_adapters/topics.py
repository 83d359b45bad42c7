"""The topic table of docs/topics.md, in code: names, message types, frames, QoS.

Nodes create publishers/subscriptions from `TOPICS` and `QOS_PROFILES`; the bag writer
and reader use the same names. Names are relative (a node namespace such as ``/sg171``
prefixes them) except ``/diagnostics``; `topic_name(name, namespace)` gives the
absolute name used in bags.
"""

from __future__ import annotations

from typing import NamedTuple


class TopicSpec(NamedTuple):
    """(message type, default frame_id, QoS profile name) of one topic.

    `qos` is the profile our nodes use on the topic (subscriptions for inputs,
    publishers for outputs); `offered_qos` (default: the same) is what a publisher of an
    input topic in this package offers (the replay node, bags' metadata).
    """

    msgtype: str
    frame_id: str
    qos: str
    offered_qos: str = ""

    @property
    def publisher_qos(self) -> str:
        return self.offered_qos or self.qos


class QosSpec(NamedTuple):
    """A QoS profile by value."""

    reliability: str  # "reliable" | "best_effort"
    durability: str  # "volatile" | "transient_local"
    history: str  # "keep_last" | "keep_all"
    depth: int  # keep_last depth (0 with keep_all)


#: QoS profiles by name (docs/topics.md "QoS profiles"). "sensor": what the nodes'
#: input subscriptions request by default, the sensor-data profile (best effort,
#: volatile) so that best-effort and reliable publishers both connect, with a history of
#: 100 instead of 5 so a driver's burst of up to ~100 messages is not dropped (a larger
#: one loses its oldest without a count: best effort; a driver that bursts should
#: publish reliable and the topic's override ask for keep_all); overridable per topic by the
#: ``qos_overrides.<topic>.subscription.*`` parameters. "input": what our own
#: publishers of inputs offer (replay, bags): reliable keep-all, so a replay flood
#: loses nothing to a reliable subscriber; "stream": periodic outputs, a short
#: history; "latched": once-per-dive outputs a late subscriber (the estimator for
#: `prior_profile`, RViz) must still receive.
QOS_PROFILES = {
    "sensor": QosSpec("best_effort", "volatile", "keep_last", 100),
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
PRIOR_HANDOVER = "prior_handover"
DATUM = "datum"
MARKERS = "markers"
DIAGNOSTICS = "/diagnostics"

MAP_FRAME = "map"
BASE_FRAME = "base_link"
GPS_FRAME = "gps"

TOPICS: dict[str, TopicSpec] = {
    # inputs
    ADCP_ENSEMBLE: TopicSpec("sensor_msgs/msg/PointCloud2", MAP_FRAME, "sensor", "input"),
    ATTITUDE: TopicSpec("sensor_msgs/msg/Imu", BASE_FRAME, "sensor", "input"),
    PRESSURE: TopicSpec("sensor_msgs/msg/FluidPressure", BASE_FRAME, "sensor", "input"),
    TTW_VELOCITY: TopicSpec("geometry_msgs/msg/TwistWithCovarianceStamped", MAP_FRAME,
                            "sensor", "input"),
    GPS_FIX: TopicSpec("sensor_msgs/msg/NavSatFix", GPS_FRAME, "sensor", "input"),
    # outputs
    CURRENT_PROFILE: TopicSpec("sensor_msgs/msg/PointCloud2", MAP_FRAME, "stream"),
    CURRENT_PROFILE_TABLE: TopicSpec("std_msgs/msg/Float64MultiArray", "", "stream"),
    ODOMETRY: TopicSpec("nav_msgs/msg/Odometry", MAP_FRAME, "stream"),
    FIX: TopicSpec("sensor_msgs/msg/NavSatFix", BASE_FRAME, "stream"),
    DIVE_PROFILES: TopicSpec("sensor_msgs/msg/PointCloud2", MAP_FRAME, "latched"),
    DIVE_PROFILES_TABLE: TopicSpec("std_msgs/msg/Float64MultiArray", "", "latched"),
    DIVE_PATH: TopicSpec("nav_msgs/msg/Path", MAP_FRAME, "latched"),
    PRIOR_PROFILE: TopicSpec("sensor_msgs/msg/PointCloud2", MAP_FRAME, "latched"),
    PRIOR_HANDOVER: TopicSpec("std_msgs/msg/Float64MultiArray", "", "latched"),
    DATUM: TopicSpec("sensor_msgs/msg/NavSatFix", MAP_FRAME, "latched"),
    MARKERS: TopicSpec("visualization_msgs/msg/MarkerArray", MAP_FRAME, "stream"),
    DIAGNOSTICS: TopicSpec("diagnostic_msgs/msg/DiagnosticArray", "", "diagnostics"),
}

#: Every output topic (what the recorder records by default).
OUTPUT_TOPICS = tuple(name for name, spec in TOPICS.items() if spec.qos != "sensor")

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
