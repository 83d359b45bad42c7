"""Dead-reckoning baselines the estimators are compared against (paper section V).

1. `dead_reckon_model_only`: the glider's over-ground velocity is taken to be the flight
   model's TTW velocity (no current): u_g(t) = u_p_model(t).
2. `dead_reckon_with_dac`: the TTW velocity plus the dive-averaged current (DAC) applied
   uniformly over the dive: u_g(t) = u_p_model(t) + u_dac.
   `dive_averaged_current` is the standard GPS/flight-model estimate
       u_dac = (x_post - x_pre - integral of u_p_model dt) / (t_post - t_pre),
   so the DAC-corrected track ends exactly at the post-dive fix.

Both integrate with the trapezoid rule from the anchor fix on the inverse's time nodes
without the extra surface fixes (the ensemble times plus gap filling over the
pre-to-post-dive fix span; the inverse's default `use_surface_fixes` widens its own span
to further surface fixes); at the surface
(outside the submerged interval) the model velocity is 0. They carry no uncertainty
model, so their position std is NaN.
"""

from __future__ import annotations

import math

import numpy as np

from ..dive import DiveRecord
from ..errors import EstimationError
from . import grids
from .observations import DiveInputs, anchor_index, estimation_time_grid, prepare
from .result import Track

#: Node spacing used when a record has fewer than two ensembles with data (s): the
#: flight-model sample interval of a Seaglider is 5-20 s.
DEFAULT_SPACING_S = 10.0


def dive_averaged_current(record: DiveRecord) -> tuple[float, float]:
    """Dive-averaged current (east, north) m/s from the two fixes and the flight model.

    Raises EstimationError without both a pre- and a post-dive fix.
    """
    inputs = prepare(record)
    if inputs.anchor != "pre" or inputs.other_fix is None:
        raise EstimationError("the dive-averaged current needs a pre- and a post-dive GPS "
                              "fix")
    grid = estimation_time_grid(inputs, DEFAULT_SPACING_S).time_s
    j0 = anchor_index(grid, inputs)
    j1 = int(np.argmin(np.abs(grid - inputs.other_fix.time_s)))
    p, _ = inputs.model_ttw(grid)
    drift = grids.trapezoid_weights(grid[j0:j1 + 1]) @ p[j0:j1 + 1]
    dac = (inputs.other_fix_position - drift) / (grid[j1] - grid[j0])
    return float(dac.real), float(dac.imag)


def _dead_reckon(inputs: DiveInputs, extra_velocity: complex) -> Track:
    grid = estimation_time_grid(inputs, DEFAULT_SPACING_S).time_s
    p, _ = inputs.model_ttw(grid)
    u_g = p + extra_velocity
    pos = grids.cumulative_trapezoid(u_g, grid)
    pos = pos - pos[anchor_index(grid, inputs)]
    nan = np.full(grid.shape, math.nan)
    return Track(time_s=grid, glider_depth_m=inputs.record.glider_depth_at(grid),
                 east_m=pos.real, north_m=pos.imag, east_std_m=nan, north_std_m=nan,
                 velocity_otg_east_m_s=u_g.real, velocity_otg_north_m_s=u_g.imag,
                 velocity_ttw_east_m_s=p.real, velocity_ttw_north_m_s=p.imag)


def dead_reckon_model_only(record: DiveRecord) -> Track:
    """Track from the flight model's TTW velocity alone (no current)."""
    return _dead_reckon(prepare(record), 0.0)


def dead_reckon_with_dac(record: DiveRecord, dac_east_m_s: float,
                         dac_north_m_s: float) -> Track:
    """Track from the flight model's TTW velocity plus a uniform current (m/s)."""
    return _dead_reckon(prepare(record), complex(dac_east_m_s, dac_north_m_s))
