"""The true flight of a simulated dive on the truth time grid (no current yet).

The glider floats at the surface, leaves it, accelerates over `flight_ramp_s` to the
descent sink rate, starts the bottom turn where the turn's own overshoot will just reach
`max_depth_m`, blends sink rate and pitch through zero over `bottom_turn_s` (horizontal
speed dips with |blend|), climbs at the ascent speed and floats again once at the
surface. Flight speed varies slowly (AR(1), one factor shared by vertical and horizontal
speed, so the glide angle is constant); heading wobbles about its target (AR(1)), which
may turn steadily and change at the bottom; pitch and roll carry AR(1) noise.
The through-water direction of motion is the true heading (no side-slip).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..frames import heading_deg_to_yaw_rad
from .scenario import DiveScenario

#: AR(1) speed factors are clipped to +-this so the glider always keeps moving.
_MAX_SPEED_VARIATION = 0.5


@dataclass(frozen=True, eq=False)
class FlightPath:
    """True flight on the truth grid (n samples, spacing `truth_interval_s`).

    Attributes:
        time_s: (n,) s since epoch.
        depth_m: (n,) glider depth, m positive down.
        sink_rate_m_s: (n,) dz/dt, m/s (positive descending).
        ttw_speed_m_s: (n,) true horizontal through-water speed, m/s.
        yaw_rad, pitch_rad, roll_rad: (n,) true attitude (ENU yaw, nose-up pitch).
        submerge_index: first sample off the surface; surface_index: first sample back at
        the surface; bottom_index: deepest sample; turn_start_index/turn_end_index: the
        bottom turn.
    """

    time_s: np.ndarray
    depth_m: np.ndarray
    sink_rate_m_s: np.ndarray
    ttw_speed_m_s: np.ndarray
    yaw_rad: np.ndarray
    pitch_rad: np.ndarray
    roll_rad: np.ndarray
    submerge_index: int
    turn_start_index: int
    turn_end_index: int
    bottom_index: int
    surface_index: int

    @property
    def descending(self) -> np.ndarray:
        """(n,) bool: before the deepest sample."""
        return np.arange(self.time_s.size) < self.bottom_index


def ar1(rng: np.random.Generator, n: int, std: float, correlation_s: float,
        dt_s: float) -> np.ndarray:
    """A stationary AR(1) series (n samples, spacing dt_s) of std `std` and e-folding
    correlation time `correlation_s`."""
    # imported here: scipy.signal costs seconds to import, and every CLI command (process
    # too) imports this package to list the scenario names in --help
    from scipy.signal import lfilter

    phi = math.exp(-dt_s / correlation_s)
    e = rng.standard_normal(n)
    e[0] /= math.sqrt(1.0 - phi * phi)  # start in the stationary distribution
    return lfilter([std * math.sqrt(1.0 - phi * phi)], [1.0, -phi], e)


def simulate_flight(s: DiveScenario, rng: np.random.Generator,
                    record_start_time_s: float) -> FlightPath:
    """The true flight of one dive of scenario `s`, starting `s.surface_before_s` of
    surface time after `record_start_time_s`."""
    dt = s.truth_interval_s
    i_sub = int(round(s.surface_before_s / dt))
    # a generous bound: speeds never fall below (1 - _MAX_SPEED_VARIATION) of nominal
    slow = 1.0 / (1.0 - _MAX_SPEED_VARIATION)
    span = s.flight_ramp_s + s.bottom_turn_s + slow * s.max_depth_m * (
        1 / s.descent_speed_m_s + 1 / s.ascent_speed_m_s)
    n_max = i_sub + int(math.ceil((span + s.surface_after_s) / dt)) + 2
    tau = np.arange(n_max) * dt - i_sub * dt  # time since leaving the surface

    factor = 1.0 + np.clip(ar1(rng, n_max, s.flight_speed_noise_fraction,
                               s.flight_speed_correlation_s, dt),
                           -_MAX_SPEED_VARIATION, _MAX_SPEED_VARIATION)
    ramp = np.where(tau < 0, 0.0, 0.5 - 0.5 * np.cos(np.pi * np.clip(tau / s.flight_ramp_s,
                                                                      0.0, 1.0)))
    # pass 1: where to start the bottom turn (its first half sinks w_d * T / pi)
    sink_descent = s.descent_speed_m_s * ramp * factor
    z_descent = s.surface_depth_m + _cumtrapz(sink_descent, dt)
    start_turn_depth = s.max_depth_m - s.descent_speed_m_s * s.bottom_turn_s / math.pi
    reached = np.flatnonzero(z_descent >= start_turn_depth)
    if reached.size == 0:  # cannot happen with the clipped factor; guard the bound
        raise ConfigError("DiveScenario.max_depth_m", "the descent never reaches it")
    i_turn = int(reached[0])
    n_turn = max(int(round(s.bottom_turn_s / dt)), 1)
    i_turn_end = i_turn + n_turn

    # pass 2: the whole dive. blend = +1 descending, -1 ascending, cosine in the turn.
    idx = np.arange(n_max)
    blend = np.where(idx < i_turn, ramp, -1.0)
    in_turn = (idx >= i_turn) & (idx < i_turn_end)
    blend[in_turn] = np.cos(np.pi * (idx[in_turn] - i_turn) / n_turn)
    sink = np.where(blend > 0, s.descent_speed_m_s, s.ascent_speed_m_s) * blend * factor
    z = s.surface_depth_m + _cumtrapz(sink, dt)
    back = np.flatnonzero((idx > i_turn_end) & (z <= s.surface_depth_m))
    if back.size == 0:
        raise ConfigError("DiveScenario.ascent_speed_m_s", "the ascent never reaches the "
                          "surface within the simulated span")
    i_surf = int(back[0])
    n = i_surf + int(round(s.surface_after_s / dt)) + 1
    at_surface = (idx < i_sub) | (idx >= i_surf)
    sink[at_surface] = 0.0
    blend[at_surface] = 0.0
    z = np.maximum(z, s.surface_depth_m)
    z[idx >= i_surf] = s.surface_depth_m
    speed = s.horizontal_ttw_speed_m_s * np.abs(blend) * factor

    # heading: steady turn while submerged, a change through the bottom turn, wobble
    yaw0 = float(heading_deg_to_yaw_rad(s.heading_deg))
    submerged_tau = np.clip(tau, 0.0, (i_surf - i_sub) * dt)
    turn = np.clip((idx - i_turn) / n_turn, 0.0, 1.0)
    yaw = (yaw0 - math.radians(s.heading_turn_rate_deg_per_h) / 3600.0 * submerged_tau
           - math.radians(s.ascent_heading_change_deg) * (0.5 - 0.5 * np.cos(np.pi * turn))
           + ar1(rng, n_max, math.radians(s.heading_wobble_deg),
                 s.heading_wobble_correlation_s, dt))
    yaw = np.remainder(yaw + np.pi, 2 * np.pi) - np.pi
    pitch = (-math.radians(s.pitch_deg) * blend
             + ar1(rng, n_max, math.radians(s.pitch_noise_deg), s.attitude_correlation_s, dt))
    roll = (math.radians(s.roll_bias_deg)
            + ar1(rng, n_max, math.radians(s.roll_noise_deg), s.attitude_correlation_s, dt))
    pitch = np.clip(pitch, -math.radians(80), math.radians(80))

    sl = slice(0, n)
    return FlightPath(
        time_s=record_start_time_s + idx[sl] * dt, depth_m=z[sl], sink_rate_m_s=sink[sl],
        ttw_speed_m_s=speed[sl], yaw_rad=yaw[sl], pitch_rad=pitch[sl], roll_rad=roll[sl],
        submerge_index=i_sub, turn_start_index=i_turn, turn_end_index=i_turn_end,
        bottom_index=int(np.argmax(z[sl])), surface_index=i_surf)


def _cumtrapz(y: np.ndarray, dt: float) -> np.ndarray:
    """Cumulative trapezoid integral of y (spacing dt), starting at 0."""
    out = np.empty_like(y)
    out[0] = 0.0
    np.cumsum(0.5 * dt * (y[1:] + y[:-1]), out=out[1:])
    return out
