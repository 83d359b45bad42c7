"""Simulated ADCP ensembles: u_a = R(rotation) (u_o(z_cell, t) - u_g(t)) + noise.

Per ensemble (every `ensemble_interval_s`), cell n (1..N) sits at range
r_n = n * cell_size + blanking along the instrument axis and at depth
z_n = z_g -/+ r_n cos(pitch) cos(roll) (up/down-looking; true attitude). The water
velocity relative to the glider is the ocean velocity at the cell minus the glider's
over-the-ground velocity; vertically, the water is still, so the relative up velocity is
the glider's sink rate. R rotates by `adcp_heading_offset_deg` (an uncorrected
declination; identity by default). The noise drawn (Gaussian, std growing with range,
plus a part common to the ensemble, plus rare wide outliers) is returned so tests can
check every cell exactly.

Missing data, as at sea: no ensembles at the surface, above `descent_gap_depth_m` on the
descent and `ascent_gap_depth_m` on the ascent, within `bottom_gap_s` of the bottom turn,
and randomly dropped ensembles; NaN cells in the side-lobe zone of the surface or sea
floor, random cell dropouts, and cells beyond the usable range (an AR(1) series around
`usable_range_m`, shrinking with depth: scatterers vary). With `beyond_range_noise_m_s`
> 0 the cells beyond the usable range stay, noisy and of low quality, as in raw data
that still needs QC. Cells of an up-looking ADCP more than 10 m above the sea surface
(unrepresentable depths, side-lobe NaN anyway) are left out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..types import MIN_PLAUSIBLE_DEPTH_M, AdcpEnsemble
from .current_field import CurrentField
from .flight import FlightPath, ar1
from .scenario import DiveScenario

#: noise draws are clipped to this (m/s) so that a sample never becomes implausible
_MAX_NOISE_M_S = 1.5


@dataclass(frozen=True, eq=False)
class SimulatedAdcp:
    """The ensembles of a dive and what drew them (m ensembles, c cells).

    `grid_index` (m,) is each ensemble's index on the truth grid; `noise_*` (m, c) the
    noise added to each cell (m/s; drawn for every cell, also the NaN ones);
    `rotation_rad` the rotation applied before the noise (ENU, counter-clockwise).
    """

    ensembles: tuple[AdcpEnsemble, ...]
    grid_index: np.ndarray
    noise_east_m_s: np.ndarray
    noise_north_m_s: np.ndarray
    noise_up_m_s: np.ndarray
    rotation_rad: float


def simulate_adcp(s: DiveScenario, rng: np.random.Generator, flight: FlightPath,
                  field: CurrentField, otg_east_m_s: np.ndarray,
                  otg_north_m_s: np.ndarray) -> SimulatedAdcp:
    """Ensembles of one dive from the true flight, current and OTG velocity."""
    dt = s.truth_interval_s
    n = flight.time_s.size
    step = int(round(s.ensemble_interval_s / dt))
    usable = (s.usable_range_m - s.usable_range_loss_m_per_km * flight.depth_m / 1000.0
              + ar1(rng, n, s.usable_range_std_m, s.usable_range_correlation_s, dt))
    candidates = np.arange(int(round(s.ensemble_offset_s / dt)), n, step)
    z_g = flight.depth_m[candidates]
    t_bottom = flight.time_s[flight.bottom_index]
    descending = candidates < flight.bottom_index
    submerged = (candidates > flight.submerge_index) & (candidates < flight.surface_index)
    keep = (submerged
            & np.where(descending, z_g > s.descent_gap_depth_m, z_g > s.ascent_gap_depth_m)
            & (np.abs(flight.time_s[candidates] - t_bottom) > s.bottom_gap_s / 2)
            & (rng.random(candidates.size) >= s.ensemble_dropout_probability))
    idx = candidates[keep]

    r = s.cell_range_m
    tilt = np.cos(flight.pitch_rad[idx]) * np.cos(flight.roll_rad[idx])
    cell_depth = flight.depth_m[idx, None] + s.looking_sign * r[None, :] * tilt[:, None]
    m, c = cell_depth.shape
    t = flight.time_s[idx]

    u_o, v_o = field.velocity(cell_depth, t[:, None])
    rel_e = u_o - otg_east_m_s[idx, None]
    rel_n = v_o - otg_north_m_s[idx, None]
    rel_u = np.broadcast_to(flight.sink_rate_m_s[idx, None], (m, c))
    rot = -math.radians(s.adcp_heading_offset_deg)  # compass clockwise -> ENU angle
    cr, sr = math.cos(rot), math.sin(rot)

    growth = 1.0 + s.cell_noise_range_growth * (np.arange(c) / max(c - 1, 1))
    std = s.cell_noise_m_s * growth[None, :]
    r_use = usable[idx, None]
    in_range = r[None, :] <= r_use
    noise = []
    for _ in range(3):
        outlier = rng.random((m, c)) < s.outlier_probability
        e = (std * rng.standard_normal((m, c))
             + s.ensemble_noise_m_s * rng.standard_normal((m, 1))
             + outlier * (s.outlier_std_m_s * rng.standard_normal((m, c))))
        if s.beyond_range_noise_m_s > 0:  # raw data: weak echoes beyond the usable range
            e = e + ~in_range * (s.beyond_range_noise_m_s * rng.standard_normal((m, c)))
        noise.append(np.clip(e, -_MAX_NOISE_M_S, _MAX_NOISE_M_S))
    vel_e = cr * rel_e - sr * rel_n + noise[0]
    vel_n = sr * rel_e + cr * rel_n + noise[1]
    vel_u = rel_u + noise[2]

    valid = rng.random((m, c)) >= s.cell_dropout_probability
    if s.beyond_range_noise_m_s == 0:
        valid &= in_range
    z_g = flight.depth_m[idx, None]
    if s.adcp_orientation == "up":
        valid &= cell_depth > s.sidelobe_fraction * z_g
    elif s.seafloor_depth_m > 0:
        valid &= cell_depth < s.seafloor_depth_m - s.sidelobe_fraction * (
            s.seafloor_depth_m - z_g)
    quality = np.clip(0.95 - 0.45 * (r[None, :] / r_use) ** 2
                      + 0.03 * rng.standard_normal((m, c)), 0.0, 1.0)
    for a in (vel_e, vel_n, vel_u):
        a[~valid] = np.nan
    # an up-looking ADCP near the surface has far cells above the sea surface; depths
    # above MIN_PLAUSIBLE_DEPTH_M are not representable, so those (side-lobe, hence NaN)
    # cells are left out of the ensemble: it ends early, the record pads with NaN
    # cell depths grow (down-looking) or shrink (up-looking) with range, so the
    # representable cells are a prefix; an ensemble without any is not recorded
    n_cells = np.sum(cell_depth >= MIN_PLAUSIBLE_DEPTH_M, axis=1)
    kept = np.flatnonzero(n_cells > 0)
    ensembles = tuple(
        AdcpEnsemble(time_s=float(t[k]), cell_depth_m=cell_depth[k, :j], cell_range_m=r[:j],
                     velocity_east_m_s=vel_e[k, :j], velocity_north_m_s=vel_n[k, :j],
                     velocity_up_m_s=vel_u[k, :j], quality=quality[k, :j])
        for k, j in zip(kept, n_cells[kept]))
    return SimulatedAdcp(ensembles=ensembles, grid_index=idx[kept],
                         noise_east_m_s=noise[0][kept], noise_north_m_s=noise[1][kept],
                         noise_up_m_s=noise[2][kept], rotation_rad=rot)
