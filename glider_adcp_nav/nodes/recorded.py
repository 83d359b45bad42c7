"""Reading what the graph published from a recorded bag (rosbags, no rclpy).

`read_graph_outputs` decodes the recorder's bag into core types: the estimator's
odometry states, window profiles and diagnostics, the post-dive node's profiles, path
and prior (odometry in the recorded `datum` in effect when it was published).
`surfacing_estimate` picks the estimate the glider had on surfacing: the first odometry
stamped at the post-dive fix (estimator_node publishes the window carried there just
before it takes the fix), the same rule as `glider-adcp-nav navigate`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import DataFileError


@dataclass
class GraphOutputs:
    odometry: list = field(default_factory=list)          # GliderState, publication order
    window_profiles: list = field(default_factory=list)   # CurrentProfile ("window")
    dive_profiles: list = field(default_factory=list)     # tuple of CurrentProfile per dive
    paths: list = field(default_factory=list)             # (time_s, east_m, north_m) arrays
    priors: list = field(default_factory=list)            # CurrentProfile ("prior")
    diagnostics: dict = field(default_factory=dict)       # node -> last status dict
    counts: dict = field(default_factory=dict)            # topic -> messages


def _relative(topic: str) -> str:
    for name in ("current_profile/table", "current_profile", "odometry", "fix", "datum",
                 "dive/profiles/table", "dive/profiles", "dive/path", "prior_profile",
                 "markers", "/diagnostics"):
        if topic == name or topic.endswith("/" + name.lstrip("/")):
            return name
    return topic


def read_graph_outputs(path, datum_deg: tuple[float, float]) -> GraphOutputs:
    """Decode a recorded output bag. `datum_deg`: the estimator's map datum (lat, lon),
    needed to give the odometry states their geodetic anchor."""
    from msg_adapters import bag as adapters
    from msg_adapters import time_s_from_stamp

    from ..io.bag import iter_bag_raw

    out = GraphOutputs()
    current = datum_deg   # the estimator moves its datum at each end-of-dive fix
    for topic, msgtype, _t, data in iter_bag_raw(path):
        name = _relative(topic)
        out.counts[name] = out.counts.get(name, 0) + 1
        try:
            msg = adapters.deserialize(data, msgtype)
        except Exception as exc:  # rosbags raises assorted errors on malformed CDR
            raise DataFileError(path, f"undecodable {topic} message: {exc}") from exc
        if name == "datum":
            current = adapters.datum_from_navsatfix(msg, frame_id=None)[1:]
        elif name == "odometry":
            out.odometry.append(adapters.state_from_odometry(
                msg, datum_latitude_deg=current[0], datum_longitude_deg=current[1]))
        elif name == "current_profile":
            out.window_profiles.append(adapters.profile_from_cloud(msg))
        elif name == "dive/profiles":
            out.dive_profiles.append(adapters.profiles_from_cloud(msg))
        elif name == "prior_profile":
            out.priors.append(adapters.profile_from_cloud(msg))
        elif name == "dive/path":
            t = np.array([time_s_from_stamp(p.header.stamp) for p in msg.poses])
            e = np.array([p.pose.position.x for p in msg.poses])
            n = np.array([p.pose.position.y for p in msg.poses])
            out.paths.append((t, e, n))
        elif name == "/diagnostics":
            for status in adapters.diagnostics_from_msg(msg):
                node = status["name"].split(":")[0].rsplit("/", 1)[-1]
                out.diagnostics[node] = status
    return out


def surfacing_estimate(states, fix):
    """(lat, lon, state) of the estimate on surfacing at `fix` (NaNs, None if none): the
    first state at the fix's time (the estimator publishes its prediction there before
    taking the fix), else the newest before it carried to the fix."""
    at = [s for s in states if s.time_s == fix.time_s]
    before = [s for s in states if s.time_s < fix.time_s]
    if not at and not before:
        return math.nan, math.nan, None
    state = at[0] if at else before[-1]
    lat, lon = state.position_at(fix.time_s)
    return lat, lon, state
