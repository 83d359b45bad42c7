"""Configuration dataclasses of the nodes themselves (pure Python, no rclpy).

The estimators' own settings (`SlidingWindowConfig`, `InverseConfig`,
`StateSpaceConfig`) live with the estimators; these hold what only a node needs
(datum, frames, timing). Both become ROS parameters (`runtime.declare_config`) and
config/*.yaml keys (`params.render_params_yaml`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..config import ConfigBase, setting


def check_datum(config: ConfigBase) -> None:
    """Both datum coordinates NaN (first GPS fix) or both valid."""
    config.check("datum_latitude_deg", math.isnan(config.datum_latitude_deg)
                 or abs(config.datum_latitude_deg) < 89.0, "NaN or within 89 deg of the equator")
    config.check("datum_longitude_deg", math.isnan(config.datum_longitude_deg)
                 or abs(config.datum_longitude_deg) <= 180.0, "NaN or in [-180, 180]")
    config.check("datum_longitude_deg",
                 math.isnan(config.datum_latitude_deg) == math.isnan(config.datum_longitude_deg),
                 "set both datum coordinates or neither")


@dataclass(frozen=True)
class NodeInputConfig(ConfigBase):
    """What every node that takes the input topics needs: the map datum, the latitude of
    the pressure -> depth conversion, and the time-ordering of inputs across topics."""

    datum_latitude_deg: float = setting(
        math.nan, "latitude of the map-frame origin; NaN = the first GPS fix seen", "deg")
    datum_longitude_deg: float = setting(
        math.nan, "longitude of the map-frame origin; NaN = the first GPS fix seen", "deg")
    pressure_latitude_deg: float = setting(
        45.0, "latitude for pressure -> depth before any GPS fix (and without a datum); "
              "afterwards the first fix's latitude is used (45 = io.bag's fallback)", "deg")
    reorder_window_s: float = setting(
        10.0, "inputs are held this long (measurement time) and taken in time order: the "
              "tolerated skew between topics (a replay at rate R skews by R x the wall delay)",
        "s")
    idle_flush_s: float = setting(
        0.5, "take every held input once no message has arrived for this long (wall)", "s")
    future_tolerance_s: float = setting(
        600.0, "inputs stamped more than this ahead of the node clock are rejected as "
               "'future' (one such stamp would otherwise make every later input 'late'); "
               "covers clock offsets and /clock lagging the messages in a fast replay", "s")

    def __post_init__(self):
        check_datum(self)
        self.check("pressure_latitude_deg", abs(self.pressure_latitude_deg) <= 90.0,
                   "must be in [-90, 90]")
        self.check_positive("reorder_window_s", allow_zero=True)
        self.check_positive("idle_flush_s", "future_tolerance_s")


@dataclass(frozen=True)
class EstimatorNodeConfig(NodeInputConfig):
    map_frame: str = setting("map", "frame_id of the local ENU frame")
    base_frame: str = setting("base_link", "child_frame_id of odometry (glider body)")
    diagnostics_period_s: float = setting(1.0, "period of /diagnostics (wall clock)", "s")
    publish_period_s: float = setting(
        0.0, "minimum measurement time between output updates (0 = after every ADCP "
             "ensemble and GPS fix)", "s")
    checkpoint_path: str = setting(
        "", "file the window state is saved to (atomically) and resumed from after a "
            "restart; empty = no checkpoints")
    checkpoint_period_s: float = setting(
        30.0, "save the checkpoint at most this often (wall clock) while inputs arrive",
        "s")
    checkpoint_resume_gap_s: float = setting(
        900.0, "resume from the checkpoint only if the first input after the start is at "
               "most this much later (measurement time) than its newest state: the same "
               "dive; otherwise start cold", "s")

    def __post_init__(self):
        super().__post_init__()
        self.check_positive("publish_period_s", allow_zero=True)
        self.check_positive("checkpoint_period_s", "checkpoint_resume_gap_s")
        self.check_positive("diagnostics_period_s")


@dataclass(frozen=True)
class PostDiveNodeConfig(NodeInputConfig):
    end_of_dive_depth_m: float = setting(
        10.0, "a dive ends at the first GPS fix after the glider was deeper than this", "m")
    map_frame: str = setting("map", "frame_id of dive/profiles and dive/path")
    prior_method: str = setting(
        "statespace", "which solution's profile becomes the next dive's prior: "
                      "statespace (combined profile) or inverse2 (mean of descent/ascent)")
    max_samples_per_dive: int = setting(
        500000, "bound on the samples buffered for one dive (memory); more are rejected")
    diagnostics_period_s: float = setting(1.0, "period of /diagnostics (wall clock)", "s")

    def __post_init__(self):
        super().__post_init__()
        self.check_positive("end_of_dive_depth_m", "diagnostics_period_s")
        self.check("prior_method", self.prior_method in ("statespace", "inverse2"),
                   "must be statespace or inverse2")
        self.check_integer("max_samples_per_dive", minimum=1)
