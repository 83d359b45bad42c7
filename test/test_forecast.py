"""The forecast of the current's level across dives (estimators/forecast.py) and its use
in the hand-over and the window."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from glider_adcp_nav.errors import ConfigError
from glider_adcp_nav.estimators import forecast
from glider_adcp_nav.estimators.forecast import DiveProfile, ForecastSettings, LevelHistory
from glider_adcp_nav.estimators.sliding_window import SlidingWindowConfig
from glider_adcp_nav.types import CurrentProfile

DEPTHS = np.arange(0.0, 201.0, 5.0)
HOUR = 3600.0
EPOCH_S = 1.7e9


def history(levels, times_h, depths=DEPTHS, shape=None):
    """Dive profiles of the given complex levels (plus a common shear `shape`)."""
    shape = np.zeros(depths.size) if shape is None else shape
    return tuple(DiveProfile(t * HOUR, depths, level + shape)
                 for level, t in zip(levels, times_h))


def test_each_model_on_a_straight_line_of_levels():
    levels = [0.10 + 0.02j * k for k in range(4)]    # +0.02 m/s north per 2 h
    hist = history(levels, [0, 2, 4, 6])
    at = 8 * HOUR
    last = levels[-1]
    persistence = forecast.forecast(hist, at, ForecastSettings("persistence"))
    assert persistence.level == pytest.approx(last)
    assert persistence.newest_level == pytest.approx(last)
    full = forecast.forecast(hist, at, ForecastSettings("trend", damping=1.0))
    assert full.level == pytest.approx(last + 0.02j)
    half = forecast.forecast(hist, at, ForecastSettings("trend", damping=0.5))
    assert half.level == pytest.approx(last + 0.01j)
    smooth = forecast.forecast(hist, at, ForecastSettings("smoothing", smoothing=1.0))
    assert smooth.level == pytest.approx(last)
    lagged = forecast.forecast(hist, at, ForecastSettings("smoothing", smoothing=0.5))
    assert abs(lagged.level - last) > 0.005            # smoothing lags a trend
    # The exact model for this series makes no one-step error once it has two levels
    # (from one it is persistence: 0.02 m/s in 2 h, 1e-4 m^2/s^2 per hour per component);
    # the variance is that and the prior (2 pseudo-errors of 1e-4 per hour) over 5, times
    # the 2 h horizon; persistence's is larger.
    assert full.n_errors == 3
    assert full.variance_m2_s2 == pytest.approx((2e-4 + 1e-4) / 5 * 2)
    assert persistence.variance_m2_s2 == pytest.approx(5e-4 / 5 * 2)   # errors 1e-4 / h


def test_the_variance_is_learned_from_the_observed_changes():
    rng = np.random.default_rng(3)
    settings = ForecastSettings("persistence", prior_weight=2.0)
    for step_std in (0.01, 0.1):
        steps = step_std * (rng.standard_normal(40) + 1j * rng.standard_normal(40))
        hist = history(np.cumsum(steps), np.arange(40.0))  # one dive an hour
        f = forecast.forecast(hist, 40 * HOUR, settings)
        # Random walk: per-component variance step_std^2 per hour, within sampling error.
        assert math.sqrt(f.variance_m2_s2) == pytest.approx(step_std, rel=0.3)
    one = forecast.forecast(history([0.1j], [0.0]), 2 * HOUR, settings)
    assert one.n_errors == 0 and one.variance_m2_s2 == pytest.approx(2e-4)


def test_a_change_of_depth_range_is_not_a_change_of_level():
    shear = np.linspace(0.3, -0.1, DEPTHS.size)        # strong shear, steady in time
    shallow = np.where(DEPTHS <= 50.0, shear, np.nan)
    hist = (DiveProfile(0.0, DEPTHS, shallow + 0j), DiveProfile(HOUR, DEPTHS, shear + 0j),
            DiveProfile(2 * HOUR, DEPTHS, shallow + 0j))
    times, lv = forecast.levels(hist)
    assert np.allclose(lv, lv[-1])          # the same bins compared each time
    f = forecast.forecast(hist, 3 * HOUR, ForecastSettings("trend", damping=1.0))
    assert f.level == pytest.approx(f.newest_level)


def test_the_tidal_fit_follows_a_tide_once_the_history_spans_it():
    m2 = 2 * np.pi / forecast.TIDAL_PERIODS_H[0]
    hours = np.arange(0.0, 36.0, 2.0)
    tide = 0.05 + 0.1 * np.exp(1j * m2 * hours)
    settings = ForecastSettings("tidal", damping=0.5)
    f = forecast.forecast(history(tide, hours), 37 * HOUR, settings)
    assert abs(f.level - (0.05 + 0.1 * np.exp(1j * m2 * 37))) < 0.01
    # Persistence is off by the tide's change over the horizon.
    assert abs(f.newest_level - (0.05 + 0.1 * np.exp(1j * m2 * 37))) > 0.05
    # Before the history spans a day it has nothing to say: the profile as solved.
    assert forecast.forecast(history(tide[:4], hours[:4]), 7 * HOUR, settings) is None


def test_shifted_profile_and_settings():
    p = CurrentProfile(1.7e9, DEPTHS, np.where(DEPTHS < 100, 0.1, np.nan), np.zeros(DEPTHS.size),
                       np.full(DEPTHS.size, 0.01), np.full(DEPTHS.size, 0.01),
                       np.ones(DEPTHS.size, int), label="prior")
    q = forecast.shifted_profile(p, 0.02 - 0.01j)
    assert np.allclose(q.velocity_east_m_s[DEPTHS < 100], 0.12)
    assert np.isnan(q.velocity_east_m_s[DEPTHS >= 100]).all()
    assert np.allclose(q.velocity_north_m_s, -0.01) and q.label == "prior"
    assert SlidingWindowConfig(forecast_model="none").forecast_settings() is None
    s = SlidingWindowConfig(forecast_model="trend", forecast_trend_damping=0.25,
                            prior_drift_m_s_per_sqrt_h=0.02).forecast_settings()
    assert (s.model, s.damping, s.prior_rate_m2_s2_per_h) == ("trend", 0.25,
                                                              pytest.approx(4e-4))
    with pytest.raises(ConfigError):
        SlidingWindowConfig(forecast_model="crystal_ball")
    with pytest.raises(ConfigError):
        SlidingWindowConfig(forecast_trend_damping=1.5)


def test_the_window_forecasts_the_next_dive_from_the_profiles_it_is_handed():
    """The window keeps the hand-overs' profiles (`LevelHistory`, stamped at the fixes
    that ended their dives) and forecasts the next dive's level a dive cycle after the
    newest; the same offline and on the vehicle, where the post-dive node hands over the
    profiles as solved. A dive handed over again replaces its entry, an older one is
    ignored (either would make a horizon of zero: a level variance of 0)."""
    t0 = EPOCH_S
    levels = LevelHistory()
    for k, level in enumerate((0.10 + 0.0j, 0.12 + 0.0j)):
        levels = levels.with_profile(_profile_at(2.0 * k, level))
    assert len(levels.profiles) == 2
    assert levels.observed_rates == pytest.approx([0.5 * 0.02 ** 2 / 2])
    assert levels.forecast(None) is None
    assert LevelHistory().with_profile(_profile_at(0.0, 0.1 + 0j)).forecast(
        ForecastSettings("trend")) is None                       # one hand-over: nothing
    trend = ForecastSettings("trend", damping=1.0)
    f = levels.forecast(trend)
    assert f.time_s == t0 + 4 * HOUR                              # one 2 h cycle ahead
    # levels 0.11 and 0.13 (the profiles' depth means: +1e-4 per m of shear): a straight
    # line followed at its own pace
    assert f.newest_level == pytest.approx(0.13) and f.level == pytest.approx(0.15 + 0j)
    again = levels.with_profile(_profile_at(2.0, 0.14 + 0.0j))     # the dive re-solved
    assert len(again.profiles) == 2 and again.observed_rates == pytest.approx(
        [0.5 * 0.04 ** 2 / 2])
    assert again.forecast(trend).variance_m2_s2 > 0
    assert levels.with_profile(_profile_at(1.0, 0.5 + 0.0j)) is levels    # older: ignored



def _profile_at(time_h, level, depths=DEPTHS):
    return CurrentProfile(time_s=EPOCH_S + time_h * HOUR, depth_m=depths,
                          velocity_east_m_s=np.full(depths.size, level.real) + depths * 1e-4,
                          velocity_north_m_s=np.full(depths.size, level.imag),
                          std_east_m_s=np.full(depths.size, 0.01),
                          std_north_m_s=np.full(depths.size, 0.01),
                          observation_count=np.ones(depths.size, int), label="prior")


def test_level_change_rate_is_half_the_squared_change_per_hour():
    def at(time_h, level, depths=DEPTHS):
        p = _profile_at(time_h, level, depths)
        return forecast.dive_profile(p, p.time_s)

    before, after = at(1.0, 0.1 + 0.0j), at(3.0, 0.2 + 0.1j)
    # |change|^2 = 0.02 (m/s)^2 over 2 h, per component: 0.005 (m/s)^2 per h
    assert forecast.level_change_rate(before, after) == pytest.approx(0.005)
    # the level over the newest profile's bins: a deeper older profile is cut to them
    deep = at(1.0, 0.1 + 0.0j, np.arange(0.0, 501.0, 5.0))
    assert forecast.level_change_rate(deep, after) == pytest.approx(0.005)
    assert forecast.level_change_rate(after, after) is None          # no time between
    assert forecast.level_change_rate(at(0.0, complex(math.nan, math.nan)), after) is None


def test_unestimated_level_covariance_is_that_of_a_random_walk_integrated():
    """Quadrature of the walk's kernel: the level error d(s) has cov r (min(s1, s2) -
    t_known); the position integrates it from the fix on."""
    rate_h, age, since = 0.0036, 900.0, 2400.0
    got = forecast.unestimated_level_covariance(rate_h, age, since)
    r = rate_h / 3600.0
    s = np.linspace(0.0, since, 2001)                 # time since the fix
    kernel = r * (age + np.minimum.outer(s, s))
    w = np.full(s.size, s[1] - s[0])
    w[[0, -1]] /= 2
    var_p = w @ kernel @ w
    cov_pv = w @ kernel[:, -1]
    var_v = kernel[-1, -1]
    want = np.array([[var_p, cov_pv], [cov_pv, var_v]])
    np.testing.assert_allclose(got[np.ix_([0, 2], [0, 2])], want, rtol=1e-5)
    np.testing.assert_allclose(got[np.ix_([1, 3], [1, 3])], want, rtol=1e-5)
    assert got[0, 1] == got[0, 3] == got[2, 3] == 0.0          # east and north independent
    np.testing.assert_array_equal(got, got.T)
    assert not forecast.unestimated_level_covariance(rate_h, 0.0, 0.0).any()


def test_the_rate_added_is_the_observed_mean_less_what_the_prior_carries():
    assert forecast.unestimated_level_rate([], 0.04, 0.01) == pytest.approx(0.04 ** 2 - 1e-4)
    assert forecast.unestimated_level_rate([0.003, 0.001], 0.04, 0.01) == \
        pytest.approx(0.002 - 1e-4)
    assert forecast.unestimated_level_rate([1e-5], 0.04, 0.01) == 0.0    # never negative
    assert forecast.unestimated_level_rate([0.003], 0.0, 0.01) == 0.0    # off


def test_the_default_window_forecasts_a_tide_once_it_has_a_day_of_hand_overs():
    """The default forecast_model (tidal): nothing before the hand-overs span 24 h (the
    profile as solved: every shared real mission), then the tide's level at the next
    dive's end, which persistence misses."""
    from glider_adcp_nav.estimators.prior import Handover
    from glider_adcp_nav.estimators.sliding_window import SlidingWindowEstimator

    m2 = 2 * np.pi / forecast.TIDAL_PERIODS_H[0]
    tide = lambda h: 0.05 + 0.1 * np.exp(1j * m2 * h)  # noqa: E731
    est = SlidingWindowEstimator(SlidingWindowConfig(max_depth_m=200.0))
    for k in range(14):
        hours = 2.5 * k
        est.hand_over(Handover(_profile_at(hours, tide(hours))))
        assert (est.last_forecast is None) == (hours < 24.0), hours
    f = est.last_forecast
    want = tide(2.5 * 14) + 0.01    # (the profiles' shear adds 0.01 to their depth mean)
    assert abs(f.level - want) < 0.02 and abs(f.newest_level - want) > 0.05


def test_the_level_model_is_reported_as_it_stands():
    """What a pilot reads on /diagnostics (`level_model_values`): nothing held at first;
    after two hand-overs the change between them and the walk the covariance adds (their
    mean less prior_drift^2); once the forecast moves the level, the walk is 0 and the
    forecast's change and std take its place."""
    from glider_adcp_nav.estimators.prior import Handover
    from glider_adcp_nav.estimators.sliding_window import SlidingWindowEstimator

    config = SlidingWindowConfig(max_depth_m=200.0, forecast_model="persistence",
                                 forecast_prior_weight=1.0)
    est = SlidingWindowEstimator(config)
    values = forecast.level_model_values(est.levels, est.last_forecast, config, None)
    assert values == {"level.forecast_model": "persistence", "level.handovers_held": 0,
                      "level.changes_seen": 0, "level.walk_m_s_per_sqrt_h": 0.0}
    est.hand_over(Handover(_profile_at(0.0, 0.10 + 0.0j)))
    values = forecast.level_model_values(est.levels, est.last_forecast, config,
                                         EPOCH_S + 3 * HOUR)
    assert values["level.walk_m_s_per_sqrt_h"] == pytest.approx(math.sqrt(
        config.level_change_prior_m_s_per_sqrt_h ** 2 - config.prior_drift_m_s_per_sqrt_h ** 2))
    assert values["level.hours_since_handover"] == pytest.approx(3.0)
    assert "level.observed_walk_m_s_per_sqrt_h" not in values
    est.hand_over(Handover(_profile_at(2.0, 0.16 + 0.0j)))
    values = forecast.level_model_values(est.levels, est.last_forecast, config, None)
    assert values["level.handovers_held"] == 2 and values["level.changes_seen"] == 1
    assert values["level.observed_walk_m_s_per_sqrt_h"] == pytest.approx(
        math.sqrt(0.5 * 0.06 ** 2 / 2))
    f = est.last_forecast
    assert f is not None and values["level.walk_m_s_per_sqrt_h"] == 0.0
    assert values["level.forecast_std_m_s"] == pytest.approx(math.sqrt(f.variance_m2_s2))
    assert values["level.forecast_change_m_s"] == pytest.approx(abs(f.level - f.newest_level))
    assert values["level.forecast_errors"] == f.n_errors


def test_a_dive_handed_over_again_moments_later_is_one_dive():
    """A re-solved or re-delivered hand-over stamped 1 us (or minutes) after the first:
    one entry, no rate. The rate used to divide the level change by that 1 us (2e4
    m^2/s^2 per hour: a position std of 1.8e6 m three hours on) and stayed in the mean."""
    first = LevelHistory().with_profile(_profile_at(0.0, 0.10 + 0j))
    for lag_s in (1e-6, 0.5, 300.0):
        again = first.with_profile(_profile_at(lag_s / HOUR, 0.12 + 0j))
        assert len(again.profiles) == 1 and again.observed_rates == [], lag_s
        assert again.profiles[0].time_s == pytest.approx(EPOCH_S + lag_s)    # the newer
    two = again.with_profile(_profile_at(3.0, 0.14 + 0j))
    assert two.observed_rates == pytest.approx([0.5 * 0.02 ** 2 / (3.0 - 300.0 / HOUR)])
    assert forecast.level_change_rate(DiveProfile(0.0, DEPTHS, np.full(DEPTHS.size, 0.1 + 0j)),
                                      DiveProfile(1.0, DEPTHS, np.full(DEPTHS.size, 0.2 + 0j))) \
        is None


def test_a_shallow_dive_before_a_deep_one_is_no_change_of_level():
    """A steady sheared current seen by a 30 m trim dive and then a 200 m dive: the
    levels compare the same bins either way round (it read a 0.19 m/s change, a rate
    ten times the default, one way and none the other)."""
    shear = 0.3 - 1e-3 * DEPTHS
    shallow = DEPTHS <= 30.0
    trim = DiveProfile(0.0, DEPTHS, np.where(shallow, shear, np.nan) + 0j)
    deep = DiveProfile(2 * HOUR, DEPTHS, shear + 0j)
    assert forecast.level_change_rate(trim, deep) == pytest.approx(0.0, abs=1e-12)
    later_trim = dataclasses.replace(trim, time_s=4 * HOUR)
    assert forecast.level_change_rate(deep, later_trim) == pytest.approx(0.0, abs=1e-12)


def test_the_tidal_fit_without_prior_drift_does_not_fail():
    """prior_drift 0 (allowed) made the tidal ridge 0 and the solve singular with fewer
    than five levels spanning a day: a LinAlgError out of the node's input worker."""
    levels = history([0.1 + 0j, 0.12 + 0j, 0.11 + 0j], [0.0, 13.0, 25.0])
    f = forecast.forecast(levels, 27.0 * HOUR, ForecastSettings("tidal",
                                                                 prior_rate_m2_s2_per_h=0.0))
    assert np.isfinite(f.level) and np.isfinite(f.variance_m2_s2)


def test_a_hand_over_older_than_the_last_is_refused():
    """An earlier dive's hand-over arriving late used to replace the prior with the
    newest's forecast applied to it; now `check_handover` refuses it and `hand_over`
    raises."""
    from glider_adcp_nav.errors import ValidationError
    from glider_adcp_nav.estimators.prior import Handover
    from glider_adcp_nav.estimators.sliding_window import SlidingWindowEstimator
    from glider_adcp_nav.input_checks import Rejection

    est = SlidingWindowEstimator(SlidingWindowConfig(max_depth_m=200.0))
    est.hand_over(Handover(_profile_at(3.0, 0.1 + 0j)))
    late = Handover(_profile_at(1.0, 0.3 + 0j))
    assert est.check_handover(late).reason is Rejection.PRIOR_TIME_UNMATCHED
    with pytest.raises(ValidationError):
        est.hand_over(late)
    assert est.levels.older_than_newest(late.profile)
    # one a minute older than the newest, too: it would replace the newer one
    just_before = Handover(_profile_at(3.0 - 1.0 / 60.0, 0.3 + 0j))
    assert est.check_handover(just_before).reason is Rejection.PRIOR_TIME_UNMATCHED
    assert est.levels.with_profile(just_before.profile) is est.levels
    assert est.levels.holds(_profile_at(3.0, 0.1 + 0j))
    assert not est.levels.holds(_profile_at(3.0, 0.2 + 0j))
