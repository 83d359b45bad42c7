"""The sliding window's settings and what it returns (`sliding_window` is the estimator).

`SlidingWindowConfig`: the state-space model's settings (`state_space_model`) plus the
window's own (size, priors between dives, forecast, input checks); `AddOutcome`: the
verdict on one sample; `WindowEstimate` (with `InnovationStats`): one solve's result.
docs/method.md section 6.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..config import setting
from ..input_checks import InputCheckConfig, Rejection
from ..types import CurrentProfile, GliderState
from .state_space_model import StateSpaceConfig

__all__ = ["AddOutcome", "InnovationStats", "SlidingWindowConfig", "WindowEstimate"]


@dataclass(frozen=True)
class SlidingWindowConfig(StateSpaceConfig, InputCheckConfig):
    """The state-space model settings and the input plausibility limits (inherited: one
    copy of each default) plus the window."""

    max_depth_m: float = setting(
        1000.0, "deepest profile node of the window (a fixed, bounded depth grid; cells "
                "below it are dropped)", "m")
    # The batch's loss, process noise and ADCP sigma were chosen for post-dive profiles
    # (#15); the window keeps its own, calibrated onboard (bench/bench_sliding_window.py).
    adcp_cell_noise_m_s: float = setting(
        0.025, "one-sigma noise of an ADCP cell velocity, each horizontal component "
               "(calibrated on the simulator: bench/bench_sliding_window.py "
               "--calibration)", "m/s")
    robust: bool = setting(False, "plain least squares (the Huber loss is batch only)")
    descent_ascent_profiles: bool = setting(
        False, "one profile (the ascent is not known before the window reaches it)")
    acceleration_psd_m2_s3: float = setting(
        1e-2, "spectral density q of the white acceleration of the constant-velocity "
              "model (StateSpaceConfig): loose, so that the window follows the velocity "
              "jumps at the surface and the bottom turn as they arrive", "m^2/s^3")
    # Two priors matter more onboard than after the dive: under water no GPS fixes the
    # level of the current, only the prior and the pre-dive surface drift (which carries
    # windage and a surface layer the deep water does not share) do. Both defaults were
    # chosen on surfacing errors over simulated missions and the shared real dives
    # (docs/method.md, "Onboard priors"); the batch keeps its own, GPS-anchored ones.
    profile_prior_std_m_s: float = setting(
        0.3, "prior on every profile bin (0 +- this) when no prior profile is given; with "
             "the first differences it is a current of ~0.08 m/s std correlated over "
             "~150 m, which keeps the first dive's level from following the surface drift "
             "alone", "m/s")
    prior_drift_m_s_per_sqrt_h: float = setting(
        0.01, "growth of a prior profile's (the previous dive's) uncertainty with its age, "
              "depth-coherent: variance += this^2 per hour. Onboard the previous dive's "
              "GPS-anchored profile is a better guide to the level under water than the "
              "surface drift, so it is trusted more than in the batch", "m/s/sqrt(h)")
    surface_layer_std_m_s: float = setting(
        0.02, "prior std of the surface-layer velocity w (per component) until a post-dive "
              "hand-over measured it: at the surface the glider drifts with u_o(0) + w. "
              "Tight on the first dive (nothing is known of w yet, and the drift is then "
              "the best guide to the level); later dives start w from the hand-over, so "
              "the drift informs w and the surface track rather than the level under "
              "water. 0 = no w (docs/method.md §6)", "m/s")
    post_dive_surface_layer_std_m_s: float = setting(
        0.3, "prior std of w in the post-dive smoother that makes the hand-over: with GPS "
             "at both ends of the dive it measures w from the drift against the "
             "GPS-anchored profile", "m/s")
    window_s: float = setting(
        300.0, "longest time span of the states kept in the window (older ones are "
               "marginalised)", "s")
    max_window_states: int = setting(
        64, "most time nodes kept in the window (bounds memory and work: the information "
            "matrix holds (J + 2 + ns (this + 1))^2 complex numbers: J depth nodes, a, the "
            "surface layer w, ns = 2 or 3 unknowns per node)")
    max_gap_s: float = setting(
        43200.0, "a gap between samples longer than this (longer than any dive) restarts "
                 "the state, the profile kept as a prior, instead of filling it with "
                 "nodes: it bounds the filling nodes of one gap to max_gap_s / "
                 "time_step_s", "s")
    ttw_scale_change_std: float = setting(
        0.05, "dive-to-dive change of the TTW scale a (each of Re a, Im a): added in "
              "quadrature to the std of a scale handed over by the post-dive solution", "")
    surface_layer_change_m_s: float = setting(
        0.1, "dive-to-dive change of the surface-layer velocity w (per component): added "
             "in quadrature to the std of a w handed over by the post-dive solution",
        "m/s")

    level_change_prior_m_s_per_sqrt_h: float = setting(
        0.05, "rate of the random walk of the current's level from one dive to the next "
              "that the reported uncertainty assumes until the mission's own post-dive "
              "profiles show a change (then their mean observed rate); only the part "
              "beyond prior_drift is added, to the reported covariance, never to the "
              "estimate: no row under water measures the level. Chosen by "
              "leave-one-mission-out cross validation of the surfacing log score; 0 = "
              "off (docs/method.md §6, \"Reported uncertainty\")", "m/s/sqrt(h)")

    forecast_model: str = setting(
        "tidal", "change model of the current's level from one dive to the next, applied "
                 "to the post-dive profile handed over (forecast.MODELS: persistence, "
                 "smoothing, trend, tidal -- the profile as solved until the hand-overs "
                 "span tidal_min_span_h, 24 h; none = the profile as solved with the "
                 "prior_drift age inflation). Chosen by leave-one-mission-out cross "
                 "validation on 14-dive missions (docs/method.md §6, \"Forecast\")")
    forecast_trend_damping: float = setting(
        0.5, "share of the last dive-to-dive slope of the level the trend forecast "
             "carries forward (0 = persistence, 1 = straight-line extrapolation)")
    forecast_smoothing: float = setting(
        0.5, "weight of the newest post-dive level in the smoothing forecast")
    forecast_prior_weight: float = setting(
        2.0, "how many observed dive-to-dive forecast errors the prior_drift variance "
             "counts as in the forecast's learned level variance")

    def forecast_settings(self):
        """The hand-over's `forecast.ForecastSettings`, or None (forecast_model none)."""
        from .forecast import ForecastSettings

        if self.forecast_model == "none":
            return None
        return ForecastSettings(self.forecast_model, self.forecast_trend_damping,
                                self.forecast_smoothing,
                                self.prior_drift_m_s_per_sqrt_h ** 2,
                                self.forecast_prior_weight)

    def model_config(self) -> StateSpaceConfig:
        """The shared model settings as a StateSpaceConfig (for the batch solve of the
        same model, e.g. the post-dive smoother on the window's depth grid)."""
        return StateSpaceConfig(**{f.name: getattr(self, f.name)
                                   for f in StateSpaceConfig.fields()})

    def post_dive_config(self, base: StateSpaceConfig | None = None) -> StateSpaceConfig:
        """The post-dive smoother's settings for the hand-over: the batch's own
        (GPS-anchored) settings (`base`, default `StateSpaceConfig()`; e.g. the post-dive
        node's statespace.*) with this window's measurement model -- its loss, process
        noise and ADCP sigma, one profile, its surface-layer unknown -- so that the
        hand-over's a, w and profile come from the model the window carries on with.
        (With the batch's post-dive choices of #15 instead, Huber, q = 1e-3 and 0.02
        m/s, `navigate`'s real later-dive median was 200 m, not 165 m, and its worst
        dive 2.28x the previous-DAC baseline, not 1.67x: docs/method.md section 12.)"""
        return (base or StateSpaceConfig()).replace(
            surface_layer_std_m_s=self.post_dive_surface_layer_std_m_s
            if self.surface_layer_std_m_s > 0 else 0.0,
            descent_ascent_profiles=False, robust=self.robust,
            acceleration_psd_m2_s3=self.acceleration_psd_m2_s3,
            adcp_cell_noise_m_s=self.adcp_cell_noise_m_s)

    def __post_init__(self):
        super().__post_init__()
        self.check("level_change_prior_m_s_per_sqrt_h",
                   0 <= self.level_change_prior_m_s_per_sqrt_h < math.inf,
                   "must be finite and >= 0 (0 = off)")
        self.check_positive("ttw_scale_change_std", "surface_layer_change_m_s",
                            "post_dive_surface_layer_std_m_s")
        self.check("ttw_scale_per_leg", not self.ttw_scale_per_leg,
                   "the sliding window estimates one TTW scale (a leg's scale is not "
                   "known before its end)")
        self.check("descent_ascent_profiles", not self.descent_ascent_profiles,
                   "the sliding window estimates one profile (the ascent's is not known "
                   "before the window reaches it)")
        self.check("max_depth_m", self.max_depth_m > 0,
                   "the window needs a fixed depth grid: give a depth > 0")
        self.check_limits()
        self.check_positive("window_s", "max_gap_s")
        self.check("robust", self.robust is False,
                   "the sliding window is plain least squares (robust is batch only)")
        self.check_integer("max_window_states", minimum=1)
        from .forecast import MODELS

        self.check("forecast_model", self.forecast_model in MODELS + ("none",),
                   f"must be one of {', '.join(MODELS + ('none',))}")
        self.check_positive("forecast_prior_weight")
        for name in ("forecast_trend_damping", "forecast_smoothing"):
            self.check(name, 0.0 <= getattr(self, name) <= 1.0, "must be in [0, 1]")


@dataclass(frozen=True)
class AddOutcome:
    """Result of an `add_*` call: accepted, or the rejection reason with a readable detail."""

    accepted: bool
    reason: Rejection | None = None
    detail: str = ""
    cells_dropped: int = 0

    def __bool__(self) -> bool:
        return self.accepted





@dataclass(frozen=True)
class InnovationStats:
    """Innovations of the newest measurements against the previous estimate (computed
    for an ensemble or fix only when `estimate()` was called since the previous one).

    Attributes:
        n_adcp: ensembles whose innovation was computed.
        last_adcp_rms_m_s: RMS per component of (measured - predicted) cell velocities of
            the last ensemble, m/s.
        mean_adcp_normalised_sq: running mean of (rms / adcp_cell_noise)^2 (about 1 or
            less when the noise levels are right).
        n_gps: fixes whose innovation was computed.
        last_gps_innovation_m: distance of the last fix from the predicted position, m.
    """

    n_adcp: int = 0
    last_adcp_rms_m_s: float = math.nan
    mean_adcp_normalised_sq: float = math.nan
    n_gps: int = 0
    last_gps_innovation_m: float = math.nan

    def with_ensemble(self, rms_m_s: float, cell_noise_m_s: float) -> InnovationStats:
        """These statistics after one more ensemble whose innovation RMS is `rms_m_s`."""
        n = self.n_adcp + 1
        nsq = (rms_m_s / cell_noise_m_s) ** 2
        mean = nsq if self.n_adcp == 0 else \
            self.mean_adcp_normalised_sq + (nsq - self.mean_adcp_normalised_sq) / n
        return replace(self, n_adcp=n, last_adcp_rms_m_s=rms_m_s,
                       mean_adcp_normalised_sq=mean)

    def with_fix(self, distance_m: float) -> InnovationStats:
        """These statistics after one more fix `distance_m` from its prediction."""
        return replace(self, n_gps=self.n_gps + 1,
                       last_gps_innovation_m=distance_m)


@dataclass(frozen=True, eq=False)
class WindowEstimate:
    """What `SlidingWindowEstimator.estimate()` returns.

    Attributes:
        state: the newest state (position, OTG velocity, 4x4 covariance, anchoring;
            depth = the last depth sample at or before it, 0 before the first one).
        profile: the current profile on the window's depth nodes (label "window"; NaN
            where neither ADCP cells nor a prior inform a bin).
        ttw_scale, ttw_heading_offset_rad, ttw_scale_std: |a|, -arg(a) (model minus true
            direction, as DiveSolution) and the std of a.
        innovation_stats: see InnovationStats.
        n_states: time nodes in the window now.
        window_time_s, window_east_m, window_north_m: smoothed positions of the window's
            nodes (oldest first).
        update_seconds: time spent in this solve (diagnostics only; not a clock input).
        ttw_scale_complex: a itself (complex); surface_layer_m_s: w (complex ENU m/s;
            None without a surface-layer unknown).
    """

    state: GliderState
    profile: CurrentProfile
    ttw_scale: float
    ttw_heading_offset_rad: float
    ttw_scale_std: float
    innovation_stats: InnovationStats
    n_states: int
    window_time_s: np.ndarray
    window_east_m: np.ndarray
    window_north_m: np.ndarray
    update_seconds: float
    ttw_scale_complex: complex = complex(math.nan, math.nan)
    surface_layer_m_s: complex | None = None
