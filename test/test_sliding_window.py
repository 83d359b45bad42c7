"""Sliding-window estimator: exactness against the batch state-space solution (full
window == batch; short window == batch filtering estimate), bounded memory, rejection
reasons, honesty without GPS, the previous dive's profile as prior."""

import math
from dataclasses import replace

import numpy as np
import pytest
from test_statespace import small_scenario

from glider_adcp_nav.dive import DiveRecord
from glider_adcp_nav.errors import ConfigError, EstimationError, ValidationError
from glider_adcp_nav.estimators.sliding_window import (
    Rejection,
    SlidingWindowConfig,
    SlidingWindowEstimator,
)
from glider_adcp_nav.estimators.statespace import filtering_estimate, solve_state_space
from glider_adcp_nav.simulation import simulate_dive, simulate_mission
from glider_adcp_nav.types import Attitude, CurrentProfile, DepthSample, TtwSample

# Exactness tolerances of the issue: the window and the batch solve the same linear
# problem, so only rounding differs (the normal equations have cond ~1e9 for the
# positions, giving ~1e-5 m; velocities are far better conditioned).
TOL_M_S = 1e-6
TOL_M = 1e-3

ADD = {"ensembles": "add_ensemble", "depths": "add_depth", "attitudes": "add_attitude",
       "ttw": "add_ttw", "gps_fixes": "add_gps_fix"}


def feed(est, record, until=None, on_sample=None):
    """Replay `record` into `est` in time order (DiveRecord.iter_samples); every sample
    of a clean simulated record must be accepted."""
    for t, stream, sample in record.iter_samples():
        if until is not None and t > until:
            break
        outcome = getattr(est, ADD[stream])(sample)
        assert outcome, (stream, outcome)
        if on_sample is not None:
            on_sample(est, t, stream)


def window(record, **changes):
    cfg = SlidingWindowConfig(max_depth_m=150.0, **changes)
    est = SlidingWindowEstimator(cfg)
    first = record.gps_fixes[0]
    est.set_datum(first.latitude_deg, first.longitude_deg)
    return est, cfg


def datum_of(record):
    return (record.gps_fixes[0].latitude_deg, record.gps_fixes[0].longitude_deg)


def assert_state_equals_track_end(estimate, sol):
    s, tr = estimate.state, sol.track
    assert s.time_s == tr.time_s[-1]
    assert abs(s.east_m - tr.east_m[-1]) < TOL_M
    assert abs(s.north_m - tr.north_m[-1]) < TOL_M
    assert abs(s.velocity_east_m_s - tr.velocity_otg_east_m_s[-1]) < TOL_M_S
    assert abs(s.velocity_north_m_s - tr.velocity_otg_north_m_s[-1]) < TOL_M_S
    assert abs(math.sqrt(s.covariance[0, 0]) - tr.east_std_m[-1]) < TOL_M
    assert abs(math.sqrt(s.covariance[1, 1]) - tr.north_std_m[-1]) < TOL_M


def assert_profiles_equal(p, q):
    np.testing.assert_array_equal(np.isfinite(p.velocity_east_m_s),
                                  np.isfinite(q.velocity_east_m_s))
    ok = np.isfinite(q.velocity_east_m_s)
    np.testing.assert_allclose(p.velocity_east_m_s[ok], q.velocity_east_m_s[ok], atol=TOL_M_S)
    np.testing.assert_allclose(p.velocity_north_m_s[ok], q.velocity_north_m_s[ok],
                               atol=TOL_M_S)
    np.testing.assert_allclose(p.std_east_m_s[ok], q.std_east_m_s[ok], atol=TOL_M_S)
    np.testing.assert_array_equal(p.observation_count, q.observation_count)


@pytest.fixture(scope="module")
def dive():
    return simulate_dive(small_scenario(), seed=21)


# Exactness with the current anomaly b off (2 unknowns per node) and on (3).
ANOMALY_STD = [0.0, 0.05]
# ... and with the surface-layer unknown w off and on.
SURFACE_LAYER_STD = [0.0, 0.2]


@pytest.mark.parametrize("layer_std", SURFACE_LAYER_STD)
@pytest.mark.parametrize("anomaly_std", ANOMALY_STD)
def test_full_window_final_estimate_equals_batch(dive, anomaly_std, layer_std):
    record = dive.record
    est, cfg = window(record, window_s=1e6, max_window_states=400,
                      current_anomaly_std_m_s=anomaly_std, surface_layer_std_m_s=layer_std)
    feed(est, record)
    # The dive (120 m) is shallower than the grid (150 m): the estimate eliminates the
    # untouched deep nodes before the dense solve; this compares that path too.
    assert est._profile_tail()[1] is not None
    e = est.estimate()
    sol = solve_state_space(record, cfg.model_config(), datum=datum_of(record))
    assert e.n_states == sol.track.time_s.size  # nothing was marginalised
    assert_state_equals_track_end(e, sol)
    assert_profiles_equal(e.profile, sol.profiles[0])
    assert abs(e.ttw_scale - sol.ttw_scale) < TOL_M_S
    assert e.profile.label == "window" and e.state.position_anchored
    # The whole smoothed track of the window is the batch track.
    np.testing.assert_allclose(e.window_east_m, sol.track.east_m, atol=TOL_M)
    np.testing.assert_allclose(e.window_time_s, sol.track.time_s, rtol=0, atol=0)


@pytest.mark.parametrize("layer_std", SURFACE_LAYER_STD)
@pytest.mark.parametrize("anomaly_std", ANOMALY_STD)
def test_short_window_newest_state_equals_filtering_estimate(dive, anomaly_std, layer_std):
    record = dive.record
    est, cfg = window(record, window_s=120.0, max_window_states=16,
                      current_anomaly_std_m_s=anomaly_std, surface_layer_std_m_s=layer_std)
    t0, t1 = record.submerged_interval_s
    cuts = [record.ensembles[10].time_s, record.bottom_time_s + 200.0, t1 + 150.0]
    estimates = {}
    samples = list(record.iter_samples())
    for i, (t, stream, sample) in enumerate(samples):
        assert getattr(est, ADD[stream])(sample)
        nxt = samples[i + 1][0] if i + 1 < len(samples) else math.inf
        for cut in cuts:
            if t <= cut < nxt:
                estimates[cut] = est.estimate()
    assert len(estimates) == 3
    for cut, e in estimates.items():
        assert e.n_states <= 16
        f = filtering_estimate(record, cut, cfg.model_config(), datum=datum_of(record))
        assert_state_equals_track_end(e, f)
        assert_profiles_equal(e.profile, f.profiles[0])
        assert abs(e.ttw_scale - f.ttw_scale) < TOL_M_S


def test_window_is_bounded_in_states_and_memory(dive):
    record = dive.record
    est, _ = window(record, window_s=60.0, max_window_states=8)
    shape = est._info.shape
    spans = []

    def check(e, t, stream):
        assert e.n_states <= 8
        if e.n_states:
            w = e._slots
            spans.append(w[-1][1] - w[0][1])
    feed(est, record, on_sample=check)
    assert est._info.shape == shape  # fixed-size information matrix
    assert max(spans) <= 60.0 + est.config.time_step_s
    e = est.estimate()
    assert e.n_states <= 8 and e.window_time_s.size == e.n_states
    # Still a sensible estimate at the end of the dive (at the surface, after fixes).
    sol = solve_state_space(record, est.config.model_config(), datum=datum_of(record))
    assert_state_equals_track_end(e, sol)


def test_rejections_have_reasons_and_never_crash(dive):
    r = dive.record
    est, _ = window(r)
    z0 = r.depths[0]
    assert est.add_ttw(r.ttw[0]).reason is Rejection.NO_DEPTH_YET
    assert est.add_depth(z0)
    assert est.add_depth(z0).reason is Rejection.DUPLICATE
    assert est.add_depth(DepthSample(z0.time_s - 1.0, 0.3)).reason is Rejection.OUT_OF_ORDER
    jump = est.add_depth(DepthSample(z0.time_s + 1.0, z0.depth_m + 50.0))
    assert jump.reason is Rejection.IMPLAUSIBLE_DEPTH_RATE and "m/s" in jump.detail
    assert est.add_ensemble("not an ensemble").reason is Rejection.WRONG_TYPE
    assert est.add_gps_fix(None).reason is Rejection.WRONG_TYPE
    e0 = r.ensembles[0]
    nan = np.full(e0.n_cells, np.nan)
    empty = replace(e0, velocity_east_m_s=nan, velocity_north_m_s=nan)
    assert est.add_ensemble(empty).reason is Rejection.NO_VALID_CELLS
    deep = replace(e0, cell_depth_m=np.full(e0.n_cells, 900.0))
    assert est.add_ensemble(deep).reason is Rejection.BELOW_DEPTH_GRID
    fast = TtwSample(z0.time_s + 2.0, 2.5, 0.0)
    assert est.add_ttw(fast).reason is Rejection.IMPLAUSIBLE_SPEED
    fix = r.gps_fixes[0]
    assert est.add_gps_fix(replace(fix, time_s=z0.time_s + 3.0))
    far = replace(fix, time_s=z0.time_s + 4.0, latitude_deg=fix.latitude_deg + 0.1)
    assert est.add_gps_fix(far).reason is Rejection.IMPLAUSIBLE_GPS_JUMP
    assert est.add_ttw(TtwSample(z0.time_s + 2.5, 0.2, 0.0)).reason is Rejection.OUT_OF_ORDER
    assert est.add_depth(DepthSample(z0.time_s + 30.0, 30.0))
    sub = replace(fix, time_s=z0.time_s + 31.0)
    assert est.add_gps_fix(sub).reason is Rejection.GPS_WHILE_SUBMERGED
    assert est.add_attitude(Attitude(z0.time_s, 0.1, 0.0, 0.0))
    assert est.add_attitude(Attitude(z0.time_s, 0.1, 0.0, 0.0)).reason is Rejection.DUPLICATE
    counts = est.rejections
    assert counts["duplicate"] == 2 and counts["out_of_order"] == 2
    assert sum(counts.values()) == 13 and len(counts) == 10  # every reason but none lost
    assert est.estimate().state.position_anchored  # the accepted fix is in


def test_without_gps_position_is_not_anchored(dive):
    r = dive.record
    no_gps = DiveRecord(ensembles=r.ensembles, depths=r.depths, ttw=r.ttw)
    est = SlidingWindowEstimator(SlidingWindowConfig(max_depth_m=150.0))
    feed(est, no_gps, until=r.ensembles[15].time_s)
    s = est.estimate().state
    assert not s.position_anchored and math.isnan(s.datum_latitude_deg)
    big = est.config.initial_position_std_m
    assert s.position_std_m[0] > 0.5 * big and s.position_std_m[1] > 0.5 * big
    # The velocity is still estimated from the ADCP and the flight model.
    assert math.sqrt(s.covariance[2, 2]) < 0.3
    # Once a fix arrives at the surface the position becomes anchored.
    est2, _ = window(r)
    feed(est2, r, until=r.gps_fixes[0].time_s)
    s2 = est2.estimate().state
    assert s2.position_anchored and s2.position_std_m[0] < 3 * r.gps_fixes[0].horizontal_std_m


def test_previous_dive_profile_as_prior():
    first, second = simulate_mission(small_scenario(), 2, seed=8)
    cfg = SlidingWindowConfig(max_depth_m=150.0, window_s=120.0, max_window_states=16)
    post = solve_state_space(first.record, cfg.model_config()).profiles[0]
    est = SlidingWindowEstimator(cfg)
    fix = second.record.gps_fixes[0]
    est.set_datum(fix.latitude_deg, fix.longitude_deg)
    est.set_prior_profile(post)
    feed(est, second.record)
    e = est.estimate()
    batch = solve_state_space(second.record, cfg.model_config(), prior=post,
                              datum=(fix.latitude_deg, fix.longitude_deg))
    assert_state_equals_track_end(e, batch)
    assert_profiles_equal(e.profile, batch.profiles[0])
    # The prior helps: the profile is at least as certain as without it.
    alone = solve_state_space(second.record, cfg.model_config()).profiles[0]
    ok = np.isfinite(alone.std_east_m_s)
    assert np.all(e.profile.std_east_m_s[ok] <= alone.std_east_m_s[ok] + 1e-12)


def _flat_prior(time_s, depth):
    return CurrentProfile(time_s=time_s, depth_m=depth,
                          velocity_east_m_s=np.full(depth.size, 0.1),
                          velocity_north_m_s=np.zeros(depth.size),
                          std_east_m_s=np.full(depth.size, 0.01),
                          std_north_m_s=np.full(depth.size, 0.01),
                          observation_count=np.ones(depth.size, int), label="prior")


def test_prior_set_later_is_inflated_and_reset_dive_carries_on(dive):
    r = dive.record
    now = r.ensembles[5].time_s
    depth = np.arange(0.0, 151.0, 5.0)
    profiles = {}
    for age_s in (0.0, 7200.0):
        est, _ = window(r, prior_drift_m_s_per_sqrt_h=0.03)   # (the figures below use it)
        feed(est, r, until=now)
        est.set_prior_profile(_flat_prior(now - age_s, depth))
        profiles[age_s] = est.estimate().profile
    deep = depth > 120.0  # no cell has reached these bins yet
    fresh, aged = profiles[0.0], profiles[7200.0]
    # Age 3 h (2 h + the 1 h lead) against 1 h: the coherent drift variance triples,
    # std sqrt(0.01^2 + 3 * 0.03^2) ~ 0.053 against sqrt(0.01^2 + 0.03^2) ~ 0.032.
    assert np.all(aged.std_east_m_s[deep] > 1.5 * fresh.std_east_m_s[deep])
    assert np.all(fresh.std_east_m_s[deep] < 0.035)
    assert np.all(np.abs(aged.velocity_east_m_s[deep] - 0.1) < 0.05)
    assert np.all(aged.observation_count == 0)  # counts restart with the new profile
    est.reset_dive()
    rest = [(t, s, x) for t, s, x in r.iter_samples() if t > now]
    for _t, stream, sample in rest[:200]:
        assert getattr(est, ADD[stream])(sample)
    e = est.estimate()
    assert np.isfinite(e.state.east_m) and e.n_states > 1


def test_estimate_needs_data_and_config_errors():
    est = SlidingWindowEstimator()
    with pytest.raises(EstimationError, match="no estimate yet"):
        est.estimate()
    with pytest.raises(ValidationError, match="SlidingWindowConfig"):
        SlidingWindowEstimator({"window_s": 10})
    for changes, name in (({"max_depth_m": 0.0}, "max_depth_m"),
                          ({"window_s": -1.0}, "window_s"),
                          ({"max_window_states": 0}, "max_window_states"),
                          ({"max_window_states": True}, "max_window_states"),
                          ({"robust": True}, "robust"),
                          ({"descent_ascent_profiles": True}, "descent_ascent_profiles"),
                          ({"adcp_cell_noise_m_s": 0.0}, "adcp_cell_noise_m_s")):
        with pytest.raises(ConfigError, match=name):
            SlidingWindowConfig(**changes)
    with pytest.raises(ValidationError, match="CurrentProfile"):
        est.set_prior_profile([0.1, 0.2])
    # The shared settings are inherited, not copied: one default each.
    assert SlidingWindowConfig().adcp_cell_noise_m_s == \
        SlidingWindowConfig().model_config().adcp_cell_noise_m_s


def test_innovation_statistics_are_reported(dive):
    r = dive.record
    est, _ = window(r)
    feed(est, r, on_sample=lambda e, t, s: e.estimate() if s == "ensembles" else None)
    stats = est.estimate().innovation_stats
    assert stats.n_adcp == len(r.ensembles) - 1  # the first has no prediction
    # Simulated cells have ~0.02 m/s noise against the assumed 0.025: normalised
    # innovations well below 1 (plus prediction error), not absurd.
    assert 0.01 < stats.mean_adcp_normalised_sq < 2.0
    # The last fix's innovation is the surfacing error of the filter (the level of the
    # current is only closed by that fix): finite, and smaller than dead reckoning's
    # ~200 m on this dive.
    assert stats.n_gps >= 1 and 0.0 < stats.last_gps_innovation_m < 200.0
    assert est.estimate().update_seconds >= 0.0


@pytest.mark.slow
def test_mission_of_dives_stays_bounded_and_beats_dead_reckoning():
    """Three consecutive dives through one estimator, the window's own profile carried
    to the next dive (reset_dive at each new record). At each surfacing, the estimate
    made before the first post-dive fix is compared with that fix: it must beat dead
    reckoning with the flight model alone (which ignores the current and the 25 % slow
    model: hundreds of metres here), and the memory stays that of the window."""
    from glider_adcp_nav.estimators.baselines import dead_reckon_model_only
    from glider_adcp_nav.geodesy import LocalTangentPlane

    est = SlidingWindowEstimator(SlidingWindowConfig(max_depth_m=150.0, window_s=120.0,
                                                     max_window_states=16))
    shape = est._info.shape
    for k, sim in enumerate(simulate_mission(small_scenario(), 3, seed=5)):
        r = sim.record
        if k:
            est.reset_dive()
        post = r.post_dive_fix
        surfacing = None
        for _t, stream, sample in r.iter_samples():
            if sample is post:
                surfacing = est.estimate().state
            assert getattr(est, ADD[stream])(sample)
            assert est.n_states <= 16
        assert surfacing is not None and surfacing.position_anchored
        plane = LocalTangentPlane(surfacing.datum_latitude_deg, surfacing.datum_longitude_deg)
        fe, fn = plane.to_enu(post.latitude_deg, post.longitude_deg)
        ours = math.hypot(surfacing.east_m - fe, surfacing.north_m - fn)
        dr = dead_reckon_model_only(r)
        pre = r.pre_dive_fix
        de, dn = plane.to_enu(pre.latitude_deg, pre.longitude_deg)  # DR starts at pre fix
        dr_err = math.hypot(de + dr.east_m[-1] - fe, dn + dr.north_m[-1] - fn)
        assert ours < 0.5 * dr_err, (k, ours, dr_err)
    assert est._info.shape == shape


def test_cached_deep_tail_and_the_rollback_copy_are_those_of_the_current_information():
    """The eliminated deep profile nodes are kept between solves while no change
    reaches them, and the rollback snapshot then copies only the rest: over a mission
    (the datum moved and the profile reset at each dive, a prediction at every fix, the
    window full, now and then a prior row on the deepest node, which changes the tail
    but not which nodes are in it, and a rollback) every solve's tail equals one
    computed afresh from the information as it is, the snapshot equals the information
    exactly, and the cache is actually used."""
    from glider_adcp_nav.estimators import information_form
    from glider_adcp_nav.estimators.state_space_model import scalar_prior_rows

    est = SlidingWindowEstimator(SlidingWindowConfig(max_depth_m=300.0, window_s=600.0,
                                                     max_window_states=24))
    fresh = information_form.eliminated_tail
    computed = []

    def counting(*args):
        computed.append(args[-1])
        return fresh(*args)

    checked = 0
    for k, sim in enumerate(simulate_mission(small_scenario(), 3, seed=7)):
        if k:
            est.reset_dive()
            fix = sim.record.pre_dive_fix
            est.move_datum(fix.latitude_deg, fix.longitude_deg)
        for _t, stream, sample in sim.record.iter_samples():
            if stream == "gps_fixes" and est.n_states:
                est.predict(sample.time_s)
            assert getattr(est, ADD[stream])(sample)
            if stream != "ensembles":
                continue
            if checked % 40 == 39:
                est._add_rows(scalar_prior_rows(est._nj - 1, 0.1 * checked, 0.5),
                              structural=True)
            if checked == 150:
                est._roll_back("sample")  # (as after a failed update)
            information_form.eliminated_tail = counting
            try:
                est.estimate()
            finally:
                information_form.eliminated_tail = fresh
            n_act, cached = est._profile_tail()
            expected = fresh(est._info, est._eta, est._nj, n_act)
            assert cached is not None and expected is not None
            for a, b in zip(cached, expected):
                np.testing.assert_array_equal(a, b)
            np.testing.assert_array_equal(est._last_good["_info"], est._info)
            np.testing.assert_array_equal(est._last_good["_eta"], est._eta)
            checked += 1
    assert checked > 100
    assert 0 < len(computed) < checked / 3


def test_moving_the_datum_is_an_exact_translation(dive):
    """move_datum re-anchors the map frame: the same geodetic position, velocity,
    profile and covariance, the positions shifted by the new origin's offset."""
    from glider_adcp_nav.geodesy import LocalTangentPlane

    r = dive.record
    est, _ = window(r, surface_layer_std_m_s=0.2)
    feed(est, r, until=r.ensembles[40].time_s)
    before = est.estimate()
    lat0, lon0 = before.state.position_at(before.state.time_s + 60.0)
    new = (before.state.datum_latitude_deg + 0.03, before.state.datum_longitude_deg - 0.04)
    est.move_datum(*new)
    after = est.estimate()
    e, n = LocalTangentPlane(before.state.datum_latitude_deg,
                             before.state.datum_longitude_deg).to_enu(*new)
    assert after.state.east_m == pytest.approx(before.state.east_m - float(e), abs=1e-6)
    assert after.state.north_m == pytest.approx(before.state.north_m - float(n), abs=1e-6)
    assert (after.state.datum_latitude_deg, after.state.datum_longitude_deg) == new
    lat1, lon1 = after.state.position_at(after.state.time_s + 60.0)
    # Two tangent planes 5 km apart are not exactly a translation of each other (their
    # norths differ by the meridian convergence, ~5e-4 rad here): under a metre.
    assert LocalTangentPlane(lat0, lon0).to_enu(lat1, lon1) == pytest.approx((0, 0), abs=1.0)
    assert after.state.velocity_east_m_s == pytest.approx(before.state.velocity_east_m_s,
                                                          abs=1e-9)
    np.testing.assert_allclose(after.state.covariance, before.state.covariance, atol=1e-6)
    assert_profiles_equal(after.profile, before.profile)
    # The rest of the dive goes on in the new frame: every sample is still accepted.
    for _t, stream, sample in [x for x in r.iter_samples() if x[0] > before.state.time_s]:
        assert getattr(est, ADD[stream])(sample)


def test_hand_over_replaces_the_scale_and_surface_layer_unless_a_short_dive(dive):
    """A post-dive hand-over starts the next dive from its profile, scale and surface
    layer (the window's own a is forgotten); a short dive's hand-over keeps the
    window's a."""
    from glider_adcp_nav.estimators.prior import Handover, is_short_dive

    r = dive.record
    depth = np.arange(0.0, 151.0, 5.0)
    profile = _flat_prior(r.ensembles[30].time_s, depth)
    scales = {}
    for label, scale in (("full", 1.3 + 0.1j), ("short", None)):
        est, _ = window(r, surface_layer_std_m_s=0.2)
        feed(est, r, until=r.ensembles[30].time_s)
        own = est.estimate().ttw_scale
        est.hand_over(Handover(profile, scale, 1e-4, 0.05 - 0.1j, 1e-4,
                               short_dive=scale is None))
        scales[label] = (own, est.estimate().ttw_scale)
    assert scales["full"][1] == pytest.approx(abs(1.3 + 0.1j), abs=1e-3)
    assert scales["short"][1] == pytest.approx(scales["short"][0], abs=1e-6)
    assert is_short_dive(29.0, 200) and is_short_dive(500.0, 10)
    assert not is_short_dive(500.0, 200)


def test_predict_is_the_window_carried_by_its_own_model_and_changes_nothing(dive):
    """predict(t) = the window after a fix at t that carries no information (the same
    filling nodes and surface-drift rows; its GPS row of 100 km std), and the window is
    left as it was."""
    record = dive.record
    fix = record.post_dive_fix
    est, _ = window(record)
    feed(est, record, until=fix.time_s - 1e-3)
    # The flight model still says 0.3 m/s east at the surface (as on real Seaglider
    # dives, whose last TTW sample is at 0.4-0.7 m), then no data for five minutes; a fix
    # of 100 km std (the others: 5 m).
    assert est.add_ttw(TtwSample(fix.time_s - 0.5, 0.3, 0.0))
    end = replace(fix, time_s=fix.time_s + 300.0, horizontal_std_m=1e5)
    last = est.estimate()
    before = est.state_arrays()
    pred = est.predict(end.time_s)
    assert pred.state.time_s == end.time_s
    after = est.state_arrays()
    assert before.keys() == after.keys()
    for key in before:
        np.testing.assert_array_equal(before[key], after[key], err_msg=key)
    assert est.estimate().state.time_s == last.state.time_s
    assert est.add_gps_fix(end)
    vague = est.estimate().state
    assert abs(pred.state.east_m - vague.east_m) < 0.05
    assert abs(pred.state.north_m - vague.north_m) < 0.05
    assert abs(pred.state.velocity_east_m_s - vague.velocity_east_m_s) < 1e-5
    assert abs(pred.state.velocity_north_m_s - vague.velocity_north_m_s) < 1e-5
    # Not the newest state's velocity carried (which holds that TTW): ~0.3 m/s x 300 s.
    dt = end.time_s - last.state.time_s
    assert last.state.east_m + last.state.velocity_east_m_s * dt - pred.state.east_m > 50.0


def test_the_level_change_is_in_the_reported_covariance_not_in_the_estimate(dive):
    """After a hand-over the reported covariance holds a random walk of the level
    (forecast.unestimated_level_covariance) at the configured rate until two hand-overs
    show one, then at the rate they show, less prior_drift's; the estimate does not move
    and a checkpoint keeps it."""
    from glider_adcp_nav.estimators import forecast
    from glider_adcp_nav.estimators.prior import Handover

    r = dive.record
    depth = np.arange(0.0, 151.0, 5.0)
    at = r.ensembles[30].time_s
    first = _flat_prior(at - 1800.0, depth)
    second = replace(first, time_s=at - 600.0,
                     velocity_north_m_s=first.velocity_north_m_s + 0.06)
    windows = {}
    for sigma0 in (0.0, 0.05):
        est, cfg = window(r, level_change_prior_m_s_per_sqrt_h=sigma0)
        feed(est, r, until=at)
        before = est.estimate().state.covariance
        est.hand_over(Handover(first))
        one = est.estimate()
        est.hand_over(Handover(second))
        windows[sigma0] = (est, cfg, before, one, est.estimate())
    est, cfg, before, one, two = windows[0.05]
    _e, _c, before_off, one_off, two_off = windows[0.0]
    np.testing.assert_array_equal(before, before_off)        # no hand-over yet: nothing
    t_fix = max(f.time_s for f in r.gps_fixes if f.time_s <= at)
    drift2 = cfg.prior_drift_m_s_per_sqrt_h ** 2
    for got, off, profile, rate in (
            (one, one_off, first, 0.05 ** 2 - drift2),
            (two, two_off, second, 0.5 * 0.06 ** 2 / (1200.0 / 3600.0) - drift2)):
        s, s_off = got.state, off.state
        assert (s.east_m, s.north_m, s.velocity_east_m_s) == \
            (s_off.east_m, s_off.north_m, s_off.velocity_east_m_s)
        want = forecast.unestimated_level_covariance(rate, t_fix - profile.time_s,
                                                     s.time_s - t_fix)
        assert want[0, 0] > 100.0                                # tens of metres
        np.testing.assert_allclose(s.covariance - s_off.covariance, want, atol=1e-9)
    restored = SlidingWindowEstimator.from_state_arrays(est.state_arrays())
    np.testing.assert_array_equal(restored.estimate().state.covariance,
                                  two.state.covariance)
    # with a forecast (from the second hand-over on) its variance is in the prior:
    # nothing is added
    covariances = []
    for sigma0 in (0.0, 0.05):
        est, _ = window(r, level_change_prior_m_s_per_sqrt_h=sigma0,
                        forecast_model="persistence")
        feed(est, r, until=at)
        est.hand_over(Handover(first))
        est.hand_over(Handover(second))
        assert est.last_forecast is not None
        covariances.append(est.estimate().state.covariance)
    np.testing.assert_array_equal(*covariances)
    with pytest.raises(ConfigError, match="level_change_prior"):
        SlidingWindowConfig(level_change_prior_m_s_per_sqrt_h=math.nan)
