"""Skill of an estimate against simulator ground truth (`DiveTruth`): RMSE and coverage.

Definitions used by the tests, the bench and ``process --truth``:
- position error: the estimated east/north minus the true position expressed in the
  *estimate's* frame (its datum, the reported pre-dive fix), over the submerged part of
  the track (between the true submerge and surface times). Without a datum the true
  track is shifted to agree at the first node (positions are then relative).
- profile error: each estimated profile against the true current at each depth when the
  glider passed it ("descent"/"ascent"); a "combined" profile against the mean of the
  two; over the bins the estimate reports (finite) within the true profile's depths.
- RMSE is of the horizontal vector: sqrt(mean(d_east^2 + d_north^2)).
- coverage: fraction of |error / std| < 1.96, over east and north components together.
"""

from __future__ import annotations

import math

import numpy as np

from ..geodesy import LocalTangentPlane
from ..types import CurrentProfile, iso_utc
from .result import DiveSolution, Track

Z95 = 1.959963984540054


def true_positions(truth, time_s, datum_latitude_deg: float, datum_longitude_deg: float):
    """(east, north) true positions at `time_s` in the frame of the given datum (m)."""
    east, north = truth.position_at(np.asarray(time_s, dtype=float))
    if not (math.isfinite(datum_latitude_deg) and math.isfinite(datum_longitude_deg)):
        return east, north
    true_plane = LocalTangentPlane(truth.datum_latitude_deg, truth.datum_longitude_deg)
    plane = LocalTangentPlane(datum_latitude_deg, datum_longitude_deg)
    return plane.to_enu(*true_plane.to_geodetic(east, north))


def position_errors(track: Track, truth, datum_latitude_deg: float,
                    datum_longitude_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """(complex error east + i north, submerged mask) at the track's nodes."""
    te, tn = true_positions(truth, track.time_s, datum_latitude_deg, datum_longitude_deg)
    err = (track.east_m - te) + 1j * (track.north_m - tn)
    if not (math.isfinite(datum_latitude_deg) and math.isfinite(datum_longitude_deg)):
        err = err - err[0]
    submerged = (track.time_s >= truth.submerge_time_s) & (track.time_s <= truth.surface_time_s)
    return err, submerged


def truth_mismatch(truth, record) -> str | None:
    """Why `truth` (a DiveTruth) is not the truth of `record`'s dive (its submerged
    interval overlaps less than half of the record's), or None: another dive's truth
    would give a profile RMSE against the wrong currents and no position RMSE."""
    t0, t1 = record.submerged_interval_s
    overlap = min(t1, truth.surface_time_s) - max(t0, truth.submerge_time_s)
    if overlap >= 0.5 * (t1 - t0):
        return None
    return (f"the truth's dive is submerged from {iso_utc(truth.submerge_time_s)} to "
            f"{iso_utc(truth.surface_time_s)}, this dive from {iso_utc(t0)} to "
            f"{iso_utc(t1)}: not this dive's truth")


def position_rmse(track: Track, truth, datum_latitude_deg: float,
                  datum_longitude_deg: float) -> float:
    """Vector RMSE (m) of the submerged track."""
    err, sub = position_errors(track, truth, datum_latitude_deg, datum_longitude_deg)
    return float(np.sqrt(np.mean(np.abs(err[sub]) ** 2)))


def position_z_scores(track: Track, truth, datum_latitude_deg: float,
                      datum_longitude_deg: float) -> np.ndarray:
    """Errors / std of both components at the submerged nodes."""
    err, sub = position_errors(track, truth, datum_latitude_deg, datum_longitude_deg)
    return np.concatenate([err.real[sub] / track.east_std_m[sub],
                           err.imag[sub] / track.north_std_m[sub]])


def true_profile(truth, label: str, depth_m) -> tuple[np.ndarray, np.ndarray]:
    """(east, north) true current at `depth_m` for a profile label (NaN outside)."""
    z = np.asarray(depth_m, dtype=float)
    legs = ("descent", "ascent") if label == "combined" else (label,)
    east = np.mean([np.interp(z, truth.profile_depth_m,
                              getattr(truth, f"{leg}_velocity_east_m_s"),
                              left=np.nan, right=np.nan) for leg in legs], axis=0)
    north = np.mean([np.interp(z, truth.profile_depth_m,
                               getattr(truth, f"{leg}_velocity_north_m_s"),
                               left=np.nan, right=np.nan) for leg in legs], axis=0)
    return east, north


def profile_errors(profile: CurrentProfile, truth) -> tuple[np.ndarray, np.ndarray]:
    """(complex error, std) at the bins the profile reports within the truth's depths."""
    te, tn = true_profile(truth, profile.label, profile.depth_m)
    ok = np.isfinite(profile.velocity_east_m_s) & np.isfinite(te) & np.isfinite(tn)
    err = (profile.velocity_east_m_s - te) + 1j * (profile.velocity_north_m_s - tn)
    std = profile.std_east_m_s + 1j * profile.std_north_m_s
    return err[ok], std[ok]


def profile_rmse(profiles, truth) -> float:
    """Vector RMSE (m/s) over all bins of the given profile(s)."""
    if isinstance(profiles, CurrentProfile):
        profiles = (profiles,)
    err = np.concatenate([profile_errors(p, truth)[0] for p in profiles])
    return float(np.sqrt(np.mean(np.abs(err) ** 2))) if err.size else math.nan


def profile_z_scores(profiles, truth) -> np.ndarray:
    if isinstance(profiles, CurrentProfile):
        profiles = (profiles,)
    out = []
    for p in profiles:
        err, std = profile_errors(p, truth)
        out += [err.real / std.real, err.imag / std.imag]
    return np.concatenate(out)


def coverage(z_scores) -> float:
    """Fraction of the z-scores inside the 95 % interval."""
    z = np.asarray(z_scores, dtype=float)
    return float(np.mean(np.abs(z) < Z95)) if z.size else math.nan


def solution_skill(solution: DiveSolution, truth) -> dict[str, float]:
    """Profile and position RMSE and 95 % coverage of a solution against the truth."""
    lat, lon = solution.datum_latitude_deg, solution.datum_longitude_deg
    return {
        "profile_rmse_m_s": profile_rmse(solution.profiles, truth),
        "position_rmse_m": position_rmse(solution.track, truth, lat, lon),
        "profile_coverage_95": coverage(profile_z_scores(solution.profiles, truth)),
        "position_coverage_95": coverage(position_z_scores(solution.track, truth, lat, lon)),
    }
