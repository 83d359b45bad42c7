"""Dead-reckoning baselines the window is judged against (docs/method.md §9).

1. `dead_reckon_model_only`: over-ground velocity = the flight model's TTW velocity.
2. `dead_reckon_with_dac`: TTW plus a uniform current, e.g. the previous dive's
   dive-averaged current (DAC) as the basestation computes it (`dive_averaged_current`).
3. scaled persistence: TTW times the ADCP near-cell speed ratio (`near_cell_ttw_ratio`),
   plus the previous dive's DAC recomputed with its own ratio.
4. surface-aware persistence: the same scaled TTW, the previous dive's *submerged*
   current under water and the measured pre-dive surface drift at the surface.

All integrate with the trapezoid rule from the pre-dive fix on the inverse's time nodes
(`estimation_time_grid`); the model velocity is 0 outside the submerged interval. They
carry no uncertainty model (position std NaN).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..dive import DiveRecord
from ..errors import EstimationError
from . import grids
from .observations import DiveInputs, anchor_index, estimation_time_grid, prepare
from .result import Track

#: Node spacing used when a record has fewer than two ensembles with data (s): the
#: flight-model sample interval of a Seaglider is 5-20 s.
DEFAULT_SPACING_S = 10.0
#: Model TTW speeds below this (m/s) give no usable near-cell ratio (stall, surface).
_MIN_RATIO_SPEED_M_S = 0.05
#: The surface drift is measured between surface fixes at least this far apart (s):
#: closer fixes divide GPS noise by too short a time.
MIN_DRIFT_INTERVAL_S = 120.0


@dataclass(frozen=True)
class DiveCurrents:
    """What one finished dive tells the next one's dead reckoning (m/s, complex ENU).

    basestation_dac: (x_post - x_pre - integral of scale * TTW) / (t_post - t_pre), the
        surface intervals included as the basestation does; submerged_current: the same
        displacement minus the measured surface drift, over the submerged time only
        (NaN when no drift was measured); surface_drift: pre-dive drift (NaN if none).
    """

    ttw_scale: float
    basestation_dac: complex
    submerged_current: complex
    surface_drift: complex


def near_cell_ttw_ratio(record: DiveRecord) -> float:
    """Median over ensembles of |ADCP water velocity in the cell nearest the glider| /
    |model TTW|: the near cell sees the water the glider flies through, so minus its
    velocity is the true TTW velocity (1.0 when no ensemble gives a ratio)."""
    inputs = prepare(record)
    if inputs.cell_time_s.size == 0:
        return 1.0
    z_g = record.glider_depth_at(inputs.cell_time_s)
    ratios = []
    for ens in np.unique(inputs.cell_ensemble):
        sel = np.flatnonzero(inputs.cell_ensemble == ens)
        near = sel[np.argmin(np.abs(inputs.cell_depth_m[sel] - z_g[sel]))]
        p, uncovered = inputs.model_ttw(inputs.cell_time_s[near])
        if not uncovered and abs(p) > _MIN_RATIO_SPEED_M_S:
            ratios.append(abs(inputs.cell_velocity[near]) / abs(p))
    return float(np.median(ratios)) if ratios else 1.0


def surface_drift(record: DiveRecord) -> complex:
    """Pre-dive surface drift (m/s, complex ENU) from the earliest surface fix before the
    pre-dive fix, at least MIN_DRIFT_INTERVAL_S earlier; NaN when there is none."""
    pre = record.pre_dive_fix
    if pre is None:
        return complex(math.nan, math.nan)
    earlier = [f for f in record.gps_fixes if f.time_s <= pre.time_s - MIN_DRIFT_INTERVAL_S]
    if not earlier:
        return complex(math.nan, math.nan)
    first = earlier[0]
    plane = prepare(record).plane
    e, n = plane.to_enu(first.latitude_deg, first.longitude_deg)
    return -complex(float(e), float(n)) / (pre.time_s - first.time_s)


def _grid_and_ttw(inputs: DiveInputs):
    """The fix-to-fix time nodes and the model TTW on them (0 at the surface)."""
    grid = estimation_time_grid(inputs, DEFAULT_SPACING_S).time_s
    return grid, inputs.model_ttw(grid)[0]


def dive_currents(record: DiveRecord, ttw_scale: float = 1.0) -> DiveCurrents:
    """The currents of a finished dive with its TTW scaled by `ttw_scale`.

    Raises EstimationError without both a pre- and a post-dive fix."""
    inputs = prepare(record)
    if inputs.anchor != "pre" or inputs.other_fix is None:
        raise EstimationError("the dive-averaged current needs a pre- and a post-dive GPS "
                              "fix")
    grid, p = _grid_and_ttw(inputs)
    j0 = anchor_index(grid, inputs)
    j1 = int(np.argmin(np.abs(grid - inputs.other_fix.time_s)))
    span = slice(j0, j1 + 1)
    through_water = ttw_scale * (grids.trapezoid_weights(grid[span]) @ p[span])
    displacement = inputs.other_fix_position - through_water
    total_s = grid[j1] - grid[j0]
    sub0, sub1 = record.submerged_interval_s
    drift = surface_drift(record)
    surface_s = (sub0 - grid[j0]) + (grid[j1] - sub1)
    submerged = (displacement - drift * surface_s) / (sub1 - sub0)
    return DiveCurrents(ttw_scale, complex(displacement / total_s), complex(submerged),
                        drift)


def dive_averaged_current(record: DiveRecord) -> tuple[float, float]:
    """Dive-averaged current (east, north) m/s from the two fixes and the flight model
    (the basestation's DAC: unscaled TTW, surface intervals included)."""
    dac = dive_currents(record).basestation_dac
    return float(dac.real), float(dac.imag)


def _dead_reckon(inputs: DiveInputs, ttw_scale: float, submerged_current: complex,
                 surface_velocity: complex | None = None) -> Track:
    """Track with u_g = ttw_scale * TTW + submerged_current under water and
    `surface_velocity` (default: the same as under water) at the surface."""
    grid, p = _grid_and_ttw(inputs)
    u_g = ttw_scale * p + submerged_current
    if surface_velocity is not None:
        sub0, sub1 = inputs.record.submerged_interval_s
        u_g = np.where((grid < sub0) | (grid > sub1), surface_velocity, u_g)
    pos = grids.cumulative_trapezoid(u_g, grid)
    pos = pos - pos[anchor_index(grid, inputs)]
    nan = np.full(grid.shape, math.nan)
    ttw = ttw_scale * p
    return Track(time_s=grid, glider_depth_m=inputs.record.glider_depth_at(grid),
                 east_m=pos.real, north_m=pos.imag, east_std_m=nan, north_std_m=nan,
                 velocity_otg_east_m_s=u_g.real, velocity_otg_north_m_s=u_g.imag,
                 velocity_ttw_east_m_s=ttw.real, velocity_ttw_north_m_s=ttw.imag)


def dead_reckon_model_only(record: DiveRecord) -> Track:
    """Track from the flight model's TTW velocity alone (no current)."""
    return _dead_reckon(prepare(record), 1.0, 0j)


def dead_reckon_with_dac(record: DiveRecord, dac_east_m_s: float,
                         dac_north_m_s: float) -> Track:
    """Track from the flight model's TTW velocity plus a uniform current (m/s)."""
    return _dead_reckon(prepare(record), 1.0, complex(dac_east_m_s, dac_north_m_s))


def dead_reckon_scaled_persistence(record: DiveRecord, previous: DiveRecord) -> Track:
    """TTW times this dive's near-cell ratio plus the previous dive's DAC recomputed
    with the previous dive's own ratio (surface intervals included)."""
    prev = dive_currents(previous, near_cell_ttw_ratio(previous))
    return _dead_reckon(prepare(record), near_cell_ttw_ratio(record), prev.basestation_dac)


def dead_reckon_surface_aware(record: DiveRecord, previous: DiveRecord) -> Track:
    """As scaled persistence, but the previous dive's submerged current under water and
    this dive's measured pre-dive surface drift at the surface (where a drift is
    missing, the scaled-persistence velocities are used instead)."""
    prev = dive_currents(previous, near_cell_ttw_ratio(previous))
    current = prev.submerged_current if np.isfinite(prev.submerged_current) \
        else prev.basestation_dac
    drift = surface_drift(record)
    return _dead_reckon(prepare(record), near_cell_ttw_ratio(record), current,
                        drift if np.isfinite(drift) else current)
