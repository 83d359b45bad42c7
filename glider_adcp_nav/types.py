"""Core data types of glider_adcp_nav: one measurement or one estimate each.

Conventions, stated once for the whole package:

- **time**: float seconds since the Unix epoch (UTC). Integer nanoseconds appear only at
  the ROS/bag boundary (`msg_adapters`).
- **depth**: metres, positive down, 0 at the sea surface.
- **horizontal vectors**: east and north components (REP-103 ENU), metres or m/s.
  Vertical components are *up* positive (a descending glider has negative up velocity).
- **angles**: radians inside the core. ``yaw_rad`` is the ENU yaw (counter-clockwise
  from east, the REP-103 convention), ``pitch_rad`` is positive nose-up, ``roll_rad``
  positive starboard (right) wing down. Compass headings in degrees exist only at the
  I/O and message boundary; `glider_adcp_nav.frames` converts in one place.
- **missing values**: NaN, only in the fields whose docstring says NaN is allowed.
- **ADCP velocity** is the velocity of the *water relative to the glider*:
  ``u_a(z, t) = u_o(z) - u_g(t)``, with ``u_o`` the ocean velocity and ``u_g`` the
  glider's over-the-ground (OTG) velocity. The through-the-water (TTW) velocity is
  ``u_p = u_g - u_o(z_g)``.

Every type validates itself on construction and raises `ValidationError` naming the
field; arrays are stored as read-only float64 numpy arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import ValidationError
from .geodesy import LocalTangentPlane


def iso_utc(time_s: float) -> str:
    """A time (s since the epoch) as ISO 8601 UTC to the second ("" when not finite):
    the one text form of a time in products, summaries and messages."""
    from datetime import datetime, timezone

    if not math.isfinite(float(time_s)):
        return ""
    return datetime.fromtimestamp(float(time_s), timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


#: Speeds above this (m/s) cannot be water or glider velocities; they mean wrong units
#: (cm/s or mm/s passed as m/s) or a corrupt value.
MAX_PLAUSIBLE_SPEED_M_S = 5.0
#: Deepest plausible depth (m); also catches depths given in decimetres or centimetres.
MAX_PLAUSIBLE_DEPTH_M = 11000.0
#: Depth a glider at the surface may read above the sea surface (m).
MIN_PLAUSIBLE_DEPTH_M = -10.0
#: Earliest plausible time stamp (s since epoch, 1990-01-01): catches zero, negative and
#: non-epoch (e.g. seconds-since-dive-start) stamps.
MIN_PLAUSIBLE_TIME_S = 631152000.0

PROFILE_LABELS = ("descent", "ascent", "combined", "window", "prior")


# --- validation helpers ---------------------------------------------------------------

def check_time(name: str, value) -> float:
    """Return `value` as a float epoch time in seconds or raise ValidationError."""
    try:
        t = float(value)
    except (TypeError, ValueError) as exc:
        raise ValidationError(name, f"time must be a number of seconds, got {value!r}") from exc
    if not math.isfinite(t) or t < MIN_PLAUSIBLE_TIME_S:
        raise ValidationError(
            name, f"time {t!r} s is not a plausible epoch time (finite, after 1990-01-01)")
    return t


def check_scalar(name: str, value, *, low=-math.inf, high=math.inf, allow_nan=False) -> float:
    """Return `value` as a float within [low, high] or raise ValidationError."""
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise ValidationError(name, f"expected a number, got {value!r}") from exc
    if math.isnan(x):
        if allow_nan:
            return x
        raise ValidationError(name, "is NaN")
    if not math.isfinite(x):
        raise ValidationError(name, f"is not finite ({x!r})")
    if not low <= x <= high:
        raise ValidationError(name, f"{x!r} outside the plausible range [{low}, {high}]")
    return x


def check_array(name: str, value, *, ndim=1, shape=None, allow_nan=False,
                low=-math.inf, high=math.inf, min_size=0) -> np.ndarray:
    """Return `value` as a read-only float64 array after checking shape and values."""
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(name, f"cannot be read as numbers: {exc}") from exc
    if a.ndim != ndim:
        raise ValidationError(name, f"expected {ndim}-D array, got shape {a.shape}")
    if shape is not None and a.shape != tuple(shape):
        raise ValidationError(name, f"expected shape {tuple(shape)}, got {a.shape}")
    if a.size < min_size:
        raise ValidationError(name, f"needs at least {min_size} values, got {a.size}")
    if a.size:
        # Fast path (two reductions): every value finite and in range. fmin/fmax skip
        # NaN; min/max propagate it, so a NaN where none is allowed takes the checks below.
        lo, hi = (np.fmin.reduce(a, axis=None), np.fmax.reduce(a, axis=None)) if allow_nan \
            else (a.min(), a.max())
        if low <= lo and hi <= high and math.isfinite(lo) and math.isfinite(hi):
            a.setflags(write=False)
            return a
    nan = np.isnan(a)
    if nan.any() and not allow_nan:
        raise ValidationError(name, f"{int(nan.sum())} NaN value(s) where none are allowed")
    if np.isinf(a).any():
        raise ValidationError(name, "contains infinite values")
    finite = a[~nan]
    if finite.size and (finite.min() < low or finite.max() > high):
        raise ValidationError(
            name, f"values in [{finite.min():.6g}, {finite.max():.6g}] outside the "
                  f"plausible range [{low}, {high}]")
    a.setflags(write=False)
    return a


def _set(obj, name, value):
    object.__setattr__(obj, name, value)


# --- measurements ----------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class AdcpEnsemble:
    """One ADCP ensemble: per-cell water velocity relative to the glider, in ENU axes.

    Attributes (n cells, n >= 1):
        time_s: ensemble time, s since epoch.
        cell_depth_m: (n,) depth of each cell centre, m positive down (from range and tilt).
        cell_range_m: (n,) distance of each cell centre from the transducer along the
            instrument axis, m (> 0).
        velocity_east_m_s, velocity_north_m_s, velocity_up_m_s: (n,) water velocity
            relative to the glider, m/s; NaN marks a missing or rejected cell.
        quality: (n,) cell quality in [0, 1] (1 = best; e.g. beam correlation / 100);
            NaN if the instrument reports none.
    """

    time_s: float
    cell_depth_m: np.ndarray
    cell_range_m: np.ndarray
    velocity_east_m_s: np.ndarray
    velocity_north_m_s: np.ndarray
    velocity_up_m_s: np.ndarray
    quality: np.ndarray

    def __post_init__(self):
        n = "AdcpEnsemble."
        _set(self, "time_s", check_time(n + "time_s", self.time_s))
        depth = check_array(n + "cell_depth_m", self.cell_depth_m, min_size=1,
                            low=MIN_PLAUSIBLE_DEPTH_M, high=MAX_PLAUSIBLE_DEPTH_M)
        shape = depth.shape
        _set(self, "cell_depth_m", depth)
        _set(self, "cell_range_m", check_array(n + "cell_range_m", self.cell_range_m,
                                               shape=shape, low=1e-3, high=1000.0))
        for comp in ("velocity_east_m_s", "velocity_north_m_s", "velocity_up_m_s"):
            _set(self, comp, check_array(n + comp, getattr(self, comp), shape=shape,
                                         allow_nan=True, low=-MAX_PLAUSIBLE_SPEED_M_S,
                                         high=MAX_PLAUSIBLE_SPEED_M_S))
        _set(self, "quality", check_array(n + "quality", self.quality, shape=shape,
                                          allow_nan=True, low=0.0, high=1.0))

    @property
    def n_cells(self) -> int:
        return int(self.cell_depth_m.size)

    @property
    def valid(self) -> np.ndarray:
        """(n,) bool: cells with finite east and north velocity."""
        return np.isfinite(self.velocity_east_m_s) & np.isfinite(self.velocity_north_m_s)


@dataclass(frozen=True)
class Attitude:
    """Glider attitude at one time (radians; conventions in the module docstring)."""

    time_s: float
    yaw_rad: float
    pitch_rad: float
    roll_rad: float

    def __post_init__(self):
        n = "Attitude."
        _set(self, "time_s", check_time(n + "time_s", self.time_s))
        yaw = check_scalar(n + "yaw_rad", self.yaw_rad, low=-1e3, high=1e3)
        _set(self, "yaw_rad", math.remainder(yaw, 2 * math.pi))
        _set(self, "pitch_rad", check_scalar(n + "pitch_rad", self.pitch_rad,
                                             low=-math.pi / 2, high=math.pi / 2))
        _set(self, "roll_rad", check_scalar(n + "roll_rad", self.roll_rad,
                                            low=-math.pi, high=math.pi))


@dataclass(frozen=True)
class DepthSample:
    """Glider depth at one time: m positive down."""

    time_s: float
    depth_m: float

    def __post_init__(self):
        _set(self, "time_s", check_time("DepthSample.time_s", self.time_s))
        _set(self, "depth_m", check_scalar("DepthSample.depth_m", self.depth_m,
                                           low=MIN_PLAUSIBLE_DEPTH_M,
                                           high=MAX_PLAUSIBLE_DEPTH_M))


@dataclass(frozen=True)
class TtwSample:
    """Hydrodynamic-model through-the-water velocity of the glider at one time (m/s, ENU).

    This is the flight model's estimate of u_p, *not* corrected for any model scale error.
    """

    time_s: float
    velocity_east_m_s: float
    velocity_north_m_s: float
    velocity_up_m_s: float = math.nan

    def __post_init__(self):
        n = "TtwSample."
        _set(self, "time_s", check_time(n + "time_s", self.time_s))
        lim = MAX_PLAUSIBLE_SPEED_M_S
        _set(self, "velocity_east_m_s", check_scalar(n + "velocity_east_m_s",
                                                     self.velocity_east_m_s, low=-lim, high=lim))
        _set(self, "velocity_north_m_s", check_scalar(n + "velocity_north_m_s",
                                                      self.velocity_north_m_s, low=-lim, high=lim))
        _set(self, "velocity_up_m_s", check_scalar(n + "velocity_up_m_s", self.velocity_up_m_s,
                                                   low=-lim, high=lim, allow_nan=True))


@dataclass(frozen=True)
class GpsFix:
    """A GPS fix at the surface: WGS84 degrees and a horizontal standard deviation (m)."""

    time_s: float
    latitude_deg: float
    longitude_deg: float
    horizontal_std_m: float = 10.0

    def __post_init__(self):
        n = "GpsFix."
        _set(self, "time_s", check_time(n + "time_s", self.time_s))
        _set(self, "latitude_deg", check_scalar(n + "latitude_deg", self.latitude_deg,
                                                low=-90.0, high=90.0))
        _set(self, "longitude_deg", check_scalar(n + "longitude_deg", self.longitude_deg,
                                                 low=-180.0, high=180.0))
        _set(self, "horizontal_std_m", check_scalar(n + "horizontal_std_m",
                                                    self.horizontal_std_m, low=1e-3, high=1e5))


# --- many scalar samples at once ---------------------------------------------------------

#: The field checks of the scalar samples' __post_init__, by type, for
#: `samples_from_columns`: (field, low, high, NaN allowed) after ``time_s``.
#: test_types checks that both give the same samples and refuse the same values.
_FIELD_RULES = {
    Attitude: (("yaw_rad", -1e3, 1e3, False), ("pitch_rad", -math.pi / 2, math.pi / 2, False),
               ("roll_rad", -math.pi, math.pi, False)),
    DepthSample: (("depth_m", MIN_PLAUSIBLE_DEPTH_M, MAX_PLAUSIBLE_DEPTH_M, False),),
    TtwSample: (("velocity_east_m_s", -MAX_PLAUSIBLE_SPEED_M_S, MAX_PLAUSIBLE_SPEED_M_S, False),
                ("velocity_north_m_s", -MAX_PLAUSIBLE_SPEED_M_S, MAX_PLAUSIBLE_SPEED_M_S, False),
                ("velocity_up_m_s", -MAX_PLAUSIBLE_SPEED_M_S, MAX_PLAUSIBLE_SPEED_M_S, True)),
}


def samples_from_columns(kind, time_s, *columns) -> list:
    """``[kind(t, *values)]`` over (n,) columns (Attitude, DepthSample, TtwSample), with
    the constructor's checks done on whole columns: a bag's thousands of samples cost
    a tenth. None where the constructor would raise ValidationError."""
    rules = _FIELD_RULES[kind]
    t = np.asarray(time_s, dtype=np.float64)
    values = [np.asarray(c, dtype=np.float64) for c in columns]
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(t) & (t >= MIN_PLAUSIBLE_TIME_S)
        for (_name, low, high, allow_nan), v in zip(rules, values):
            good = np.isfinite(v) & (v >= low) & (v <= high)
            ok &= (good | np.isnan(v)) if allow_nan else good
    names = ("time_s",) + tuple(rule[0] for rule in rules)
    out = []
    for accepted, *row in zip(ok.tolist(), t.tolist(), *(v.tolist() for v in values)):
        if not accepted:
            out.append(None)
            continue
        if kind is Attitude:
            row[1] = math.remainder(row[1], 2 * math.pi)
        sample = object.__new__(kind)  # checked above: skip the per-sample checks
        sample.__dict__.update(zip(names, row))
        out.append(sample)
    return out


# --- estimates -------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class CurrentProfile:
    """An absolute ocean current profile on depth bins.

    Attributes (n bins, n >= 1):
        time_s: time the estimate refers to (s since epoch), e.g. the newest data used.
        depth_m: (n,) bin-centre depths, m positive down, strictly increasing.
        velocity_east_m_s, velocity_north_m_s: (n,) ocean velocity over ground, m/s;
            NaN for bins the data do not constrain.
        std_east_m_s, std_north_m_s: (n,) one-sigma uncertainty, m/s; NaN with the velocity.
        observation_count: (n,) number of ADCP cell observations that informed each bin
            (the inverse: the cells nearest the bin; the state space and the window: a
            cell counts for both bins it is interpolated between).
        label: one of PROFILE_LABELS ("descent", "ascent", "combined", "window", "prior").
    """

    time_s: float
    depth_m: np.ndarray
    velocity_east_m_s: np.ndarray
    velocity_north_m_s: np.ndarray
    std_east_m_s: np.ndarray
    std_north_m_s: np.ndarray
    observation_count: np.ndarray
    label: str = "combined"

    def __post_init__(self):
        n = "CurrentProfile."
        _set(self, "time_s", check_time(n + "time_s", self.time_s))
        depth = check_array(n + "depth_m", self.depth_m, min_size=1,
                            low=MIN_PLAUSIBLE_DEPTH_M, high=MAX_PLAUSIBLE_DEPTH_M)
        if depth.size > 1 and not np.all(np.diff(depth) > 0):
            raise ValidationError(n + "depth_m", "bin depths must be strictly increasing")
        _set(self, "depth_m", depth)
        shape = depth.shape
        for comp in ("velocity_east_m_s", "velocity_north_m_s"):
            _set(self, comp, check_array(n + comp, getattr(self, comp), shape=shape,
                                         allow_nan=True, low=-MAX_PLAUSIBLE_SPEED_M_S,
                                         high=MAX_PLAUSIBLE_SPEED_M_S))
        for comp in ("std_east_m_s", "std_north_m_s"):
            _set(self, comp, check_array(n + comp, getattr(self, comp), shape=shape,
                                         allow_nan=True, low=0.0, high=1e3))
        count = np.array(self.observation_count)
        if count.shape != shape:
            raise ValidationError(n + "observation_count",
                                  f"expected shape {shape}, got {count.shape}")
        if count.size and (not np.all(np.isfinite(count)) or np.any(count < 0)
                           or np.any(count != np.round(count))):
            raise ValidationError(n + "observation_count",
                                  "counts must be non-negative integers")
        count = count.astype(np.int64)
        count.setflags(write=False)
        _set(self, "observation_count", count)
        if self.label not in PROFILE_LABELS:
            raise ValidationError(n + "label", f"{self.label!r} is not one of {PROFILE_LABELS}")

    @property
    def n_bins(self) -> int:
        return int(self.depth_m.size)


@dataclass(frozen=True, eq=False)
class GliderState:
    """Estimated navigation state of the glider at one time.

    Position is in a local ENU tangent plane anchored at a datum (`datum_latitude_deg`,
    `datum_longitude_deg`), the map frame of REP-105.

    Attributes:
        time_s: s since epoch.
        east_m, north_m: position from the datum, m.
        depth_m: m positive down (measured, not estimated).
        velocity_east_m_s, velocity_north_m_s: over-ground velocity, m/s.
        covariance: (4, 4) covariance of [east_m, north_m, velocity_east_m_s,
            velocity_north_m_s] in m^2, m^2/s, m^2/s^2.
        position_anchored: False until a GPS fix has constrained the position; then the
            position covariance is a large placeholder and must not be trusted.
        datum_latitude_deg, datum_longitude_deg: the map origin; NaN if none is known.
        attitude: the latest attitude used, if any.
    """

    time_s: float
    east_m: float
    north_m: float
    depth_m: float
    velocity_east_m_s: float
    velocity_north_m_s: float
    covariance: np.ndarray
    position_anchored: bool = True
    datum_latitude_deg: float = math.nan
    datum_longitude_deg: float = math.nan
    attitude: Attitude | None = field(default=None)

    def __post_init__(self):
        n = "GliderState."
        _set(self, "time_s", check_time(n + "time_s", self.time_s))
        for name in ("east_m", "north_m"):
            _set(self, name, check_scalar(n + name, getattr(self, name), low=-1e8, high=1e8))
        _set(self, "depth_m", check_scalar(n + "depth_m", self.depth_m,
                                           low=MIN_PLAUSIBLE_DEPTH_M, high=MAX_PLAUSIBLE_DEPTH_M))
        for name in ("velocity_east_m_s", "velocity_north_m_s"):
            _set(self, name, check_scalar(n + name, getattr(self, name),
                                          low=-MAX_PLAUSIBLE_SPEED_M_S,
                                          high=MAX_PLAUSIBLE_SPEED_M_S))
        cov = check_array(n + "covariance", self.covariance, ndim=2, shape=(4, 4))
        size = np.abs(cov)
        # (np.allclose(cov, cov.T, rtol=1e-6, atol=1e-9 max(1, max |cov|)) on finite
        # values, without its cost: a state is validated at every update)
        if not np.all(np.abs(cov - cov.T) <= 1e-9 * max(1.0, size.max()) + 1e-6 * size.T):
            raise ValidationError(n + "covariance", "must be symmetric")
        if np.any(np.diag(cov) < 0):
            raise ValidationError(n + "covariance", "negative variance on the diagonal")
        _set(self, "covariance", cov)
        _set(self, "position_anchored", bool(self.position_anchored))
        _set(self, "datum_latitude_deg", check_scalar(n + "datum_latitude_deg",
                                                      self.datum_latitude_deg, low=-90, high=90,
                                                      allow_nan=True))
        _set(self, "datum_longitude_deg", check_scalar(n + "datum_longitude_deg",
                                                       self.datum_longitude_deg, low=-180,
                                                       high=180, allow_nan=True))
        if self.attitude is not None and not isinstance(self.attitude, Attitude):
            raise ValidationError(n + "attitude", "must be an Attitude or None")

    @property
    def position_std_m(self) -> tuple[float, float]:
        """One-sigma east and north position uncertainty, m."""
        return (math.sqrt(self.covariance[0, 0]), math.sqrt(self.covariance[1, 1]))

    def position_at(self, time_s: float) -> tuple[float, float]:
        """(latitude_deg, longitude_deg) of this state carried to `time_s` with its
        over-ground velocity; NaNs without a datum or before a GPS fix anchored it."""
        if math.isnan(self.datum_latitude_deg) or not self.position_anchored:
            return math.nan, math.nan
        dt = time_s - self.time_s
        east = self.east_m + self.velocity_east_m_s * dt
        north = self.north_m + self.velocity_north_m_s * dt
        lat, lon = LocalTangentPlane(self.datum_latitude_deg,
                                     self.datum_longitude_deg).to_geodetic(east, north)
        return float(lat), float(lon)
