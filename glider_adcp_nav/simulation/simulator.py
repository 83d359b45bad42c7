"""`simulate_dive` and `simulate_mission`: a Seaglider dive as a DiveRecord + its truth.

Physics (types.py conventions): the glider's over-ground velocity is
u_g(t) = u_o(z_g(t), t) + u_p(t) with u_p the true through-water velocity (flight.py)
and u_o the current field (current_field.py); positions are the trapezoid integral of
u_g, at the surface too (the glider drifts with the surface current plus the windage
of that surfacing, u_p = 0: `surface_windage_*`, one draw per surfacing, the surfacing
after dive k being the one before dive k + 1).
The record's streams:
- depths, attitudes, ttw: every `depth/attitude/ttw_interval_s` over the whole record
  (surface intervals included); depth and attitude with sensor noise; TTW from the
  hydrodynamic model: speed = true speed / ttw_scale * (1 + drift + noise) with a slow
  AR(1) drift (`ttw_drift_fraction`) and white noise, direction = true heading +
  ttw_heading_offset + noise (zero at the surface, as a flight model reports);
- ensembles: adcp.py;
- gps_fixes: `gps_fixes_before` fixes ending `gps_last_fix_lead_s` before the glider
  leaves the surface (the last is the pre-dive fix and the datum) and `gps_fixes_after`
  from `gps_first_fix_delay_s` after it is back, each = truth + N(0, gps_noise_m^2) per
  component.

Seeding: SeedSequence(seed) spawns the field's and the dives' streams, each dive one
child with sub-streams per component, so `simulate_dive(s, seed)` equals the first dive
of `simulate_mission(s, n, seed)` and changing one component's draws leaves the others.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from ..dive import DiveRecord
from ..errors import ConfigError
from ..geodesy import LocalTangentPlane
from ..types import Attitude, DepthSample, GpsFix, TtwSample
from .adcp import simulate_adcp
from .current_field import CurrentField
from .flight import FlightPath, _cumtrapz, ar1, simulate_flight
from .ground_truth import DiveTruth
from .scenario import DiveScenario


@dataclass(frozen=True, eq=False)
class SimulatedDive:
    """One simulated dive: the measurements (`record`), the truth and the scenario."""

    record: DiveRecord
    truth: DiveTruth
    scenario: DiveScenario


def simulate_dive(scenario: DiveScenario, seed: int) -> SimulatedDive:
    """Simulate one dive of `scenario`, deterministically for a given `seed` (int >= 0)."""
    _check_seed(seed)
    field_ss, dives_ss, windage_ss = np.random.SeedSequence(seed).spawn(3)
    field = CurrentField.from_scenario(scenario, np.random.default_rng(field_ss))
    windage = _windage(scenario, windage_ss, 2)
    return _simulate(scenario, dives_ss.spawn(1)[0], field, scenario.record_start_time_s,
                     lambda e0, n0: (scenario.latitude_deg, scenario.longitude_deg),
                     seed=seed, dive_number=1, windage=windage[0:2])


def iter_mission(scenario: DiveScenario, n_dives: int, seed: int) -> Iterator[SimulatedDive]:
    """Consecutive dives of `scenario` sharing one current field, generated one at a time
    (memory stays that of one dive: use this for long onboard benchmarks).

    Each record starts one truth step (+ `mission_gap_s`) after the previous one ends,
    where the previous glider ended up, drifted by the surface current over the gap; the
    heading turns by `mission_heading_change_deg` from dive to dive; the first dive is
    `simulate_dive(scenario, seed)`.
    """
    _check_seed(seed)
    if not isinstance(n_dives, int) or isinstance(n_dives, bool) or n_dives < 1:
        raise ConfigError("simulate_mission.n_dives", f"{n_dives!r} must be an integer >= 1")
    field_ss, dives_ss, windage_ss = np.random.SeedSequence(seed).spawn(3)
    field = CurrentField.from_scenario(scenario, np.random.default_rng(field_ss))
    windage = _windage(scenario, windage_ss, n_dives + 1)
    children = dives_ss.spawn(n_dives)
    start = scenario.record_start_time_s
    datum_of = lambda e0, n0: (scenario.latitude_deg, scenario.longitude_deg)  # noqa: E731
    for k in range(n_dives):
        s = scenario
        if scenario.mission_heading_change_deg:
            s = scenario.replace(heading_deg=float(np.remainder(
                scenario.heading_deg + k * scenario.mission_heading_change_deg, 360.0)))
        dive = _simulate(s, children[k], field, start, datum_of, seed=seed,
                         dive_number=k + 1, windage=windage[k:k + 2])
        yield dive
        datum_of, start = _continuation(scenario, dive.truth, windage[k + 1])


def simulate_mission(scenario: DiveScenario, n_dives: int, seed: int) -> list[SimulatedDive]:
    """`n_dives` consecutive dives as a list (see `iter_mission`; for hundreds of dives
    iterate `iter_mission` instead of holding them all)."""
    return list(iter_mission(scenario, n_dives, seed))


def _windage(s: DiveScenario, ss: np.random.SeedSequence, n: int) -> np.ndarray:
    """(n,) complex windage of n consecutive surfacings, m/s."""
    draws = np.random.default_rng(ss).standard_normal((n, 2))
    return (complex(s.surface_windage_east_m_s, s.surface_windage_north_m_s)
            + s.surface_windage_std_m_s * (draws[:, 0] + 1j * draws[:, 1]))


def _continuation(s: DiveScenario, prev: DiveTruth, windage: complex):
    """(datum function, record start) of the dive after `prev` (drifting with the
    surface current plus `windage` over the gap)."""
    gap = s.truth_interval_s + s.mission_gap_s
    t_end = float(prev.time_s[-1])
    u, v = prev.ocean_velocity(s.surface_depth_m, t_end)
    end_e = float(prev.east_m[-1]) + (float(u) + windage.real) * gap
    end_n = float(prev.north_m[-1]) + (float(v) + windage.imag) * gap
    plane = LocalTangentPlane(prev.datum_latitude_deg, prev.datum_longitude_deg)

    def datum_of(e0: float, n0: float):
        lat, lon = plane.to_geodetic(end_e - e0, end_n - n0)
        return float(lat), float(lon)

    return datum_of, t_end + gap


def _check_seed(seed):
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ConfigError("simulate_dive.seed", f"{seed!r} must be an integer >= 0")


def _simulate(s: DiveScenario, ss: np.random.SeedSequence, field: CurrentField,
              record_start_time_s: float, datum_of: Callable[[float, float], tuple],
              *, seed: int, dive_number: int, windage=(0j, 0j)) -> SimulatedDive:
    """One dive; `windage`: (before, after) complex windage of its two surfacings."""
    rng_flight, rng_adcp, rng_sensors, rng_ttw, rng_gps = (
        np.random.default_rng(c) for c in ss.spawn(5))
    dt = s.truth_interval_s
    flight = simulate_flight(s, rng_flight, record_start_time_s)
    t, z = flight.time_s, flight.depth_m

    ttw_e = flight.ttw_speed_m_s * np.cos(flight.yaw_rad)
    ttw_n = flight.ttw_speed_m_s * np.sin(flight.yaw_rad)
    u_o, v_o = field.velocity(z, t)
    i_sub, i_surf = flight.submerge_index, flight.surface_index
    slip = np.zeros(t.size, complex)
    slip[:i_sub] = windage[0]
    slip[i_surf:] = windage[1]
    otg_e, otg_n = u_o + ttw_e + slip.real, v_o + ttw_n + slip.imag
    east, north = _cumtrapz(otg_e, dt), _cumtrapz(otg_n, dt)

    step = lambda interval: int(round(interval / dt))  # noqa: E731
    i_pre = i_sub - step(s.gps_last_fix_lead_s)
    fix_idx = np.concatenate([
        i_pre - step(s.gps_fix_interval_s) * np.arange(s.gps_fixes_before)[::-1],
        i_surf + step(s.gps_first_fix_delay_s)
        + step(s.gps_fix_interval_s) * np.arange(s.gps_fixes_after)]).astype(int)
    # the datum: the true position at the pre-dive fix (at submergence without fixes)
    i_datum = i_pre if s.gps_fixes_before else i_sub
    east -= east[i_datum]
    north -= north[i_datum]
    datum_lat, datum_lon = datum_of(float(east[0]), float(north[0]))

    adcp = simulate_adcp(s, rng_adcp, flight, field, otg_e, otg_n)
    depths, attitudes = _navigation_sensors(s, rng_sensors, flight)
    ttw = _flight_model(s, rng_ttw, flight)
    gps = _gps_fixes(s, rng_gps, t, east, north, fix_idx, datum_lat, datum_lon)

    record = DiveRecord(
        ensembles=adcp.ensembles, depths=depths, attitudes=attitudes, ttw=ttw, gps_fixes=gps,
        metadata={"source": "simulation", "scenario": s.name, "seed": str(seed),
                  "dive_number": str(dive_number), "adcp_orientation": s.adcp_orientation})
    truth = _truth(s, flight, field, east, north, otg_e, otg_n, ttw_e, ttw_n, adcp,
                   datum_lat, datum_lon, seed, dive_number)
    return SimulatedDive(record=record, truth=truth, scenario=s)


def _navigation_sensors(s: DiveScenario, rng, flight: FlightPath):
    dt = s.truth_interval_s
    n = flight.time_s.size
    di = np.arange(0, n, int(round(s.depth_interval_s / dt)))
    depth = flight.depth_m[di] + s.depth_noise_m * rng.standard_normal(di.size)
    depths = tuple(DepthSample(float(a), float(b)) for a, b in zip(flight.time_s[di], depth))
    ai = np.arange(0, n, int(round(s.attitude_interval_s / dt)))
    tilt = math.radians(s.attitude_tilt_noise_deg)
    yaw = flight.yaw_rad[ai] + math.radians(s.attitude_heading_noise_deg) * \
        rng.standard_normal(ai.size)
    pitch = np.clip(flight.pitch_rad[ai] + tilt * rng.standard_normal(ai.size),
                    -math.pi / 2, math.pi / 2)
    roll = flight.roll_rad[ai] + tilt * rng.standard_normal(ai.size)
    attitudes = tuple(Attitude(float(a), float(b), float(c), float(d))
                      for a, b, c, d in zip(flight.time_s[ai], yaw, pitch, roll))
    return depths, attitudes


def _flight_model(s: DiveScenario, rng, flight: FlightPath):
    """The hydrodynamic model's TTW: scaled, rotated and noisy (see module docstring)."""
    dt = s.truth_interval_s
    ti = np.arange(int(round(s.ttw_offset_s / dt)), flight.time_s.size,
                   int(round(s.ttw_interval_s / dt)))
    drift = ar1(rng, flight.time_s.size, s.ttw_drift_fraction, s.ttw_drift_correlation_s,
                dt)[ti]
    scale = np.full(ti.size, s.ttw_scale)
    if s.ascent_ttw_scale:
        scale[ti > flight.bottom_index] = s.ascent_ttw_scale
    gain = np.maximum(1.0 + drift + s.ttw_speed_noise_fraction
                      * rng.standard_normal(ti.size), 0.0) / scale
    direction = (flight.yaw_rad[ti] - math.radians(s.ttw_heading_offset_deg)
                 + math.radians(s.ttw_heading_noise_deg) * rng.standard_normal(ti.size))
    speed = flight.ttw_speed_m_s[ti] * gain
    up = -flight.sink_rate_m_s[ti] * gain
    return tuple(TtwSample(float(a), float(sp * math.cos(d)), float(sp * math.sin(d)),
                           float(w))
                 for a, sp, d, w in zip(flight.time_s[ti], speed, direction, up))


def _gps_fixes(s: DiveScenario, rng, t, east, north, fix_idx, lat0, lon0):
    plane = LocalTangentPlane(lat0, lon0)
    e = east[fix_idx] + s.gps_noise_m * rng.standard_normal(fix_idx.size)
    n = north[fix_idx] + s.gps_noise_m * rng.standard_normal(fix_idx.size)
    lat, lon = plane.to_geodetic(e, n)
    return tuple(GpsFix(float(a), float(b), float(c), s.gps_noise_m)
                 for a, b, c in zip(t[fix_idx], lat, lon))


def _truth(s, flight, field, east, north, otg_e, otg_n, ttw_e, ttw_n, adcp, lat0, lon0,
           seed, dive_number) -> DiveTruth:
    t, z = flight.time_s, flight.depth_m
    ib, i_sub, i_surf = flight.bottom_index, flight.submerge_index, flight.surface_index
    step = s.profile_depth_step_m
    profile_depth = np.arange(0.0, math.floor(z[ib] / step) * step + step / 2, step)
    # passage times: depth is monotonic on each leg up to float noise; the running max
    # makes it usable as an interpolation abscissa
    down_z = np.maximum.accumulate(z[i_sub:ib + 1])
    down_t = np.interp(profile_depth, down_z, t[i_sub:ib + 1])
    up_z = np.maximum.accumulate(z[ib:i_surf + 1][::-1])
    up_t = np.interp(profile_depth, up_z, t[ib:i_surf + 1][::-1])
    du, dv = field.velocity(profile_depth, down_t)
    au, av = field.velocity(profile_depth, up_t)
    return DiveTruth(
        time_s=t, east_m=east, north_m=north, depth_m=z,
        velocity_otg_east_m_s=otg_e, velocity_otg_north_m_s=otg_n,
        velocity_ttw_east_m_s=ttw_e, velocity_ttw_north_m_s=ttw_n,
        yaw_rad=flight.yaw_rad, pitch_rad=flight.pitch_rad, roll_rad=flight.roll_rad,
        profile_depth_m=profile_depth, descent_time_s=down_t, ascent_time_s=up_t,
        descent_velocity_east_m_s=du, descent_velocity_north_m_s=dv,
        ascent_velocity_east_m_s=au, ascent_velocity_north_m_s=av,
        ensemble_time_s=t[adcp.grid_index], adcp_noise_east_m_s=adcp.noise_east_m_s,
        adcp_noise_north_m_s=adcp.noise_north_m_s, adcp_noise_up_m_s=adcp.noise_up_m_s,
        datum_latitude_deg=lat0, datum_longitude_deg=lon0,
        submerge_time_s=float(t[i_sub]), bottom_time_s=float(t[ib]),
        surface_time_s=float(t[i_surf]), ttw_scale=s.ttw_scale,
        ttw_heading_offset_rad=-math.radians(s.ttw_heading_offset_deg),
        adcp_rotation_rad=adcp.rotation_rad, current_field=field, scenario_name=s.name,
        seed=int(seed), dive_number=int(dive_number))
