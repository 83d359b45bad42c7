"""RViz markers (visualization_msgs/MarkerArray) and diagnostics (DiagnosticArray).

Markers, all in ``map`` (x east, y north, z = -depth, metres):
- `profile_markers`: namespace ``profile/<label>``, id 0: one LINE_LIST, a stick plot,
  one segment per bin with an estimate from (x0, y0, -depth) to
  (x0 + u*s, y0 + v*s, -depth), s = `arrow_scale_s` (metres of stick per m/s); (x0, y0)
  is the glider position of `state` when given, else the map origin. The sticks start on
  the vertical through the glider, so each points along its current. A profile with no
  estimate sends DELETE for the id, so a stale one never lingers. Colour per label. One
  marker, not an ARROW per bin: at a 200x replay 81 arrows per update were most of the
  estimator node's CPU (building and serialising ~80 Marker messages).

Diagnostics: one DiagnosticStatus per message, values as KeyValue strings (ints as
digits, floats with 9 significant digits, bools true/false); keys in docs/topics.md.
"""

from __future__ import annotations

import math

import numpy as np

from glider_adcp_nav.types import CurrentProfile

from .convert import adapts, expect_type, header, stamp_from_time_s
from .errors import MessageAdapterError
from .navigation import _point
from .topics import MAP_FRAME

MARKER = "visualization_msgs/msg/Marker"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
LINE_LIST = 5
ADD, DELETE = 0, 2
LEVELS = {"OK": 0, "WARN": 1, "ERROR": 2, "STALE": 3}
#: RGBA per profile label.
LABEL_COLOURS = {"descent": (0.2, 0.4, 1.0, 1.0), "ascent": (1.0, 0.3, 0.2, 1.0),
                 "combined": (0.2, 0.8, 0.3, 1.0), "window": (1.0, 0.85, 0.1, 1.0),
                 "prior": (0.6, 0.6, 0.6, 0.8)}


def _colour(kit, rgba):
    return kit.make("std_msgs/msg/ColorRGBA", r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def _pose(kit, position=(0.0, 0.0, 0.0)):
    return kit.make("geometry_msgs/msg/Pose", position=_point(kit, *position),
                    orientation=kit.make("geometry_msgs/msg/Quaternion", x=0.0, y=0.0,
                                         z=0.0, w=1.0))


def _scale(kit, scale):
    return kit.make("geometry_msgs/msg/Vector3", x=scale[0], y=scale[1], z=scale[2])


def _marker(kit, hdr, ns, marker_id, kind, action, *, scale, colour, pose, points=()):
    return kit.make(MARKER, header=hdr, ns=ns, id=int(marker_id), type=kind, action=action,
                    pose=pose, scale=scale, color=colour, points=list(points),
                    frame_locked=False)


def profile_markers(kit, profile: CurrentProfile, state=None, *, frame_id: str = MAP_FRAME,
                    arrow_scale_s: float = 1000.0, arrow_width_m: float = 5.0):
    """MarkerArray with the profile's stick plot (see module docstring)."""
    if not (math.isfinite(arrow_scale_s) and arrow_scale_s > 0 and math.isfinite(arrow_width_m)
            and arrow_width_m > 0):
        raise MessageAdapterError(f"arrow scale {arrow_scale_s!r} s and width "
                                  f"{arrow_width_m!r} m must be finite and > 0",
                                  reason="invalid_value", msgtype=MARKER_ARRAY)
    x0, y0 = (state.east_m, state.north_m) if state is not None else (0.0, 0.0)
    u = np.asarray(profile.velocity_east_m_s, float)
    v = np.asarray(profile.velocity_north_m_s, float)
    keep = np.isfinite(u) & np.isfinite(v)
    # Segment k: points 2k (on the glider's vertical) and 2k + 1 (the tip).
    n = int(keep.sum())
    xyz = np.empty((3, 2 * n))
    xyz[0, 0::2], xyz[1, 0::2] = x0, y0
    xyz[0, 1::2], xyz[1, 1::2] = x0 + u[keep] * arrow_scale_s, y0 + v[keep] * arrow_scale_s
    xyz[2] = np.repeat(-np.asarray(profile.depth_m, float)[keep], 2)
    points = kit.points(*xyz.tolist())
    sticks = _marker(kit, header(kit, profile.time_s, frame_id), f"profile/{profile.label}", 0,
                     LINE_LIST, ADD if points else DELETE, points=points, pose=_pose(kit),
                     scale=_scale(kit, (arrow_width_m, 0.0, 0.0)),
                     colour=_colour(kit, LABEL_COLOURS[profile.label]))
    return kit.make(MARKER_ARRAY, markers=[sticks])


# --- diagnostics -------------------------------------------------------------------------

def _level(value) -> int:
    if isinstance(value, (bytes, bytearray)) and len(value) == 1:
        value = value[0]
    if isinstance(value, str):
        if value.upper() not in LEVELS:
            raise MessageAdapterError(f"diagnostic level {value!r} is not one of "
                                      f"{list(LEVELS)}", reason="invalid_value",
                                      msgtype=DIAGNOSTIC_ARRAY)
        return LEVELS[value.upper()]
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool) \
            and 0 <= int(value) <= 3:
        return int(value)
    raise MessageAdapterError(f"diagnostic level {value!r} is not 0..3 or a level name",
                              reason="invalid_value", msgtype=DIAGNOSTIC_ARRAY)


def format_value(value) -> str:
    """A diagnostic value as text: bool true/false, int digits, float 9 significant
    digits (nan/inf as such) or, from 1e6 to 1e12 (times since the epoch), to the
    millisecond in fixed point (9 significant digits of a 2024 time are 10 s), anything
    else str()."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return f"{value:.3f}" if 1e6 <= abs(value) < 1e12 else format(value, ".9g")
    return str(value)


def diagnostics_to_msg(kit, name: str, level, message: str, values: dict,
                       stamp=None, *, hardware_id: str = ""):
    """DiagnosticArray with one status. `level`: 0..3, b'\\x01' (rclpy constant) or
    "OK"/"WARN"/"ERROR"/"STALE". `stamp`: measurement time in float s (None: zero
    stamp, meaning "no measurement yet")."""
    if stamp is None:
        hdr = kit.make("std_msgs/msg/Header",
                       stamp=kit.make("builtin_interfaces/msg/Time", sec=0, nanosec=0),
                       frame_id="")
    else:
        hdr = kit.make("std_msgs/msg/Header", stamp=stamp_from_time_s(kit, stamp), frame_id="")
    kv = [kit.make("diagnostic_msgs/msg/KeyValue", key=str(k), value=format_value(v))
          for k, v in dict(values).items()]
    status = kit.make("diagnostic_msgs/msg/DiagnosticStatus", level=kit.byte(_level(level)),
                      name=str(name), message=str(message), hardware_id=str(hardware_id),
                      values=kv)
    return kit.make(DIAGNOSTIC_ARRAY, header=hdr, status=[status])


@adapts(DIAGNOSTIC_ARRAY)
def diagnostics_from_msg(msg) -> list[dict]:
    """[{name, level (int), message, hardware_id, values: {key: str}}] of a DiagnosticArray."""
    expect_type(msg, DIAGNOSTIC_ARRAY)
    return [{"name": str(s.name), "level": _level(s.level), "message": str(s.message),
             "hardware_id": str(s.hardware_id),
             "values": {str(kv.key): str(kv.value) for kv in s.values}} for s in msg.status]
