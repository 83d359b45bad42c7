"""The paper's consistency check on a real dive: two estimators, the same data.

Without ground truth, the two-profile inverse and the state space are compared with
each other (docs/method.md section 13):
- profile RMS difference: when both have the same legs (descent and ascent, the
  defaults of both), each leg against the same leg, pooled: the RMS of the vector
  difference over the (leg, depth bin) pairs where both have a finite value. Otherwise
  (a one-profile solution) each solution's legs averaged bin by bin (where only one leg
  has a value, that leg), compared over the bins where both have a value. (Averaging
  legs that both have compares, at a bin only one of them resolves, one leg with the
  mean of two: like with unlike.)
- DAC difference: |difference| of the dive-averaged currents, each the trapezoid time
  mean of u_g - u_p (the ocean velocity at the glider) over the submerged interval.
Both are in m/s. Large values mean the two models read the dive differently, so neither
profile shape can be trusted without more evidence.
"""

from __future__ import annotations

import math

import numpy as np

from . import grids
from .result import DiveSolution


def dive_averaged_current(solution: DiveSolution, submerged_interval_s) -> complex:
    """Time mean (m/s, east + i north) of the ocean velocity at the glider, u_g - u_p,
    over the submerged interval (trapezoid on the track's nodes inside it); NaN when
    fewer than two nodes lie inside."""
    tr = solution.track
    t0, t1 = submerged_interval_s
    inside = (tr.time_s >= t0) & (tr.time_s <= t1)
    if inside.sum() < 2:
        return complex(math.nan, math.nan)
    u = (tr.velocity_otg_east_m_s - tr.velocity_ttw_east_m_s) \
        + 1j * (tr.velocity_otg_north_m_s - tr.velocity_ttw_north_m_s)
    w = grids.trapezoid_weights(tr.time_s[inside])
    return complex(w @ u[inside] / w.sum())


def leg_mean_profile(solution: DiveSolution) -> tuple[np.ndarray, np.ndarray]:
    """(depth m, complex velocity m/s) of a solution's profiles averaged bin by bin (a
    bin with one finite leg takes that leg); profiles must share a depth grid."""
    depth = solution.profiles[0].depth_m
    vel = np.array([p.velocity_east_m_s + 1j * p.velocity_north_m_s
                    for p in solution.profiles])
    ok = np.isfinite(vel)
    n = ok.sum(axis=0)
    mean = np.where(n > 0, np.where(ok, vel, 0).sum(axis=0) / np.maximum(n, 1), np.nan)
    return depth, mean


def _velocity(profile) -> np.ndarray:
    return profile.velocity_east_m_s + 1j * profile.velocity_north_m_s


def _differences(za, va, zb, vb) -> np.ndarray:
    """a - b at a's depths where both are finite (b interpolated linearly inside its
    finite span)."""
    ok = np.isfinite(vb)
    if ok.sum() < 2:
        return np.zeros(0, complex)
    vb_a = np.interp(za, zb[ok], vb[ok].real, left=np.nan, right=np.nan) \
        + 1j * np.interp(za, zb[ok], vb[ok].imag, left=np.nan, right=np.nan)
    both = np.isfinite(va) & np.isfinite(vb_a)
    return va[both] - vb_a[both]


def profile_rms_difference(a: DiveSolution, b: DiveSolution) -> tuple[float, int]:
    """(RMS |a - b| of the profiles, m/s; bins compared): leg by leg when both have the
    same profile labels, else of the leg-mean profiles (module docstring); `b` is
    interpolated linearly onto `a`'s depths inside its finite span. NaN and 0 when
    nothing overlaps."""
    labels_a = [p.label for p in a.profiles]
    if len(labels_a) > 1 and labels_a == [p.label for p in b.profiles]:
        diffs = [_differences(pa.depth_m, _velocity(pa), pb.depth_m, _velocity(pb))
                 for pa, pb in zip(a.profiles, b.profiles)]
        d = np.concatenate(diffs)
    else:
        d = _differences(*leg_mean_profile(a), *leg_mean_profile(b))
    if d.size == 0:
        return math.nan, 0
    return float(np.sqrt(np.mean(np.abs(d) ** 2))), int(d.size)


def consistency(inverse2: DiveSolution, statespace: DiveSolution,
                submerged_interval_s) -> dict[str, float]:
    """The summary keys of the check (module docstring): profile RMS and DAC difference
    (m/s), the bins compared and each estimator's own DAC east/north (m/s; named
    estimated_dac_* as in the product: `dac_*` there is GPS minus flight model)."""
    rms, n = profile_rms_difference(inverse2, statespace)
    dac_i = dive_averaged_current(inverse2, submerged_interval_s)
    dac_s = dive_averaged_current(statespace, submerged_interval_s)
    return {
        "consistency_profile_rms_m_s": rms,
        "consistency_dac_difference_m_s": float(abs(dac_i - dac_s)),
        "consistency_bins_compared": float(n),
        "estimated_dac_east_m_s_inverse2": dac_i.real,
        "estimated_dac_north_m_s_inverse2": dac_i.imag,
        "estimated_dac_east_m_s_statespace": dac_s.real,
        "estimated_dac_north_m_s_statespace": dac_s.imag,
    }

