"""Forecast of the current's depth-mean level across dives (pure numpy, no ROS).

Under water no row measures the absolute level of the current, so the next dive's level
rests on its prior: the last post-dive profile. Here that profile keeps its *shape* (the
ADCP in the window refines it) and its depth-mean *level* is replaced by a forecast from
the post-dive levels of all earlier dives of the mission: persistence, exponential
smoothing, a damped local trend, or a tidal (M2 + K1) fit where the history spans a
tidal cycle. The forecast's variance is learned causally from the same model's one-step
errors on the earlier dives, shrunk towards the window's age inflation while few are
known. Chosen by leave-one-mission-out cross validation: docs/method.md §6, "Forecast".

The level's change during a dive is also what the window's reported uncertainty must
hold, though no row under water measures it: `level_change_rate` is the random-walk
rate one pair of successive post-dive profiles shows, `unestimated_level_rate` the rate
the window adds, `unestimated_level_covariance` what a walk of that rate adds to a
state's covariance (docs/method.md §6, "Reported uncertainty").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..types import CurrentProfile

#: The change models (`ForecastSettings.model`).
MODELS = ("persistence", "smoothing", "trend", "tidal")
#: The levels of this many latest dives are kept (a season's mission holds thousands).
MAX_HISTORY = 48
#: Fewest common finite bins for a level taken over the newest profile's bins; with
#: fewer the older profile's own depth mean stands in.
_MIN_COMMON_BINS = 3
#: Hand-overs stamped closer than this (s) are one dive handed over again (re-solved,
#: re-delivered): the newer replaces the older. A dive takes far longer.
SAME_DIVE_S = 600.0
#: Tidal constituents of the tidal model: M2 and K1 periods (h).
TIDAL_PERIODS_H = (12.4206, 23.9345)


@dataclass(frozen=True)
class ForecastSettings:
    """The change model and its constants (from SlidingWindowConfig's forecast_*).

    model: one of MODELS; damping: the share of the last dive-to-dive slope carried
    forward by "trend" (0 = persistence, 1 = straight-line extrapolation); smoothing:
    the weight of the newest level in "smoothing"; prior_rate_m2_s2_per_h: the level
    variance per hour of horizon assumed before any error is seen (the window's
    prior_drift^2); prior_weight: how many observed errors that assumption counts as;
    tidal_min_span_h / tidal_amplitude_std_m_s: the span of history the tidal fit needs
    and its amplitude prior (a ridge, per constituent and component).
    """

    model: str = "trend"
    damping: float = 0.5
    smoothing: float = 0.5
    prior_rate_m2_s2_per_h: float = 1e-4
    prior_weight: float = 2.0
    tidal_min_span_h: float = 24.0
    tidal_amplitude_std_m_s: float = 0.1


@dataclass(frozen=True, eq=False)
class DiveProfile:
    """One finished dive's post-dive profile as the forecast keeps it: its time (s; the
    window stamps it at the fix that ended the dive), depths (m) and complex velocity
    (m/s, NaN where unknown)."""

    time_s: float
    depth_m: np.ndarray
    velocity: np.ndarray


@dataclass(frozen=True)
class LevelForecast:
    """The forecast level (complex m/s) at `time_s`, its per-component variance
    (m^2/s^2), the newest dive's own level on the same bins and the one-step errors it
    was learned from (how many)."""

    time_s: float
    level: complex
    variance_m2_s2: float
    newest_level: complex
    n_errors: int


def dive_profile(profile: CurrentProfile, time_s: float) -> DiveProfile:
    """`profile` as history (velocity NaN where either component or std is not finite)."""
    u = np.asarray(profile.velocity_east_m_s) + 1j * np.asarray(profile.velocity_north_m_s)
    ok = np.isfinite(u) & np.isfinite(profile.std_east_m_s) & np.isfinite(profile.std_north_m_s)
    return DiveProfile(float(time_s), np.asarray(profile.depth_m, float).copy(),
                       np.where(ok, u, np.nan + 0j))


def levels(history) -> tuple[np.ndarray, np.ndarray]:
    """(times s, complex levels m/s) of `history` (oldest first): each profile's mean over
    the newest profile's finite bins it also covers (so that a change of depth range is
    not taken for a change of the current), else over its own finite bins."""
    newest = history[-1]
    ok_new = np.isfinite(newest.velocity)
    bins, u_new = newest.depth_m[ok_new], newest.velocity[ok_new]
    ref = complex(np.mean(u_new)) if u_new.size else complex(math.nan, math.nan)
    out = []
    for dive in history:
        ok = np.isfinite(dive.velocity)
        if not ok.any():
            out.append(complex(math.nan, math.nan))
            continue
        z, u = dive.depth_m[ok], dive.velocity[ok]
        sel = (bins >= z[0]) & (bins <= z[-1])
        if sel.sum() >= _MIN_COMMON_BINS:
            # the newest's level plus this dive's mean difference from it on the bins
            # both cover (either way round, a change of depth range is not a change)
            common = bins[sel]
            out.append(ref + complex(np.mean(np.interp(common, z, u.real)
                                              + 1j * np.interp(common, z, u.imag)
                                              - u_new[sel])))
        else:
            out.append(complex(np.mean(u)))
    t = np.array([d.time_s for d in history], float)
    lv = np.array(out, complex)
    keep = np.isfinite(lv)
    return t[keep], lv[keep]


def predict(times_s: np.ndarray, level: np.ndarray, time_s: float,
            settings: ForecastSettings) -> complex:
    """The model's level at `time_s` from the levels at `times_s` (oldest first, >= 1)."""
    model = settings.model
    if model == "persistence" or level.size == 1:
        return complex(level[-1])
    if model == "smoothing":
        s = level[0]
        for x in level[1:]:
            s = s + settings.smoothing * (x - s)
        return complex(s)
    if model == "tidal":
        return _tidal(times_s, level, time_s, settings) if spans_tide(times_s, settings) \
            else complex(level[-1])
    if model not in MODELS:
        raise ValueError(f"unknown forecast model {model!r}")
    dt = times_s[-1] - times_s[-2]
    slope = (level[-1] - level[-2]) / dt if dt > 0 else 0j
    return complex(level[-1] + settings.damping * slope * (time_s - times_s[-1]))


def spans_tide(times_s, settings: ForecastSettings) -> bool:
    """The history at `times_s` (s, oldest first) is long enough for the tidal fit."""
    return (times_s[-1] - times_s[0]) / 3600.0 >= settings.tidal_min_span_h


def _tidal(times_s, level, time_s, settings: ForecastSettings) -> complex:
    """Mean + M2 + K1 harmonics fitted to the levels (ridge on the amplitudes, relative
    to the noise of a level: the prior rate over the typical spacing), evaluated at
    time_s; the mean is free."""
    def design(t):
        h = np.atleast_1d(t) / 3600.0
        cols = [np.ones_like(h)]
        for period in TIDAL_PERIODS_H:
            cols += [np.cos(2 * np.pi * h / period), np.sin(2 * np.pi * h / period)]
        return np.column_stack(cols)

    g = design(times_s)
    spacing_h = max(float(np.median(np.diff(times_s))) / 3600.0, 1e-3)
    noise_var = settings.prior_rate_m2_s2_per_h * spacing_h
    # (a floor: prior_drift 0 made the fit singular with fewer than 5 levels)
    ridge = np.full(g.shape[1], max(noise_var, 1e-8) / settings.tidal_amplitude_std_m_s ** 2)
    ridge[0] = 0.0
    coef = np.linalg.solve(g.T @ g + np.diag(ridge), g.T @ level)
    return complex((design(time_s) @ coef)[0])


def forecast(history, time_s: float, settings: ForecastSettings) -> LevelForecast | None:
    """The level forecast at `time_s` from `history` (DiveProfile, oldest first), its
    variance from the model's own one-step errors on the earlier dives, per hour of
    horizon, shrunk towards prior_rate (prior_weight pseudo-errors). None without a
    level to start from, and for the tidal model before the history spans
    tidal_min_span_h."""
    t, lv = levels(history)
    if lv.size == 0 or (settings.model == "tidal" and not spans_tide(t, settings)):
        return None   # (tidal: the profile as solved until the history spans a tide)
    rates = []
    for i in range(1, lv.size):
        hours = (t[i] - t[i - 1]) / 3600.0
        if hours >= SAME_DIVE_S / 3600.0:
            e = lv[i] - predict(t[:i], lv[:i], t[i], settings)
            rates.append(0.5 * abs(e) ** 2 / hours)
    k0 = settings.prior_weight
    rate = (k0 * settings.prior_rate_m2_s2_per_h + sum(rates)) / (k0 + len(rates)) \
        if k0 + len(rates) > 0 else settings.prior_rate_m2_s2_per_h
    horizon_h = max(time_s - t[-1], 0.0) / 3600.0
    return LevelForecast(float(time_s), predict(t, lv, time_s, settings),
                         float(rate * horizon_h), complex(lv[-1]), len(rates))


def shifted_profile(profile: CurrentProfile, shift: complex) -> CurrentProfile:
    """`profile` with `shift` (complex m/s) added to every bin (NaNs stay NaN)."""
    return CurrentProfile(profile.time_s, profile.depth_m,
                          profile.velocity_east_m_s + shift.real,
                          profile.velocity_north_m_s + shift.imag,
                          profile.std_east_m_s, profile.std_north_m_s,
                          profile.observation_count, label=profile.label)


def level_change_rate(previous: DiveProfile, newest: DiveProfile) -> float | None:
    """The rate (per component, m^2/s^2 per hour) of a random walk of the level that the
    change between two successive post-dive profiles shows: 0.5 |level change|^2 over the
    hours between their times, both levels over the newest profile's bins (`levels`).
    None without a level in either or without time between them."""
    hours = (newest.time_s - previous.time_s) / 3600.0
    if not hours >= SAME_DIVE_S / 3600.0:
        return None
    _t, lv = levels((previous, newest))
    return 0.5 * abs(lv[1] - lv[0]) ** 2 / hours if lv.size == 2 else None


@dataclass(frozen=True)
class LevelHistory:
    """What the window keeps of the hand-overs (`SlidingWindowEstimator.hand_over`): their
    post-dive profiles as solved (`DiveProfile`, stamped at the fix that ended each dive,
    oldest first) and, for each, the `level_change_rate` from the one before it (None:
    the first, or no level in either), the last MAX_HISTORY."""

    profiles: tuple = ()
    rates: tuple = ()

    def with_profile(self, profile: CurrentProfile) -> LevelHistory:
        """This history with the hand-over profile `profile` added: one stamped within
        SAME_DIVE_S after the newest replaces it (that dive handed over again, re-solved
        or re-delivered), an older one is ignored (`older_than_newest`)."""
        new = dive_profile(profile, profile.time_s)
        profiles, rates = self.profiles, self.rates
        if self.older_than_newest(profile):
            return self
        if profiles and new.time_s <= profiles[-1].time_s + SAME_DIVE_S:
            profiles, rates = profiles[:-1], rates[:-1]
        rate = level_change_rate(profiles[-1], new) if profiles else None
        return LevelHistory((profiles + (new,))[-MAX_HISTORY:], (rates + (rate,))[-MAX_HISTORY:])

    def holds(self, profile: CurrentProfile) -> bool:
        """`profile` is the newest hand-over, as it was taken (a latched re-delivery:
        taking it again would forget what the dive since has shown)."""
        if not self.profiles or self.profiles[-1].time_s != profile.time_s:
            return False
        again, newest = dive_profile(profile, profile.time_s), self.profiles[-1]
        return np.array_equal(again.velocity, newest.velocity, equal_nan=True) \
            and np.array_equal(again.depth_m, newest.depth_m)

    def older_than_newest(self, profile: CurrentProfile) -> bool:
        """`profile` is stamped before the newest hand-over: an earlier dive's (or an
        earlier fix's), come too late to be the prior of the next one."""
        return bool(self.profiles) and profile.time_s < self.profiles[-1].time_s

    @property
    def observed_rates(self) -> list[float]:
        """The rates the successive pairs showed (those with a level in both)."""
        return [r for r in self.rates if r is not None]

    def forecast(self, settings: ForecastSettings | None) -> LevelForecast | None:
        """The level forecast of the next dive, one dive cycle (the time between the last
        two hand-overs) after the newest -- each level is a dive's, stamped at the fix
        that ended it, so that is where the next one will be stamped -- or None: no
        settings, fewer than two hand-overs, or nothing to say yet (`forecast`)."""
        if settings is None or len(self.profiles) < 2:
            return None
        newest = self.profiles[-1].time_s
        return forecast(self.profiles, 2 * newest - self.profiles[-2].time_s, settings)


def unestimated_level_rate(observed_rates, prior_m_s_per_sqrt_h: float,
                           carried_m_s_per_sqrt_h: float) -> float:
    """The level's walk rate (per component, m^2/s^2 per hour) the window's reported
    covariance adds: the mean of the `observed_rates` (`level_change_rate` of the
    mission's successive hand-overs), `prior_m_s_per_sqrt_h`^2 before there is one (0:
    off), less what the prior's age inflation already carries
    (`carried_m_s_per_sqrt_h`^2, prior_drift), at least 0."""
    if prior_m_s_per_sqrt_h == 0:
        return 0.0
    rate = float(np.mean(observed_rates)) if len(observed_rates) else prior_m_s_per_sqrt_h ** 2
    return max(rate - carried_m_s_per_sqrt_h ** 2, 0.0)


def walk_rate_in_effect(history: LevelHistory, last_forecast, config) -> float:
    """The level's walk rate (per component, m^2/s^2 per hour) the window's reported
    covariance adds after its newest hand-over: 0 without one, or after one the
    forecast moved (`last_forecast`: its variance carries the change), else
    `unestimated_level_rate` of `history` with `config`'s (a SlidingWindowConfig)
    level_change_prior and prior_drift."""
    if not history.profiles or last_forecast is not None:
        return 0.0
    return unestimated_level_rate(history.observed_rates,
                                  config.level_change_prior_m_s_per_sqrt_h,
                                  config.prior_drift_m_s_per_sqrt_h)


def level_model_values(history: LevelHistory, last_forecast, config,
                       time_s: float | None) -> dict:
    """The across-dive level model as /diagnostics values (docs/topics.md): hand-overs
    held and the changes seen between them, the walk the reported covariance adds now
    (m/s per sqrt(h); 0: none), the hours from the newest hand-over's profile to
    `time_s` (the estimate's time), and the newest hand-over's forecast: the change it
    made to the level (m/s), its std (m/s) and the one-step errors it was learned from."""
    rates = history.observed_rates
    values = {"level.forecast_model": config.forecast_model,
              "level.handovers_held": len(history.profiles),
              "level.changes_seen": len(rates),
              "level.walk_m_s_per_sqrt_h": math.sqrt(
                  walk_rate_in_effect(history, last_forecast, config))}
    if rates:
        values["level.observed_walk_m_s_per_sqrt_h"] = math.sqrt(float(np.mean(rates)))
    if history.profiles and time_s is not None:
        values["level.hours_since_handover"] = (time_s - history.profiles[-1].time_s) / 3600.0
    if last_forecast is not None:
        values["level.forecast_change_m_s"] = abs(last_forecast.level
                                                  - last_forecast.newest_level)
        values["level.forecast_std_m_s"] = math.sqrt(last_forecast.variance_m2_s2)
        values["level.forecast_errors"] = last_forecast.n_errors
    return values


def unestimated_level_covariance(rate_m2_s2_per_h: float, level_age_at_fix_s: float,
                                 since_fix_s: float) -> np.ndarray:
    """The covariance (4 x 4, [east, north, v_east, v_north], m and m/s) that a random walk
    of the level at `rate_m2_s2_per_h` (per component), started when the level was last
    known, adds to a state `since_fix_s` (T) after the last fix, that fix having come
    `level_age_at_fix_s` (A) after the level was known. The over-ground velocity carries
    the level's error d(s), the position its integral since the fix:
    var p = r (A T^2 + T^3 / 3), cov(p, v) = r (A T + T^2 / 2), var v = r (A + T), r the
    rate per second; east and north are independent."""
    r = rate_m2_s2_per_h / 3600.0
    a, t = max(level_age_at_fix_s, 0.0), max(since_fix_s, 0.0)
    block = r * np.array([[a * t * t + t ** 3 / 3.0, a * t + t * t / 2.0],
                          [a * t + t * t / 2.0, a + t]])
    return np.kron(block, np.eye(2))
