"""The hand-over from one dive's post-dive solutions to the next dive (pure, no ROS).

Shared by the post-dive node and the offline `navigate` command, so the graph and the
offline run hand the sliding window the same prior: the profile, the TTW scale and the
surface layer (surface drift minus the submerged current), all from the same post-dive
solution. A short/trim dive is flagged and does not hand over its scale (docs/method.md
§6, "Hand-over"; a forecast of the level across dives is the window's own, "Forecast").
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..types import CurrentProfile

#: A dive shallower than this (m) or with fewer ADCP ensembles than MIN_SCALE_ENSEMBLES
#: is a short/trim dive: its TTW scale (fitted over a few minutes of flight, often at
#: trim settings) must not seed the next deep dive's.
MIN_SCALE_DEPTH_M = 100.0
MIN_SCALE_ENSEMBLES = 30


@dataclass(frozen=True, eq=False)
class Handover:
    """What a finished dive hands the next one.

    profile: the prior profile (label "prior"); ttw_scale / ttw_scale_std: the complex
    TTW scale a of the same solution and its std (None: a short dive, keep the window's
    own); surface_layer / surface_layer_std_m_s: the surface-layer velocity (m/s, complex
    ENU: surface drift minus the current at the top of the profile) and its std (None:
    not estimated); short_dive: the flag. (A forecast of the level across dives is the
    window's own, from the profiles it is handed: `forecast.LevelHistory`.)
    """

    profile: CurrentProfile
    ttw_scale: complex | None = None
    ttw_scale_std: float = math.nan
    surface_layer: complex | None = None
    surface_layer_std_m_s: float = math.nan
    short_dive: bool = False

    @property
    def scalars(self) -> HandoverScalars:
        """What the hand-over carries besides its profile (the `prior_handover` topic)."""
        return HandoverScalars(self.profile.time_s, self.ttw_scale, self.ttw_scale_std,
                               self.surface_layer, self.surface_layer_std_m_s,
                               self.short_dive)


@dataclass(frozen=True)
class HandoverScalars:
    """The scalars of a `Handover` without its profile, stamped with the profile's time
    (s): what the post-dive node publishes next to ``prior_profile`` (fields and None
    as in `Handover`)."""

    time_s: float
    ttw_scale: complex | None = None
    ttw_scale_std: float = math.nan
    surface_layer: complex | None = None
    surface_layer_std_m_s: float = math.nan
    short_dive: bool = False

    def with_profile(self, profile: CurrentProfile) -> Handover:
        """The whole hand-over: these scalars and `profile` (the one of the same time)."""
        fields = dataclasses.asdict(self)
        del fields["time_s"]
        return Handover(profile, **fields)


def is_short_dive(max_depth_m: float, n_ensembles: int) -> bool:
    """A short/trim dive (module constants)."""
    return max_depth_m < MIN_SCALE_DEPTH_M or n_ensembles < MIN_SCALE_ENSEMBLES


def handover_from_solutions(inverse, statespace, method: str = "statespace",
                            time_s: float | None = None,
                            max_depth_m: float = math.inf) -> Handover:
    """The hand-over of one dive: `prior_from_solutions` plus the state-space
    solution's TTW scale and surface layer (when it estimated one)."""
    profile = prior_from_solutions(inverse, statespace, method, time_s)
    short = is_short_dive(max_depth_m, statespace.n_ensembles)
    diag = statespace.diagnostics
    scale = None if short else complex(diag["ttw_scale_re"], diag["ttw_scale_im"])
    layer = None
    if "surface_layer_east_m_s" in diag:
        layer = complex(diag["surface_layer_east_m_s"], diag["surface_layer_north_m_s"])
    return Handover(profile, scale, float(diag["ttw_scale_std"]), layer,
                    float(diag.get("surface_layer_std_m_s", math.nan)), short)


def prior_from_solutions(inverse, statespace, method: str = "statespace",
                         time_s: float | None = None) -> CurrentProfile:
    """The profile labelled "prior": the state-space smoother's combined profile, or
    (``method="inverse2"``, or a state space with descent and ascent profiles) the
    inverse-variance mean of the descent and ascent profiles.

    A bin that only one of descent/ascent constrains takes that one's value and std;
    where both do, the std is that of the weighted mean with the legs' errors fully
    correlated (a bound: they share the data near the bottom and are tied there).
    `time_s` (the surfacing fix that ended the dive) stamps the prior when later than
    the solution's own time: the estimator node applies the prior after the samples up
    to its stamp, so it must not precede the fix.
    """
    if method not in ("statespace", "inverse2"):
        raise ValueError(f"unknown prior method {method!r}")
    solution = inverse if method == "inverse2" else statespace
    if len(solution.profiles) == 1:
        source = solution.profiles[0]
        stamp = source.time_s if time_s is None else max(source.time_s, time_s)
        return CurrentProfile(stamp, source.depth_m, source.velocity_east_m_s,
                              source.velocity_north_m_s, source.std_east_m_s,
                              source.std_north_m_s, source.observation_count, label="prior")
    down, up = solution.profile("descent"), solution.profile("ascent")
    components = []
    for vel, std in (("velocity_east_m_s", "std_east_m_s"),
                     ("velocity_north_m_s", "std_north_m_s")):
        v = np.vstack([getattr(down, vel), getattr(up, vel)])
        s = np.vstack([getattr(down, std), getattr(up, std)])
        w = np.where(np.isfinite(v) & np.isfinite(s) & (s > 0), 1.0 / np.square(s), 0.0)
        total = w.sum(axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            share = w / total
            mean = np.where(total > 0, (share * np.nan_to_num(v)).sum(axis=0), np.nan)
            # The legs' errors are correlated (they share the data near the bottom and
            # are tied there): the std of the weighted mean as if fully correlated, a
            # bound (as if independent, 1 / sqrt(total), it read up to sqrt(2) too small).
            sigma = np.where(total > 0, (share * np.nan_to_num(s)).sum(axis=0), np.nan)
        components += [mean, sigma]
    stamp = max(down.time_s, up.time_s, -math.inf if time_s is None else time_s)
    return CurrentProfile(stamp, down.depth_m, components[0],
                          components[2], components[1], components[3],
                          down.observation_count + up.observation_count, label="prior")
