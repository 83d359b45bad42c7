"""The common result of every post-dive estimator (`DiveSolution`).

One type for the global inverse (one or two profiles) and the state-space smoother,
so the CLI product writer, the post-dive node and the tests treat them alike.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..types import CurrentProfile


class SolutionStatus(str, enum.Enum):
    """Data-quality outcome of a solve (not an error: the estimate may still be usable)."""

    OK = "ok"
    #: No post-dive GPS fix (or only one anchoring fix): the ADCP and TTW rows are
    #: relative, so the absolute current level rests on the surface drift before the dive
    #: and the weak deep-current / profile prior; position std says how little is known.
    NO_POST_DIVE_FIX = "no_post_dive_fix"
    #: No GPS fix at all: positions are relative to the first sample, not anchored.
    NO_GPS = "no_gps"
    #: Too few ADCP observations to resolve a profile; the profile bins are NaN.
    TOO_FEW_ENSEMBLES = "too_few_ensembles"


@dataclass(frozen=True, eq=False)
class Track:
    """The glider's estimated track on the estimator's time grid (k samples).

    Positions are metres east/north of the datum (the pre-dive GPS fix, unless the
    solution says otherwise); velocities m/s; std are one-sigma.
    """

    time_s: np.ndarray
    glider_depth_m: np.ndarray
    east_m: np.ndarray
    north_m: np.ndarray
    east_std_m: np.ndarray
    north_std_m: np.ndarray
    velocity_otg_east_m_s: np.ndarray
    velocity_otg_north_m_s: np.ndarray
    velocity_ttw_east_m_s: np.ndarray
    velocity_ttw_north_m_s: np.ndarray

    def __post_init__(self):
        n = np.asarray(self.time_s).shape
        for name in self.__dataclass_fields__:
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != n:
                raise ValueError(f"Track.{name}: shape {a.shape} != time_s shape {n}")
            object.__setattr__(self, name, a)


@dataclass(frozen=True, eq=False)
class DiveSolution:
    """What a post-dive estimator returns.

    Attributes:
        method: "inverse", "inverse2" or "statespace".
        profiles: ("combined",) for one profile, ("descent", "ascent") for two.
        track: the estimated track with uncertainty.
        datum_latitude_deg, datum_longitude_deg: origin of east/north (NaN if none).
        ttw_scale: estimated multiplier of the flight model's TTW speed (1 = trusted).
        ttw_heading_offset_rad: estimated heading error of the TTW model: model direction
            minus true direction of motion through the water, rad, ENU counter-clockwise
            (-arg(a) for the complex TTW scale a; same convention as DiveTruth).
        adcp_residual_rms_m_s: RMS of the ADCP-row residuals (both components), m/s.
        n_ensembles, n_observations: ADCP ensembles and valid cells used.
        solve_seconds: wall time of assembly + solve.
        status: data-quality outcome.
        settings: the configuration used (for product metadata).
        diagnostics: further figures (e.g. robust-loss iterations, chi2 scale).
    """

    method: str
    profiles: tuple[CurrentProfile, ...]
    track: Track
    datum_latitude_deg: float
    datum_longitude_deg: float
    ttw_scale: float
    ttw_heading_offset_rad: float
    adcp_residual_rms_m_s: float
    n_ensembles: int
    n_observations: int
    solve_seconds: float
    status: SolutionStatus = SolutionStatus.OK
    settings: Mapping[str, object] = field(default_factory=dict)
    diagnostics: Mapping[str, float] = field(default_factory=dict)

    def profile(self, label: str) -> CurrentProfile:
        for p in self.profiles:
            if p.label == label:
                return p
        raise KeyError(f"no {label!r} profile in this {self.method} solution "
                       f"(has {[p.label for p in self.profiles]})")
