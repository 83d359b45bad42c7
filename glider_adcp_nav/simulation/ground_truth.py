"""`DiveTruth`: the ground truth of a simulated dive, to judge estimators against.

Positions are metres east/north of the datum, the glider's TRUE position at the pre-dive
GPS fix (the last fix before it submerges); `datum_latitude_deg/longitude_deg` is that
point. On the truth grid `time_s` (spacing `truth_interval_s`), the over-ground velocity
is u_g = u_o(z_g, t) + u_p (TTW), and the positions are its trapezoid integral.
The descent/ascent profiles are the current at each depth at the time the glider passed
that depth on the way down/up.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ..errors import ValidationError
from .current_field import CurrentField

#: (name, units, description) of every array of DiveTruth, for docs and file writers.
TRUTH_ARRAYS = {
    # on the truth time grid
    "time_s": ("s since 1970-01-01", "truth time grid"),
    "east_m": ("m", "true position east of the datum"),
    "north_m": ("m", "true position north of the datum"),
    "depth_m": ("m", "true glider depth, positive down"),
    "velocity_otg_east_m_s": ("m s-1", "true over-ground glider velocity, east"),
    "velocity_otg_north_m_s": ("m s-1", "true over-ground glider velocity, north"),
    "velocity_ttw_east_m_s": ("m s-1", "true through-water glider velocity, east"),
    "velocity_ttw_north_m_s": ("m s-1", "true through-water glider velocity, north"),
    "yaw_rad": ("rad", "true ENU yaw (counter-clockwise from east)"),
    "pitch_rad": ("rad", "true pitch, nose up positive"),
    "roll_rad": ("rad", "true roll, starboard down positive"),
    # on the profile depth grid
    "profile_depth_m": ("m", "depth grid of the true profiles"),
    "descent_time_s": ("s since 1970-01-01", "time the glider passed each depth going down"),
    "ascent_time_s": ("s since 1970-01-01", "time the glider passed each depth going up"),
    "descent_velocity_east_m_s": ("m s-1", "ocean velocity east at each depth on the descent"),
    "descent_velocity_north_m_s": ("m s-1", "ocean velocity north on the descent"),
    "ascent_velocity_east_m_s": ("m s-1", "ocean velocity east at each depth on the ascent"),
    "ascent_velocity_north_m_s": ("m s-1", "ocean velocity north on the ascent"),
    # per recorded ADCP ensemble and cell
    "ensemble_time_s": ("s since 1970-01-01", "time of each recorded ensemble"),
    "adcp_noise_east_m_s": ("m s-1", "noise added to each cell, east"),
    "adcp_noise_north_m_s": ("m s-1", "noise added to each cell, north"),
    "adcp_noise_up_m_s": ("m s-1", "noise added to each cell, up"),
}


#: the arrays on the truth time grid, on the profile depth grid, and per ensemble (and cell)
TIME_ARRAYS = tuple(list(TRUTH_ARRAYS)[:11])
PROFILE_ARRAYS = tuple(list(TRUTH_ARRAYS)[11:18])
ENSEMBLE_ARRAYS = tuple(list(TRUTH_ARRAYS)[18:])


@dataclass(frozen=True, eq=False)
class DiveTruth:
    """Ground truth of one simulated dive (arrays read-only float64; see TRUTH_ARRAYS).

    Scalars: `datum_latitude_deg`, `datum_longitude_deg` (the east/north origin),
    `submerge_time_s`, `bottom_time_s`, `surface_time_s`, `ttw_scale` (true TTW speed /
    model TTW speed), `ttw_heading_offset_rad` (model TTW direction minus true, ENU
    counter-clockwise), `adcp_rotation_rad` (rotation applied to the ADCP velocities,
    ENU counter-clockwise), `current_field` (u_o(z, t)), `scenario_name`, `seed`,
    `dive_number`.
    """

    time_s: np.ndarray
    east_m: np.ndarray
    north_m: np.ndarray
    depth_m: np.ndarray
    velocity_otg_east_m_s: np.ndarray
    velocity_otg_north_m_s: np.ndarray
    velocity_ttw_east_m_s: np.ndarray
    velocity_ttw_north_m_s: np.ndarray
    yaw_rad: np.ndarray
    pitch_rad: np.ndarray
    roll_rad: np.ndarray
    profile_depth_m: np.ndarray
    descent_time_s: np.ndarray
    ascent_time_s: np.ndarray
    descent_velocity_east_m_s: np.ndarray
    descent_velocity_north_m_s: np.ndarray
    ascent_velocity_east_m_s: np.ndarray
    ascent_velocity_north_m_s: np.ndarray
    ensemble_time_s: np.ndarray
    adcp_noise_east_m_s: np.ndarray
    adcp_noise_north_m_s: np.ndarray
    adcp_noise_up_m_s: np.ndarray
    datum_latitude_deg: float
    datum_longitude_deg: float
    submerge_time_s: float
    bottom_time_s: float
    surface_time_s: float
    ttw_scale: float
    ttw_heading_offset_rad: float
    adcp_rotation_rad: float
    current_field: CurrentField
    scenario_name: str = ""
    seed: int = 0
    dive_number: int = 1

    def __post_init__(self):
        for name in TRUTH_ARRAYS:
            a = np.array(getattr(self, name), dtype=np.float64)
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        for names in (TIME_ARRAYS, PROFILE_ARRAYS):
            shape = getattr(self, names[0]).shape
            for name in names:
                if getattr(self, name).shape != shape or len(shape) != 1:
                    raise ValidationError(f"DiveTruth.{name}", f"shape "
                                          f"{getattr(self, name).shape} != {names[0]} {shape}")
        m = self.ensemble_time_s.shape[0]
        for name in ENSEMBLE_ARRAYS[1:]:
            a = getattr(self, name)
            if a.ndim != 2 or a.shape[0] != m:
                raise ValidationError(f"DiveTruth.{name}",
                                      f"shape {a.shape} is not ({m}, n_cells)")
        if not isinstance(self.current_field, CurrentField):
            raise ValidationError("DiveTruth.current_field", "must be a CurrentField")

    # --- queries ---------------------------------------------------------------------
    def ocean_velocity(self, depth_m, time_s):
        """(east, north) true ocean velocity, m/s, at depth (m) and time (s); broadcast."""
        return self.current_field.velocity(depth_m, time_s)

    def position_at(self, time_s):
        """(east_m, north_m) true position at `time_s`, linear between grid samples
        (exact on the grid)."""
        return (np.interp(time_s, self.time_s, self.east_m),
                np.interp(time_s, self.time_s, self.north_m))

    def velocity_otg_at(self, time_s):
        """(east, north) true over-ground velocity at `time_s`, m/s."""
        return (np.interp(time_s, self.time_s, self.velocity_otg_east_m_s),
                np.interp(time_s, self.time_s, self.velocity_otg_north_m_s))

    def depth_at(self, time_s):
        return np.interp(time_s, self.time_s, self.depth_m)

    def passage_time(self, depth_m, leg: str):
        """Time (s) the glider passed `depth_m` on the 'descent' or 'ascent' leg."""
        if leg == "descent":
            return np.interp(depth_m, self.profile_depth_m, self.descent_time_s)
        if leg == "ascent":
            return np.interp(depth_m, self.profile_depth_m, self.ascent_time_s)
        raise ValueError(f"leg must be 'descent' or 'ascent', got {leg!r}")

    def profile_at(self, depth_m, leg: str):
        """(east, north) true current at `depth_m` when the glider passed it on `leg`
        ('descent' or 'ascent'), m/s: the current field at the passage time."""
        return self.ocean_velocity(depth_m, self.passage_time(depth_m, leg))

    @property
    def duration_s(self) -> float:
        """Submerged time, s."""
        return self.surface_time_s - self.submerge_time_s

    def dive_averaged_current(self) -> tuple[float, float]:
        """(east, north) submerged-time average of u_o(z_g(t), t), m/s: the DAC a
        perfect GPS + perfect flight model would give."""
        sel = (self.time_s >= self.submerge_time_s) & (self.time_s <= self.surface_time_s)
        u, v = self.ocean_velocity(self.depth_m[sel], self.time_s[sel])
        t = self.time_s[sel]
        span = t[-1] - t[0]
        return (float(np.trapezoid(u, t) / span), float(np.trapezoid(v, t) / span))

    @classmethod
    def scalar_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls)
                     if f.name not in TRUTH_ARRAYS and f.name != "current_field")
