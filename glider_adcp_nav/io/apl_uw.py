"""Comparison with the APL-UW inverse products stored in Seaglider files (``ad2cp_inv_*``).

- `profile_rms_difference`: RMS vector difference between one of our profiles and
  theirs on *their* depth grid, over the depths where both have a value.
- `read_like_apl_uw` + `apl_uw_inverse_config`: our reader and two-profile inverse set
  to mimic the APL-UW real-time processing (``ad2cp_inverse6``-style weights):

  =========================  =================================  ===========================
  theirs                     meaning                            ours (sigma = 0.05 m/s)
  =========================  =================================  ===========================
  W_MEAS = 1                 ADCP rows, ~1/(0.05 m/s)           adcp_noise_m_s = sigma
  dz = 5 m                   profile grid                       depth_bin_m = 5
  W_MODEL = 0                flight model not used              ttw_noise_m_s = 1 (no
                                                                information), no TTW scale
  OCN_SMOOTH = 2             2 * (u[i-1] - 2u[i] + u[i+1]) / dz ocean_smoothness_m_s =
                                                                sigma * dz / 2
  VEH_SMOOTH = 1             second difference of the TTW       glider_smoothness_m_s =
                             velocity per 60 s step             sigma (ours acts on u_g)
  W_OCN_DNUP = 10            (u_down - u_up) * 10 / dz at       bottom_match_m_s =
                             every depth                        sigma * dz / 10 over the
                                                                whole depth range
  W_DAC = 5                  mean velocity between the fixes    gps_error_m = sigma / 5 *
                             = GPS displacement / time          T / sqrt(2), T = fix span
  W_SURFACE = 1              TTW = 0 near the surface           surface_drift_noise_m_s =
                                                                sigma
  =========================  =================================  ===========================

  Reader: the ADCP velocities as in the file (``heading_reference="file"``: their
  real-time code applies no declination and no compass re-referencing) and
  `qc.apl_uw_qc_config` (their CleanADCP thresholds).

Differences that remain: they solve for the TTW velocity with smoothness on it, we for
the over-ground velocity; they take one more GPS fix from the next dive's file; their
time grid is regular (60 s), ours the ensemble times plus gap fillers.
"""

from __future__ import annotations

import math

import numpy as np

from ..dive import DiveRecord
from ..qc import apl_uw_qc_config
from ..types import CurrentProfile
from .seaglider import SeagliderDive, SeagliderReference, read_seaglider_dive

#: The measurement error their unit ADCP weight stands for (their comment: W_MEAS ~ 1/0.05).
APL_UW_MEASUREMENT_NOISE_M_S = 0.05
APL_UW_DEPTH_BIN_M = 5.0


def read_like_apl_uw(path) -> SeagliderDive:
    """Read a dive with the APL-UW real-time processing's choices (module docstring)."""
    return read_seaglider_dive(path, apl_uw_qc_config(), heading_reference="file")


def apl_uw_inverse_config(record: DiveRecord,
                          sigma_m_s: float = APL_UW_MEASUREMENT_NOISE_M_S):
    """An `InverseConfig` weighting the rows like the APL-UW inverse (module docstring).

    The GPS error depends on the dive: their constraint is on the mean velocity between
    the pre- and post-dive fixes, ours on positions, so the equivalent per-fix error
    grows with the time between the fixes. Needs both fixes (raises ValueError).
    """
    from ..estimators.inverse import InverseConfig

    pre, post = record.pre_dive_fix, record.post_dive_fix
    if pre is None or post is None:
        raise ValueError("the APL-UW mimic needs a pre- and a post-dive GPS fix")
    span_s = post.time_s - pre.time_s
    dz = APL_UW_DEPTH_BIN_M
    return InverseConfig(
        adcp_noise_m_s=sigma_m_s, depth_bin_m=dz, ttw_noise_m_s=1.0, fit_ttw_scale=False,
        ocean_smoothness_m_s=sigma_m_s * dz / 2.0, glider_smoothness_m_s=sigma_m_s,
        bottom_match_m_s=sigma_m_s * dz / 10.0, bottom_match_range_m=1.0e4,
        surface_drift_noise_m_s=sigma_m_s,
        gps_error_m=sigma_m_s / 5.0 * span_s / math.sqrt(2.0))


def profile_rms_difference(profile: CurrentProfile, reference: SeagliderReference,
                           label: str) -> tuple[float, int]:
    """(RMS of |our - their| velocity vector, m/s; number of depths compared).

    Our profile is interpolated linearly onto their depths within the span of our
    finite bins (no extrapolation); depths where either is NaN are left out. NaN and 0
    when nothing overlaps.
    """
    z, east, north = reference.profile(label)
    ok = np.isfinite(profile.velocity_east_m_s) & np.isfinite(profile.velocity_north_m_s)
    if ok.sum() < 2:
        return math.nan, 0
    d = profile.depth_m[ok]
    ours_e = np.interp(z, d, profile.velocity_east_m_s[ok], left=np.nan, right=np.nan)
    ours_n = np.interp(z, d, profile.velocity_north_m_s[ok], left=np.nan, right=np.nan)
    both = np.isfinite(ours_e) & np.isfinite(ours_n) & np.isfinite(east) & np.isfinite(north)
    n = int(both.sum())
    if not n:
        return math.nan, 0
    diff2 = (ours_e - east)[both] ** 2 + (ours_n - north)[both] ** 2
    return float(np.sqrt(np.mean(diff2))), n
