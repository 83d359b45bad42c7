"""State-space joint inversion: truth recovery, sparse == dense, configuration errors,
no-GPS honesty, TTW-scale recovery with a slow flight model, east/north swap invariance."""

import math

import numpy as np
import pytest

from glider_adcp_nav.dive import DiveRecord
from glider_adcp_nav.errors import ConfigError, EstimationError, ValidationError
from glider_adcp_nav.estimators import baselines, skill, statespace
from glider_adcp_nav.estimators.baselines import dead_reckon_model_only
from glider_adcp_nav.estimators.result import SolutionStatus
from glider_adcp_nav.estimators.state_space_model import (
    StateSpaceConfig,
    ascent_profile_column,
    leg_tie_rows,
    next_node_times,
    node_times,
    prior_profile_moments,
    state_size,
)
from glider_adcp_nav.estimators.statespace import (
    filtering_estimate,
    solve_state_space,
    state_space_system,
)
from glider_adcp_nav.geodesy import LocalTangentPlane
from glider_adcp_nav.simulation import load_scenario, simulate_dive
from glider_adcp_nav.types import AdcpEnsemble, CurrentProfile, GpsFix, TtwSample


def small_scenario(**changes):
    """A 120 m real-time-subset-like dive (~45 ensembles, ~290 time nodes) with a current
    constant in time, so the single-profile model is exact up to noise: fast and sharp."""
    base = dict(max_depth_m=120.0, surface_before_s=300.0, surface_after_s=400.0,
                gps_fix_interval_s=100.0, ttw_interval_s=10.0, depth_interval_s=10.0,
                attitude_interval_s=10.0, ensemble_interval_s=30.0, descent_gap_depth_m=10.0,
                oscillation_amplitude_m_s=0.0, slow_variation_amplitude_m_s=0.0)
    base.update(changes)
    return load_scenario("realtime_subset").replace(**base)


def truth_profile(truth, depth_m):
    """Mean of the true descent and ascent currents at `depth_m` (equal here: the current
    does not vary in time)."""
    e = 0.5 * (np.interp(depth_m, truth.profile_depth_m, truth.descent_velocity_east_m_s)
               + np.interp(depth_m, truth.profile_depth_m, truth.ascent_velocity_east_m_s))
    n = 0.5 * (np.interp(depth_m, truth.profile_depth_m, truth.descent_velocity_north_m_s)
               + np.interp(depth_m, truth.profile_depth_m, truth.ascent_velocity_north_m_s))
    return e, n


def effective_ttw_scale(sim) -> float:
    """|least-squares a| of the true TTW on the model TTW over the record: the scale the
    data define (the simulator's model gain drifts slowly about 1 / ttw_scale)."""
    r, tr = sim.record, sim.truth
    model = r.ttw_velocity_east_m_s + 1j * r.ttw_velocity_north_m_s
    i = np.searchsorted(tr.time_s, r.ttw_time_s)
    true = tr.velocity_ttw_east_m_s[i] + 1j * tr.velocity_ttw_north_m_s[i]
    return float(abs(np.vdot(model, true) / np.vdot(model, model)))


def profile_rmse(solution, truth):
    p = solution.profiles[0]
    ok = np.isfinite(p.velocity_east_m_s)
    e, n = truth_profile(truth, p.depth_m)
    return math.sqrt(np.mean(((p.velocity_east_m_s - e) ** 2
                              + (p.velocity_north_m_s - n) ** 2)[ok] / 2))


def position_rmse(track, truth, solution):
    """Submerged-track RMSE in the solution's datum (the reported pre-dive fix), m."""
    return skill.position_rmse(track, truth, solution.datum_latitude_deg,
                               solution.datum_longitude_deg)


@pytest.fixture(scope="module")
def dive():
    return simulate_dive(small_scenario(), seed=11)


@pytest.fixture(scope="module")
def solution(dive):
    return solve_state_space(dive.record)


def test_recovers_truth_and_beats_dead_reckoning(dive, solution):
    sol, truth = solution, dive.truth
    assert sol.method == "statespace" and sol.status is SolutionStatus.OK
    assert [p.label for p in sol.profiles] == ["descent", "ascent"]  # the default
    p = sol.profiles[0]
    assert np.isfinite(p.velocity_east_m_s).sum() >= 20
    rmse = profile_rmse(sol, truth)
    # Posterior std of the bins is ~0.04 m/s at the default noise levels; 0.05 m/s is
    # about 1.3 sigma of the mean bin and 1/3 of the surface current.
    assert rmse < 0.05, rmse
    mean_std = float(np.nanmean(p.std_east_m_s))
    assert 0.3 * rmse < mean_std < 3.0 * rmse + 0.02  # honest, neither tiny nor absurd
    pos = position_rmse(sol.track, truth, sol)
    dr = position_rmse(dead_reckon_model_only(dive.record), truth, sol)
    # Dead reckoning with the 25 % slow model and no current drifts by hundreds of m;
    # the joint solution must be several times better.
    assert pos < 0.3 * dr, (pos, dr)
    # The nominal true scale is 1.25 (model 20 % slow), with a slow 3 % drift of the
    # model's gain on top: compare with the dive's effective scale, within 2.5 sigma of
    # the posterior std of a (0.1 on this short dive: the scale is the hardest unknown).
    std = sol.diagnostics["ttw_scale_std"]
    assert 0.02 < std < 0.2
    assert abs(sol.ttw_scale - effective_ttw_scale(dive)) < 2.5 * std
    # Track std: GPS at both ends (5 m fixes) and a random-walk middle.
    assert 1.0 < float(np.median(sol.track.east_std_m)) < 100.0
    assert np.all(np.diff(sol.track.time_s) > 0)
    assert sol.n_observations > 100 and sol.n_ensembles == len(dive.record.ensembles)
    # Simulated cells: 0.015-0.023 m/s noise plus rare 0.3 m/s outliers.
    assert 0.01 < sol.adcp_residual_rms_m_s < 0.04


def test_positions_within_their_uncertainty(dive, solution):
    z = skill.position_z_scores(solution.track, dive.truth, solution.datum_latitude_deg,
                                solution.datum_longitude_deg)
    # 2.6 sigma two-sided excludes ~1 % of independent samples; the track errors are
    # strongly correlated, so require 90 % of the nodes inside instead of 99 %.
    assert np.mean(np.abs(z) < 2.6) > 0.9


@pytest.mark.parametrize("anomaly_std, part_nodes, legs, layer, per_leg", [
    (0.0, None, True, 0.0, False), (0.05, None, True, 0.0, False),
    (0.05, 25, True, 0.0, False), (0.05, None, False, 0.0, False),
    (0.05, None, True, 0.1, True)])
def test_sparse_solution_equals_dense_solution(anomaly_std, part_nodes, legs, layer, per_leg,
                                               monkeypatch):
    # With and without the current anomaly b (3 or 2 complex unknowns per time node),
    # with the chain cut into parts of 25 nodes (separators in the dense block), with
    # descent and ascent profiles (dense block [u_o, a, (w), (a ascent), u_o ascent]) and
    # with one, and with the surface layer w and a scale per leg.
    # Every position std exact (position_std_max_points=0) to compare with the dense inverse.
    if part_nodes is not None:
        monkeypatch.setattr(statespace, "PART_NODES", part_nodes)
    sim = simulate_dive(small_scenario(max_depth_m=40.0, descent_gap_depth_m=5.0), seed=3)
    config = StateSpaceConfig(current_anomaly_std_m_s=anomaly_std, position_std_max_points=0,
                              descent_ascent_profiles=legs, surface_layer_std_m_s=layer,
                              ttw_scale_per_leg=per_leg)
    ns = state_size(config)
    system = state_space_system(sim.record, config)
    a = system.design.toarray()
    x = np.linalg.lstsq(a, system.data, rcond=None)[0]
    cov = np.linalg.inv(a.conj().T @ a)
    sol = solve_state_space(sim.record, config)
    k = system.n_nodes
    # Same unknowns, rows and weights: only rounding differs (cond(N) ~ 1e8 here, so
    # 1e-6 m and 1e-9 m/s are far above float64 noise and far below any physical scale).
    np.testing.assert_allclose(sol.track.east_m, x[0:ns * k:ns].real, atol=1e-6)
    np.testing.assert_allclose(sol.track.north_m, x[0:ns * k:ns].imag, atol=1e-6)
    np.testing.assert_allclose(sol.track.velocity_otg_east_m_s, x[1:ns * k:ns].real, atol=1e-9)
    var = np.diag(cov).real
    np.testing.assert_allclose(sol.track.east_std_m, np.sqrt(var[0:ns * k:ns]), rtol=1e-7)
    nj = system.depth_nodes.size
    scale = ns * k + nj
    starts = [ns * k, ns * k + ascent_profile_column(config, nj)] if legs else [ns * k]
    assert len(sol.profiles) == len(starts)
    for p, first in zip(sol.profiles, starts):
        ok = np.isfinite(p.velocity_east_m_s)
        u = x[first:first + nj]
        np.testing.assert_allclose(p.velocity_east_m_s[ok], u.real[ok], atol=1e-9)
        np.testing.assert_allclose(p.velocity_north_m_s[ok], u.imag[ok], atol=1e-9)
        np.testing.assert_allclose(p.std_east_m_s[ok],
                                   np.sqrt(var[first:first + nj][ok]), rtol=1e-7)
    if per_leg:
        assert sol.diagnostics["ttw_scale_descent"] == pytest.approx(abs(x[scale]), abs=1e-9)
    else:
        assert sol.ttw_scale == pytest.approx(abs(x[scale]), abs=1e-9)
    assert sol.diagnostics["ttw_scale_std"] == pytest.approx(math.sqrt(var[scale]), rel=1e-7)
    if layer:
        w = scale + 1
        assert complex(sol.diagnostics["surface_layer_east_m_s"],
                       sol.diagnostics["surface_layer_north_m_s"]) == pytest.approx(x[w],
                                                                                     abs=1e-9)
        assert sol.diagnostics["surface_layer_std_m_s"] == pytest.approx(math.sqrt(var[w]),
                                                                         rel=1e-7)


def test_leg_tie_holds_the_legs_together_at_the_bottom_of_the_grid():
    # Descent minus ascent is 0 +- 5 mm/s within 20 m of the deepest glider depth, or of
    # the grid's last node when the grid stops above it (max_depth_m set): never unanchored.
    config = StateSpaceConfig()
    nodes = np.arange(0.0, 105.0, 5.0)
    for dive_depth, anchored in ((100.0, nodes >= 80.0), (400.0, nodes >= 80.0),
                                 (50.0, (nodes >= 30.0) & (nodes <= 55.0))):
        block = leg_tie_rows(config, nodes, dive_depth)
        bottom = np.isclose(np.abs(block.p_val), 1.0 / config.leg_bottom_match_m_s)
        descent_cols = np.sort(block.p_col[bottom & (block.p_val > 0)])
        np.testing.assert_array_equal(descent_cols, np.flatnonzero(anchored))
        assert block.n_rows == anchored.sum() + nodes.size - 1


def test_prior_from_a_two_leg_solution_is_their_mean_with_a_bounded_std():
    # The hand-over from descent and ascent profiles: their inverse-variance mean; where
    # both have a value its std is the fully correlated bound (the legs are tied at the
    # bottom), between the smaller leg's std and the larger's; one leg alone gives its own.
    from glider_adcp_nav.estimators.prior import prior_from_solutions

    sim = simulate_dive(small_scenario(), seed=11)
    sol = solve_state_space(sim.record)
    down, up = sol.profile("descent"), sol.profile("ascent")
    prior = prior_from_solutions(None, sol, "statespace", time_s=sol.track.time_s[-1] + 60)
    assert prior.label == "prior" and prior.time_s == sol.track.time_s[-1] + 60
    both = np.isfinite(down.velocity_east_m_s) & np.isfinite(up.velocity_east_m_s)
    assert both.sum() >= 10
    lo = np.minimum(down.std_east_m_s, up.std_east_m_s)[both]
    hi = np.maximum(down.std_east_m_s, up.std_east_m_s)[both]
    assert np.all(prior.std_east_m_s[both] >= lo - 1e-12)
    assert np.all(prior.std_east_m_s[both] <= hi + 1e-12)
    w = 1 / down.std_east_m_s[both] ** 2
    w_up = 1 / up.std_east_m_s[both] ** 2
    mean = (w * down.velocity_east_m_s[both] + w_up * up.velocity_east_m_s[both]) / (w + w_up)
    np.testing.assert_allclose(prior.velocity_east_m_s[both], mean, atol=1e-12)
    only_up = ~np.isfinite(down.velocity_east_m_s) & np.isfinite(up.velocity_east_m_s)
    np.testing.assert_allclose(prior.velocity_east_m_s[only_up], up.velocity_east_m_s[only_up])


@pytest.mark.parametrize("changes, field", [
    ({"adcp_cell_noise_m_s": 0.0}, "adcp_cell_noise_m_s"),
    ({"ttw_model_error_m_s": -0.1}, "ttw_model_error_m_s"),
    ({"acceleration_psd_m2_s3": math.nan}, "acceleration_psd_m2_s3"),
    ({"depth_bin_m": 0.0}, "depth_bin_m"),
    ({"max_depth_m": 2.0}, "max_depth_m"),
    ({"gps_position_std_m": -1.0}, "gps_position_std_m"),
    ({"time_step_s": math.inf}, "time_step_s"),
    ({"ttw_scale_prior_std": 0.0}, "ttw_scale_prior_std"),
    ({"huber_threshold": 0.0}, "huber_threshold"),
    ({"robust_max_iterations": 0}, "robust_max_iterations"),
    ({"robust": 1}, "robust"),
])
def test_config_errors_name_the_field(changes, field):
    with pytest.raises(ConfigError, match=field):
        StateSpaceConfig(**changes)


def test_config_from_mapping_errors():
    with pytest.raises(ConfigError, match="unknown setting"):
        StateSpaceConfig.from_mapping({"cell_noise": 0.1})
    with pytest.raises(ConfigError, match="must be a number"):
        StateSpaceConfig.from_mapping({"depth_bin_m": "five"})
    assert StateSpaceConfig.from_mapping({"depth_bin_m": 4}).depth_bin_m == 4.0


def test_bad_arguments_raise_the_packages_errors(dive):
    with pytest.raises(ValidationError, match="DiveRecord"):
        solve_state_space("not a record")
    with pytest.raises(ValidationError, match="StateSpaceConfig"):
        solve_state_space(dive.record, {"depth_bin_m": 5.0})
    with pytest.raises(ValidationError, match="CurrentProfile"):
        solve_state_space(dive.record, prior=np.zeros(3))
    empty = DiveRecord(ensembles=(), depths=dive.record.depths)
    with pytest.raises(EstimationError, match="no usable"):
        solve_state_space(empty)


def test_without_gps_says_so_and_keeps_the_shear(dive, solution):
    r = dive.record
    no_gps = DiveRecord(ensembles=r.ensembles, depths=r.depths, ttw=r.ttw)
    sol = solve_state_space(no_gps)
    assert sol.status is SolutionStatus.NO_GPS
    assert math.isnan(sol.datum_latitude_deg)
    # Positions are not anchored: their std is the placeholder prior, not metres.
    assert np.min(sol.track.east_std_m) > 0.5 * StateSpaceConfig().initial_position_std_m
    # The level of the profile is then set by the weak priors only, but the shear
    # (profile minus its mean) is still the ADCP's: compare de-meaned profiles with the
    # de-meaned truth. 0.04 m/s: twice the anchored solution's own profile error here,
    # well below the ~0.1 m/s of shear in the simulated current over 120 m.
    p, q = sol.profiles[0], solution.profiles[0]
    ok = np.isfinite(p.velocity_east_m_s)
    true_e, _ = truth_profile(dive.truth, p.depth_m)
    dp = p.velocity_east_m_s[ok] - p.velocity_east_m_s[ok].mean()
    dt = true_e[ok] - true_e[ok].mean()
    assert math.sqrt(np.mean((dp - dt) ** 2)) < 0.04
    # Honest about the level: each bin's std grows well beyond the anchored one.
    assert np.nanmedian(p.std_east_m_s) > 2 * np.nanmedian(q.std_east_m_s)


def test_too_few_ensembles_gives_nan_profile(dive):
    r = dive.record
    sol = solve_state_space(DiveRecord(ensembles=(), depths=r.depths, ttw=r.ttw,
                                       gps_fixes=r.gps_fixes))
    assert sol.status is SolutionStatus.TOO_FEW_ENSEMBLES
    assert np.all(np.isnan(sol.profiles[0].velocity_east_m_s))
    assert np.all(np.isfinite(sol.track.east_m))


def test_no_post_dive_fix_status(dive):
    r = dive.record
    end = r.submerged_interval_s[1]
    pre_only = DiveRecord(ensembles=r.ensembles, depths=r.depths, ttw=r.ttw,
                          gps_fixes=tuple(f for f in r.gps_fixes if f.time_s < end))
    assert solve_state_space(pre_only).status is SolutionStatus.NO_POST_DIVE_FIX


def test_slow_flight_model_is_absorbed_by_the_scale():
    """A flight model 1.5x too slow: the scale comes out near 1.5 and the profile is as
    good as with a nearly right model (same seed, so the same noise draws). A 500 m
    real-time-subset dive: long enough to pin a to ~3 %."""
    scenario = load_scenario("realtime_subset").replace(
        oscillation_amplitude_m_s=0.0, slow_variation_amplitude_m_s=0.0)
    good = simulate_dive(scenario.replace(ttw_scale=1.05), seed=5)
    slow = simulate_dive(scenario.replace(ttw_scale=1.5), seed=5)
    s_good, s_slow = solve_state_space(good.record), solve_state_space(slow.record)
    for sol, sim in ((s_good, good), (s_slow, slow)):
        std = sol.diagnostics["ttw_scale_std"]
        assert std < 0.05
        assert abs(sol.ttw_scale - effective_ttw_scale(sim)) < 3.0 * std
    # The profile error may not grow by more than 0.01 m/s (a fifth of the bin std).
    assert profile_rmse(s_slow, slow.truth) < profile_rmse(s_good, good.truth) + 0.01
    # Without the scale (a pinned at 1 by a tiny prior width) the slow model corrupts
    # the solution: this is what the scale buys.
    pinned = solve_state_space(slow.record, StateSpaceConfig(ttw_scale_prior_std=1e-4))
    assert profile_rmse(pinned, slow.truth) > 1.5 * profile_rmse(s_slow, slow.truth)


def _swap_east_north(record: DiveRecord, plane: LocalTangentPlane) -> DiveRecord:
    ens = tuple(AdcpEnsemble(e.time_s, e.cell_depth_m, e.cell_range_m, e.velocity_north_m_s,
                             e.velocity_east_m_s, e.velocity_up_m_s, e.quality)
                for e in record.ensembles)
    ttw = tuple(TtwSample(s.time_s, s.velocity_north_m_s, s.velocity_east_m_s,
                          s.velocity_up_m_s) for s in record.ttw)
    fixes = []
    for f in record.gps_fixes:
        east, north = plane.to_enu(f.latitude_deg, f.longitude_deg)
        lat, lon = plane.to_geodetic(north, east)
        fixes.append(GpsFix(f.time_s, float(lat), float(lon), f.horizontal_std_m))
    return DiveRecord(ensembles=ens, depths=record.depths, ttw=ttw, gps_fixes=tuple(fixes))


def test_swapping_east_and_north_swaps_the_solution(dive, solution):
    datum = (solution.datum_latitude_deg, solution.datum_longitude_deg)
    swapped = _swap_east_north(dive.record, LocalTangentPlane(*datum))
    sol = solve_state_space(swapped, datum=datum)
    p, q = sol.profiles[0], solution.profiles[0]
    # The model is reflection invariant (circular noise): only rounding differs; the
    # geodetic round trip of the fixes is linear in this plane (exact to ~1e-9 m).
    np.testing.assert_allclose(p.velocity_east_m_s, q.velocity_north_m_s, atol=1e-8)
    np.testing.assert_allclose(p.velocity_north_m_s, q.velocity_east_m_s, atol=1e-8)
    np.testing.assert_allclose(p.std_east_m_s, q.std_north_m_s, rtol=1e-8)
    np.testing.assert_allclose(sol.track.east_m, solution.track.north_m, atol=1e-5)
    np.testing.assert_allclose(sol.track.north_m, solution.track.east_m, atol=1e-5)
    assert sol.ttw_scale == pytest.approx(solution.ttw_scale, abs=1e-9)
    # A reflection turns a counter-clockwise heading offset into a clockwise one.
    assert sol.ttw_heading_offset_rad == pytest.approx(-solution.ttw_heading_offset_rad,
                                                       abs=1e-9)


def _prior_like(profile, depth, time_s, offset=0.0, std=0.01):
    """A prior profile on `depth`: `profile` (its finite bins, held constant beyond
    them) plus `offset` (m/s, east), with the given per-bin std."""
    ok = np.isfinite(profile.velocity_east_m_s)
    east = np.interp(depth, profile.depth_m[ok], profile.velocity_east_m_s[ok]) + offset
    north = np.interp(depth, profile.depth_m[ok], profile.velocity_north_m_s[ok])
    return type(profile)(time_s=time_s, depth_m=depth, velocity_east_m_s=east,
                         velocity_north_m_s=north, std_east_m_s=np.full(depth.size, std),
                         std_north_m_s=np.full(depth.size, std),
                         observation_count=np.ones(depth.size, int), label="prior")


def test_prior_profile_fills_unobserved_bins_and_inflates_with_age(dive, solution):
    q = solution.profiles[0]
    grid = StateSpaceConfig(max_depth_m=200.0)
    deep = np.arange(0.0, 201.0, 5.0)
    t0 = solution.track.time_s[0]
    prior = _prior_like(q, deep, t0 - 3600.0)
    sol = solve_state_space(dive.record, grid, prior=prior)
    p = sol.profiles[0]
    below = p.depth_m > 170.0  # deeper than any cell: only the prior informs them
    assert np.all(np.isfinite(p.velocity_east_m_s[below]))
    # A prior that agrees with the data above carries its deep values through (0.01 m/s:
    # a third of the bins' std).
    np.testing.assert_allclose(p.velocity_east_m_s[below], prior.velocity_east_m_s[below],
                               atol=0.01)
    # The age inflation is depth-coherent: a prior 0.1 m/s off everywhere is corrected
    # by the data above *and* below them (the shift is common), not kept in the deep bins.
    shifted = solve_state_space(dive.record, grid,
                                prior=_prior_like(q, deep, t0 - 3600.0, 0.1)).profiles[0]
    assert np.all(np.abs(shifted.velocity_east_m_s[below]
                         - prior.velocity_east_m_s[below]) < 0.05)
    # The age inflation: drift^2 per hour of (age + lead), shared by the prior's bins.
    moments = prior_profile_moments(grid, p.depth_m, _prior_like(q, deep, t0 - 7200.0), t0)
    hours = (7200.0 + grid.prior_lead_s) / 3600.0
    assert moments.common_var == pytest.approx(grid.prior_drift_m_s_per_sqrt_h ** 2 * hours)
    np.testing.assert_allclose(moments.std, 0.01)
    assert moments.has.all()
    # Without a prior those bins are unconstrained: NaN, not an invented value.
    assert np.all(np.isnan(solve_state_space(dive.record, grid).profiles[0]
                           .velocity_east_m_s[below]))


def test_robust_option_resists_outlier_cells(dive, solution):
    """Corrupt 3 % of the cells by 0.5 m/s: plain least squares bends the profile, the
    Huber IRLS option keeps it close to the clean solution."""
    rng = np.random.default_rng(4)
    ens = []
    for e in dive.record.ensembles:
        bad = rng.random(e.n_cells) < 0.03
        ens.append(AdcpEnsemble(e.time_s, e.cell_depth_m, e.cell_range_m,
                                np.where(bad, e.velocity_east_m_s + 0.5, e.velocity_east_m_s),
                                e.velocity_north_m_s, e.velocity_up_m_s, e.quality))
    r = dive.record
    dirty = DiveRecord(ensembles=tuple(ens), depths=r.depths, ttw=r.ttw, gps_fixes=r.gps_fixes)
    plain = solve_state_space(dirty, StateSpaceConfig(robust=False))
    robust = solve_state_space(dirty)   # the default (docs/method.md section 13)
    assert StateSpaceConfig().robust
    clean = solution.profiles[0].velocity_east_m_s
    ok = np.isfinite(clean)
    err_plain = np.sqrt(np.mean((plain.profiles[0].velocity_east_m_s - clean)[ok] ** 2))
    err_robust = np.sqrt(np.mean((robust.profiles[0].velocity_east_m_s - clean)[ok] ** 2))
    # Plain LS moves the profile by ~3 % x 0.5 m/s on average; Huber at least halves it.
    assert err_robust < 0.5 * err_plain, (err_robust, err_plain)
    assert robust.diagnostics["robust_iterations"] >= 2
    assert robust.diagnostics["adcp_cells_downweighted"] > 0


def test_agrees_with_the_global_inverse(dive, solution):
    """The paper finds the two methods' profiles highly correlated; on this dive the RMS
    difference is ~0.015 m/s and the correlation ~0.96 (seeds 11-13: 0.009-0.015 m/s,
    0.96-0.98). Margins: 2x the difference, correlation above 0.9."""
    from glider_adcp_nav.estimators.inverse import solve_inverse

    p = solution.profiles[0]
    q = solve_inverse(dive.record).profiles[0]
    qe = np.interp(p.depth_m, q.depth_m, q.velocity_east_m_s)
    qn = np.interp(p.depth_m, q.depth_m, q.velocity_north_m_s)
    ok = np.isfinite(p.velocity_east_m_s) & np.isfinite(qe)
    assert ok.sum() >= 15
    diff = math.sqrt(np.mean(((p.velocity_east_m_s - qe) ** 2
                              + (p.velocity_north_m_s - qn) ** 2)[ok] / 2))
    corr = np.corrcoef(np.r_[p.velocity_east_m_s[ok], p.velocity_north_m_s[ok]],
                       np.r_[qe[ok], qn[ok]])[0, 1]
    assert diff < 0.03 and corr > 0.9, (diff, corr)


@pytest.mark.parametrize("seed", [2000, 2004])
def test_beats_both_dead_reckoning_baselines_on_the_paper_like_dive(seed):
    """Paper-like scenario as it is (750 m, mode-1 internal tide: descent and ascent
    currents differ, which a single profile cannot follow). Over 8 seeds the track RMSE
    was 0.83-0.92 of TTW + dive-averaged current and ~0.27 of the model alone; require
    0.95 and 0.5 (margins of a few sigma of the seed-to-seed spread)."""
    sim = simulate_dive(load_scenario("paper_like"), seed=seed)
    sol = solve_state_space(sim.record)
    dac = baselines.dive_averaged_current(sim.record)
    ours = position_rmse(sol.track, sim.truth, sol)
    with_dac = position_rmse(baselines.dead_reckon_with_dac(sim.record, *dac), sim.truth, sol)
    model_only = position_rmse(baselines.dead_reckon_model_only(sim.record), sim.truth, sol)
    assert ours < 0.95 * with_dac and ours < 0.5 * model_only, (ours, with_dac, model_only)
    # Profile against the mean of the true descent/ascent currents (vector RMSE).
    assert skill.profile_rmse(sol.profiles, sim.truth) < 0.06


def test_filtering_estimate_uses_only_past_data(dive):
    r = dive.record
    cut = r.ensembles[20].time_s
    f = filtering_estimate(r, cut)
    assert f.track.time_s[-1] == cut
    assert f.status is SolutionStatus.NO_POST_DIVE_FIX


def test_heading_offset_has_the_truth_convention_and_agrees_with_the_inverse():
    """ttw_heading_offset_rad is model minus true direction (result.py, DiveTruth): both
    batch methods must recover the simulator's offset with its sign. model_slow has a
    6 deg offset; 2 deg tolerance is ~3x the scatter seen over seeds."""
    from glider_adcp_nav.estimators.inverse import solve_two_profile_inverse

    sim = simulate_dive(load_scenario("model_slow"), seed=3)
    truth = sim.truth.ttw_heading_offset_rad
    assert abs(truth) > math.radians(4.0)
    for sol in (solve_state_space(sim.record), solve_two_profile_inverse(sim.record)):
        assert sol.ttw_heading_offset_rad == pytest.approx(truth, abs=math.radians(2.0)), \
            sol.method


def _coverage_and_rmse(scenario, seeds, config):
    pos_z, prof_z, pos_rmse = [], [], []
    for seed in seeds:
        sim = simulate_dive(scenario, seed=seed)
        sol = solve_state_space(sim.record, config)
        lat, lon = sol.datum_latitude_deg, sol.datum_longitude_deg
        pos_z.append(skill.position_z_scores(sol.track, sim.truth, lat, lon))
        prof_z.append(skill.profile_z_scores(sol.profiles, sim.truth))
        pos_rmse.append(skill.position_rmse(sol.track, sim.truth, lat, lon))
    return (skill.coverage(np.concatenate(prof_z)), skill.coverage(np.concatenate(pos_z)),
            float(np.mean(pos_rmse)))


@pytest.mark.slow
def test_calibrated_with_a_time_varying_current():
    # Issue 4 item 6 with the scenarios' own currents (a 6 cm/s mode-1 internal tide),
    # on shortened dives to stay fast: the default current anomaly b(t) keeps the 95 %
    # intervals honest. Seeds 3000+ are not those the defaults were chosen on (bench:
    # 1000+, full-depth dives). 20 dives give ~1300 profile and ~4000 strongly correlated
    # position z-scores: measured 0.988 / 0.980, inside the 0.90-0.99 band.
    prof, pos, _ = _coverage_and_rmse(load_scenario("realtime_subset").replace(
        max_depth_m=250.0), range(3000, 3020), StateSpaceConfig())
    assert 0.90 < prof < 0.99 and 0.90 < pos < 0.99, (prof, pos)
    # With one profile and without b (sigma_b = 0, the current perfectly known in time)
    # the paper-like dive's positions are over-confident (coverage measured 0.63 over
    # these seeds, 0.98 with b) and less accurate (RMSE 37 m vs 25 m); 0.8 and 0.9 sit
    # between them. (Descent and ascent profiles, the default, hold part of the change
    # themselves: 0.96 without b.)
    paper = load_scenario("paper_like").replace(max_depth_m=300.0)
    one = StateSpaceConfig(descent_ascent_profiles=False)
    _, pos_on, rmse_on = _coverage_and_rmse(paper, range(3000, 3006), one)
    _, pos_off, rmse_off = _coverage_and_rmse(paper, range(3000, 3006),
                                              one.replace(current_anomaly_std_m_s=0.0))
    assert pos_off < 0.8 and pos_on > 0.9, (pos_off, pos_on)
    assert rmse_on < 0.9 * rmse_off, (rmse_on, rmse_off)


def test_tiny_current_anomaly_tends_to_the_model_without_it():
    # sigma_b -> 0 pins b to 0: the 3-unknown-per-node solve must approach the
    # 2-unknown one (which is the previous model, bit for bit: same rows, same order).
    sim = simulate_dive(small_scenario(), seed=5)
    off = solve_state_space(sim.record, StateSpaceConfig(current_anomaly_std_m_s=0.0))
    tiny = solve_state_space(sim.record, StateSpaceConfig(current_anomaly_std_m_s=1e-7))
    assert state_size(StateSpaceConfig(current_anomaly_std_m_s=0.0)) == 2
    # b ~ 1e-7 m/s over ~2000 s moves positions by < 1e-3 m; the stds likewise.
    np.testing.assert_allclose(tiny.track.east_m, off.track.east_m, atol=1e-3)
    np.testing.assert_allclose(tiny.track.east_std_m, off.track.east_std_m, atol=1e-3)
    p, q = tiny.profiles[0], off.profiles[0]
    ok = np.isfinite(q.velocity_east_m_s)
    np.testing.assert_allclose(p.velocity_east_m_s[ok], q.velocity_east_m_s[ok], atol=1e-6)
    np.testing.assert_allclose(p.std_east_m_s[ok], q.std_east_m_s[ok], atol=1e-6)


def test_batch_node_times_equal_the_causal_rule():
    """The batch's vectorised node grid is bit-identical to what the sliding window
    appends epoch by epoch (`next_node_times`): same filling nodes, same floats."""
    rng = np.random.default_rng(0)
    for _ in range(100):
        mean_gap = rng.choice([3.0, 15.0, 60.0, 300.0])
        epochs = np.unique(1.7e9 + np.cumsum(rng.exponential(mean_gap,
                                                             rng.integers(1, 80))))
        causal: list[float] = []
        for t in epochs.tolist():
            causal += next_node_times(causal[-1] if causal else None, t, 20.0)
        batch = node_times(epochs, 20.0)
        assert np.array_equal(batch, np.array(causal))
        assert np.all(np.diff(batch) <= 20.0 + 1e-9) and np.isin(epochs, batch).all()


def test_interpolated_position_std_is_close_to_the_exact_one():
    # The default computes the std exactly at <= 64 nodes (refined around the fixes)
    # and interpolates in time between them: on a full paper-like dive (~3400 nodes) it
    # stays within 3 % of the exact std at every node (measured 0.5 %).
    sim = simulate_dive(load_scenario("paper_like"), seed=2)
    exact = solve_state_space(sim.record, StateSpaceConfig(position_std_max_points=0))
    fast = solve_state_space(sim.record)
    assert fast.track.east_m.size > 1000
    np.testing.assert_allclose(fast.track.east_m, exact.track.east_m, atol=1e-9)
    np.testing.assert_allclose(fast.track.east_std_m, exact.track.east_std_m, rtol=0.03)


def test_chi2_per_dof_counts_real_components_like_the_inverse():
    # chi2 over the whitened rows' real components / (2 rows - 2 unknowns): a pure-noise
    # fit gives ~1, and the same definition as the inverse's variance_factor.
    sim = simulate_dive(small_scenario(max_depth_m=40.0, descent_gap_depth_m=5.0), seed=3)
    system = state_space_system(sim.record)
    sol = solve_state_space(sim.record)
    x = np.linalg.lstsq(system.design.toarray(), system.data, rcond=None)[0]
    r = system.design @ x - system.data
    dof = 2 * (system.design.shape[0] - system.design.shape[1])
    assert sol.diagnostics["chi2_per_dof"] == pytest.approx(np.sum(np.abs(r) ** 2) / dof,
                                                            rel=1e-6)


def test_parts_of_the_chain_are_solved_apart(monkeypatch):
    # The separators really cut the chain (a bug that left it whole would still pass
    # the equality test above).
    from glider_adcp_nav.estimators import least_squares
    seen = []
    original = least_squares._ChainFactor

    def spy(normal):
        seen.append(original(normal))
        return seen[-1]

    monkeypatch.setattr(statespace, "PART_NODES", 25)
    monkeypatch.setattr(least_squares, "_ChainFactor", spy)
    sim = simulate_dive(small_scenario(max_depth_m=40.0, descent_gap_depth_m=5.0), seed=3)
    sol = solve_state_space(sim.record)
    k = int(sol.diagnostics["n_time_nodes"])
    assert seen and len(seen[-1].parts) == round(k / 25)


def test_a_prior_profile_counts_once_with_descent_and_ascent_profiles():
    # A prior profile enters on the descent only; the ascent sees it through the tie.
    # Far below this 120 m dive (no cell: the prior and the first differences alone) the
    # descent's std is about the one-profile model's (measured 0.026 / 0.029 m/s) and the
    # ascent's, loosely tied there, larger (0.083). With the prior on both legs the two
    # legs read the same std (0.026), as two pieces of evidence.
    sim = simulate_dive(small_scenario(), seed=11)
    depth = np.arange(0.0, 305.0, 5.0)
    prior = CurrentProfile(time_s=sim.record.depths[0].time_s - 600.0, depth_m=depth,
                           velocity_east_m_s=np.full(depth.size, 0.1),
                           velocity_north_m_s=np.zeros(depth.size),
                           std_east_m_s=np.full(depth.size, 0.05),
                           std_north_m_s=np.full(depth.size, 0.05),
                           observation_count=np.ones(depth.size, int), label="prior")
    config = StateSpaceConfig(max_depth_m=300.0, prior_drift_m_s_per_sqrt_h=0.0)
    sol = solve_state_space(sim.record, config, prior=prior)
    one = solve_state_space(sim.record, config.replace(descent_ascent_profiles=False),
                            prior=prior).profile("combined")
    down, up = sol.profile("descent"), sol.profile("ascent")
    assert down.depth_m[-1] == one.depth_m[-1] == 300.0
    assert 0.85 < down.std_east_m_s[-1] / one.std_east_m_s[-1] < 1.05
    assert up.std_east_m_s[-1] > 1.5 * down.std_east_m_s[-1]
