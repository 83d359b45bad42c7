"""Configuration dataclasses of the nodes themselves (pure Python, no rclpy).

The estimators' own settings (`SlidingWindowConfig`, `InverseConfig`,
`StateSpaceConfig`) live with the estimators; these hold what only a node needs
(datum, frames, timing). Both become ROS parameters (`runtime.declare_config`) and
config/*.yaml keys (`params.render_params_yaml`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from msg_adapters.navigation import DEFAULT_ATTITUDE_STD_RAD, DEFAULT_DEPTH_STD_M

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
    """What every node that takes the input topics needs: the map datum, the frames and
    the surface pressure of the inputs, the latitude of the pressure -> depth
    conversion, the time-ordering of inputs across topics, and the diagnostics rules."""

    datum_latitude_deg: float = setting(
        math.nan, "latitude of the map-frame origin; NaN = the first GPS fix seen "
                  "(estimator) or the `datum` topic (post-dive)", "deg")
    datum_longitude_deg: float = setting(
        math.nan, "longitude of the map-frame origin; NaN = as datum_latitude_deg", "deg")
    end_of_dive_depth_m: float = setting(
        10.0, "a dive ends at the first GPS fix after the glider was deeper than this (the "
              "post-dive node solves it; the estimator moves its map datum there unless "
              "datum_*_deg fix it)", "m", minimum=0.0)
    pressure_latitude_deg: float = setting(
        45.0, "latitude for pressure -> depth before any GPS fix (and without a datum); "
              "afterwards the first fix's latitude is used (45 = io.bag's fallback)", "deg",
        minimum=-90.0, maximum=90.0)
    pressure_offset_pa: float = setting(
        101325.0, "surface pressure subtracted from FluidPressure.fluid_pressure (absolute "
                  "pressure) to get sea pressure; 101325 = one standard atmosphere, 0 for "
                  "a driver that publishes sea pressure", "Pa", minimum=0.0, maximum=2e5)
    reorder_window_s: float = setting(
        10.0, "inputs are held this long (measurement time) and taken in time order: the "
              "tolerated skew between topics (a replay at rate R skews by R x the wall delay)",
        "s", minimum=0.0)
    idle_flush_s: float = setting(
        0.5, "take every held input once no message has arrived for this long (wall)", "s",
        minimum=0.0)
    adcp_frame: str = setting("map", "frame_id required on adcp/ensemble (ENU axes of the "
                                     "cell velocities); empty = any")
    attitude_frame: str = setting("base_link", "frame_id required on attitude; empty = any")
    pressure_frame: str = setting("base_link", "frame_id required on pressure; empty = any")
    ttw_frame: str = setting("map", "frame_id required on ttw_velocity (ENU axes); "
                                    "empty = any")
    gps_frame: str = setting("gps", "frame_id required on gps/fix; empty = any")
    diagnostics_period_s: float = setting(1.0, "period of /diagnostics (wall clock)", "s",
                                          minimum=0.0)
    rejection_window_messages: int = setting(
        200, "diagnostics: the rejection rate is taken over the last this many input "
             "messages", minimum=1)
    rejection_warn_fraction: float = setting(
        0.1, "diagnostics: WARN when more than this fraction of the last "
             "rejection_window_messages inputs was rejected", minimum=0.0, maximum=1.0,
        dynamic=True)
    stale_input_s: float = setting(
        300.0, "diagnostics: ERROR when, submerged, no ADCP ensemble, TTW or depth sample "
               "was taken for this long (measurement time, against the newest input), or no "
               "input at all arrived for this long (wall clock)", "s", minimum=0.0,
        dynamic=True)
    submerged_depth_m: float = setting(
        5.0, "diagnostics: the glider counts as submerged below this depth", "m",
        minimum=0.0, dynamic=True)
    future_tolerance_s: float = setting(
        600.0, "inputs stamped more than this ahead of the node clock are rejected as "
               "'future' (one such stamp would otherwise make every later input 'late'); "
               "covers clock offsets and /clock lagging the messages in a fast replay", "s",
        minimum=0.0)

    def __post_init__(self):
        check_datum(self)
        self.check("pressure_latitude_deg", abs(self.pressure_latitude_deg) <= 90.0,
                   "must be in [-90, 90]")
        self.check_positive("reorder_window_s", "pressure_offset_pa", allow_zero=True)
        self.check_positive("idle_flush_s", "diagnostics_period_s", "stale_input_s",
                            "submerged_depth_m", "future_tolerance_s", "end_of_dive_depth_m")
        self.check_integer("rejection_window_messages", minimum=1)
        self.check("rejection_warn_fraction", 0.0 <= self.rejection_warn_fraction <= 1.0,
                   "must be in [0, 1]")
        for name in ("adcp_frame", "attitude_frame", "pressure_frame", "ttw_frame",
                     "gps_frame"):
            self.check(name, isinstance(getattr(self, name), str), "must be a string")

    def input_frames(self) -> dict[str, str | None]:
        """stream -> required frame_id (None: any)."""
        frames = {"ensembles": self.adcp_frame, "attitudes": self.attitude_frame,
                  "depths": self.pressure_frame, "ttw": self.ttw_frame,
                  "gps_fixes": self.gps_frame}
        return {stream: frame or None for stream, frame in frames.items()}


@dataclass(frozen=True)
class EstimatorNodeConfig(NodeInputConfig):
    map_frame: str = setting("map", "frame_id of the local ENU frame (odometry, profiles, "
                                    "markers, datum; also required on prior_profile)")
    base_frame: str = setting("base_link", "child_frame_id of odometry (glider body)")
    fix_frame: str = setting("base_link", "frame_id of the estimated position on fix")
    default_depth_std_m: float = setting(
        DEFAULT_DEPTH_STD_M, "depth one-sigma used in odometry/fix when the pressure input "
                             "states no variance", "m", minimum=0.0)
    default_attitude_std_rad: float = setting(
        DEFAULT_ATTITUDE_STD_RAD, "attitude one-sigma per axis used in odometry when the "
                                  "attitude input states no covariance", "rad", minimum=0.0)
    publish_period_s: float = setting(
        0.0, "minimum measurement time between output updates (0 = after every ADCP "
             "ensemble and GPS fix)", "s", minimum=0.0, dynamic=True)
    profile_period_s: float = setting(
        60.0, "minimum measurement time between publications of the window profile "
              "(current_profile, its table, the markers), which a pilot reads over "
              "minutes; odometry and fix follow every update, and a GPS fix publishes "
              "the profile too (0 = with every update)", "s", minimum=0.0, dynamic=True)
    checkpoint_path: str = setting(
        "", "file the window state is saved to (atomically) and resumed from after a "
            "restart; empty = no checkpoints")
    checkpoint_period_s: float = setting(
        30.0, "save the checkpoint this often (wall clock) if samples were taken since "
              "the last save: a kill loses at most this much input",
        "s", minimum=0.0)
    checkpoint_resume_gap_s: float = setting(
        900.0, "resume from the checkpoint only if the first input after the start is at "
               "most this much later (measurement time) than its newest state: the same "
               "dive; otherwise start cold", "s", minimum=0.0)
    handover_wait_s: float = setting(
        2.0, "prior_profile and prior_handover (the post-dive node publishes them "
             "together) wait this long (wall) for each other; then a profile is applied "
             "alone (the window keeps its own TTW scale and surface layer) and lone "
             "scalars are dropped, both counted", "s", minimum=0.0)

    def __post_init__(self):
        super().__post_init__()
        self.check_positive("publish_period_s", "profile_period_s", allow_zero=True)
        self.check_positive("default_depth_std_m", "default_attitude_std_rad")
        self.check_positive("checkpoint_period_s", "checkpoint_resume_gap_s",
                            "handover_wait_s")


@dataclass(frozen=True)
class PostDiveNodeConfig(NodeInputConfig):
    map_frame: str = setting("map", "frame_id of dive/profiles, dive/path and "
                                    "prior_profile (and required on datum)")
    prior_method: str = setting(
        "statespace", "which solution's profile becomes the next dive's prior: "
                      "statespace (combined profile) or inverse2 (mean of descent/ascent)")
    max_samples_per_dive: int = setting(
        500000, "bound on the samples buffered for one dive (memory); more are rejected",
        minimum=1)
    handover_surface_layer_std_m_s: float = setting(
        0.3, "prior std of the surface layer w in the smoother that makes the hand-over "
             "(a second solve per dive with the default window's measurement model and "
             "one profile, as navigate does: the estimator's "
             "post_dive_surface_layer_std_m_s; dive/* keep the statespace.* model of "
             "process); 0 = no w", "m/s")

    def __post_init__(self):
        super().__post_init__()
        self.check_positive("handover_surface_layer_std_m_s", allow_zero=True)
        self.check("prior_method", self.prior_method in ("statespace", "inverse2"),
                   "must be statespace or inverse2")
        self.check_integer("max_samples_per_dive", minimum=1)
