"""The next dive's prior profile from this dive's post-dive solutions (pure, no ROS).

Shared by the post-dive node and the offline `navigate` command, so the graph and the
offline run hand the sliding window the same prior.
"""

from __future__ import annotations

import math

import numpy as np

from ..types import CurrentProfile


def prior_from_solutions(inverse, statespace, method: str = "statespace",
                         time_s: float | None = None) -> CurrentProfile:
    """The profile labelled "prior": the state-space smoother's combined profile, or
    (``method="inverse2"``) the inverse-variance mean of the descent and ascent profiles.

    A bin that only one of descent/ascent constrains takes that one's value and std.
    `time_s` (the surfacing fix that ended the dive) stamps the prior when later than
    the solution's own time: the estimator node applies the prior after the samples up
    to its stamp, so it must not precede the fix.
    """
    if method == "statespace":
        source = statespace.profiles[0]
        stamp = source.time_s if time_s is None else max(source.time_s, time_s)
        return CurrentProfile(stamp, source.depth_m, source.velocity_east_m_s,
                              source.velocity_north_m_s, source.std_east_m_s,
                              source.std_north_m_s, source.observation_count, label="prior")
    if method != "inverse2":
        raise ValueError(f"unknown prior method {method!r}")
    down, up = inverse.profile("descent"), inverse.profile("ascent")
    components = []
    for vel, std in (("velocity_east_m_s", "std_east_m_s"),
                     ("velocity_north_m_s", "std_north_m_s")):
        v = np.vstack([getattr(down, vel), getattr(up, vel)])
        s = np.vstack([getattr(down, std), getattr(up, std)])
        w = np.where(np.isfinite(v) & np.isfinite(s) & (s > 0), 1.0 / np.square(s), 0.0)
        total = w.sum(axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(total > 0, (w * np.nan_to_num(v)).sum(axis=0) / total, np.nan)
            sigma = np.where(total > 0, 1.0 / np.sqrt(total), np.nan)
        components += [mean, sigma]
    stamp = max(down.time_s, up.time_s, -math.inf if time_s is None else time_s)
    return CurrentProfile(stamp, down.depth_m, components[0],
                          components[2], components[1], components[3],
                          down.observation_count + up.observation_count, label="prior")
