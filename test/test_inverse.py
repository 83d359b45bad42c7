"""The global inverse: recovery of simulated truth, invariances, data-quality outcomes,
robustness, the TTW scale, configuration errors."""

import dataclasses
import math

import numpy as np
import pytest

from glider_adcp_nav.dive import DiveRecord
from glider_adcp_nav.errors import ConfigError, EstimationError
from glider_adcp_nav.estimators import skill
from glider_adcp_nav.estimators.inverse import (
    InverseConfig,
    solve_inverse,
    solve_two_profile_inverse,
)
from glider_adcp_nav.estimators.result import SolutionStatus
from glider_adcp_nav.geodesy import LocalTangentPlane
from glider_adcp_nav.simulation import load_scenario, simulate_dive
from glider_adcp_nav.types import AdcpEnsemble, TtwSample

SOLVERS = (solve_inverse, solve_two_profile_inverse)


@pytest.fixture(scope="module")
def dive():
    return simulate_dive(load_scenario("realtime_subset"), 11)


@pytest.fixture(scope="module")
def quiet_dive():
    """A paper-like dive with nearly noise-free sensors (the flight model keeps its
    slow drift and pitch-dependent error: those are model errors, not noise)."""
    scenario = load_scenario("paper_like").replace(
        cell_noise_m_s=0.001, ensemble_noise_m_s=0.0, outlier_probability=0.0,
        ttw_speed_noise_fraction=0.0, ttw_heading_noise_deg=0.0, gps_noise_m=0.5)
    return simulate_dive(scenario, 4)


# --- record transformations for the invariance tests ----------------------------------

def _transform(record: DiveRecord, f) -> DiveRecord:
    """Apply the real-linear map `f` (complex east + i north -> same) to every
    horizontal velocity and to the fix positions (about the pre-dive fix)."""
    ens = []
    for e in record.ensembles:
        z = f(e.velocity_east_m_s + 1j * e.velocity_north_m_s)
        ens.append(dataclasses.replace(e, velocity_east_m_s=z.real, velocity_north_m_s=z.imag))
    ttw = []
    for s in record.ttw:
        z = f(np.array(s.velocity_east_m_s + 1j * s.velocity_north_m_s))
        ttw.append(TtwSample(s.time_s, float(z.real), float(z.imag), s.velocity_up_m_s))
    pre = record.pre_dive_fix
    plane = LocalTangentPlane(pre.latitude_deg, pre.longitude_deg)
    fixes = []
    for fix in record.gps_fixes:
        e, n = plane.to_enu(fix.latitude_deg, fix.longitude_deg)
        z = f(np.array(complex(float(e), float(n))))
        lat, lon = plane.to_geodetic(z.real, z.imag)
        fixes.append(dataclasses.replace(fix, latitude_deg=float(lat), longitude_deg=float(lon)))
    return dataclasses.replace(record, ensembles=tuple(ens), ttw=tuple(ttw),
                               gps_fixes=tuple(fixes))


def _complex_profiles(sol):
    return [p.velocity_east_m_s + 1j * p.velocity_north_m_s for p in sol.profiles]


def _complex_track(sol):
    return sol.track.east_m + 1j * sol.track.north_m


# Round-off: the transformed problem is solved with a different (permuted) arithmetic
# order; the systems are well conditioned enough that the solutions agree to ~1e-9 m/s
# and ~1e-6 m over a ~2 km track. The bounds leave two orders of magnitude. The
# invariances are those of the least-squares problem, so plain least squares is used:
# the IRLS loop (whose weights depend on |r| only, also invariant) stops at a weight
# tolerance that round-off may cross one iteration earlier or later.
VEL_TOL = 1e-7
POS_TOL = 1e-4
PLAIN = InverseConfig(robust=False)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("angle_deg", [37.0, 90.0])
def test_rotating_all_velocities_rotates_the_solution(dive, solver, angle_deg):
    rot = np.exp(1j * math.radians(angle_deg))
    base = solver(dive.record, PLAIN)
    turned = solver(_transform(dive.record, lambda z: rot * z), PLAIN)
    for p0, p1 in zip(_complex_profiles(base), _complex_profiles(turned)):
        ok = np.isfinite(p0)
        np.testing.assert_allclose(p1[ok], rot * p0[ok], atol=VEL_TOL)
    np.testing.assert_allclose(_complex_track(turned), rot * _complex_track(base), atol=POS_TOL)
    assert turned.ttw_scale == pytest.approx(base.ttw_scale, abs=1e-9)
    assert turned.ttw_heading_offset_rad == pytest.approx(base.ttw_heading_offset_rad, abs=1e-9)
    if angle_deg == 90.0:  # a quarter turn swaps the roles of the east and north std
        for a, b in zip(base.profiles, turned.profiles):
            np.testing.assert_allclose(b.std_east_m_s, a.std_north_m_s, rtol=1e-6)
        np.testing.assert_allclose(turned.track.east_std_m, base.track.north_std_m,
                                   rtol=1e-6)


@pytest.mark.parametrize("solver", SOLVERS)
def test_swapping_east_and_north_swaps_the_solution(dive, solver):
    def swap(z):
        return 1j * np.conj(z)  # (e, n) -> (n, e)

    base = solver(dive.record, PLAIN)
    swapped = solver(_transform(dive.record, swap), PLAIN)
    for a, b in zip(base.profiles, swapped.profiles):
        np.testing.assert_allclose(b.velocity_east_m_s, a.velocity_north_m_s, atol=VEL_TOL)
        np.testing.assert_allclose(b.velocity_north_m_s, a.velocity_east_m_s, atol=VEL_TOL)
        np.testing.assert_allclose(b.std_east_m_s, a.std_north_m_s, rtol=1e-6)
    np.testing.assert_allclose(swapped.track.east_m, base.track.north_m, atol=POS_TOL)
    np.testing.assert_allclose(swapped.track.north_std_m, base.track.east_std_m, rtol=1e-6)
    # A reflection keeps the speed factor and mirrors the heading offset.
    assert swapped.ttw_scale == pytest.approx(base.ttw_scale, abs=1e-9)
    assert swapped.ttw_heading_offset_rad == pytest.approx(-base.ttw_heading_offset_rad,
                                                           abs=1e-9)


# --- recovery of known truth --------------------------------------------------------------

def _quiet_config():
    # Noise levels of the quiet dive: 1 mm/s cells (5 mm/s with the cell-depth and
    # tilt effects measured against the truth); the flight model keeps its ~3 % speed
    # error (~1 cm/s) and drift, so the TTW rows stay at 3 cm/s; 0.5 m GPS.
    return InverseConfig(adcp_noise_m_s=0.005, ttw_noise_m_s=0.03, gps_error_m=0.5)


def test_two_profile_inverse_recovers_quiet_truth(quiet_dive):
    sol = solve_two_profile_inverse(quiet_dive.record, _quiet_config())
    s = skill.solution_skill(sol, quiet_dive.truth)
    # Discretisation (2 m nodes against >= 20 m structure) and the current's change
    # while the ADCP looks at water the glider passed minutes earlier limit the profile
    # to a few mm/s; 1.5 cm/s is 2-3x what such a dive gives. Positions: 5 mm/s of
    # velocity error over the ~2 h legs is ~40 m; the bound is 60 m (the DAC baseline
    # is ~150 m on these dives).
    assert s["profile_rmse_m_s"] < 0.015
    assert s["position_rmse_m"] < 60.0
    assert sol.ttw_scale == pytest.approx(quiet_dive.truth.ttw_scale, abs=0.02)
    assert sol.status is SolutionStatus.OK


def test_one_profile_inverse_recovers_quiet_truth_profile(quiet_dive):
    sol = solve_inverse(quiet_dive.record, _quiet_config())
    # The one-profile model cannot follow the internal tide between descent and ascent
    # (~5 cm/s differences), but its profile lies between the two legs: against their
    # mean it is within 1.5 cm/s.
    assert skill.profile_rmse(sol.profiles, quiet_dive.truth) < 0.015


def test_solution_structure(dive):
    sol = solve_two_profile_inverse(dive.record)
    assert sol.method == "inverse2"
    assert [p.label for p in sol.profiles] == ["descent", "ascent"]
    tr = sol.track
    assert np.all(np.diff(tr.time_s) > 0)
    # The time nodes are a superset of the ensemble times.
    assert np.isin(dive.record.ensemble_time_s, tr.time_s).all()
    assert np.all(np.isfinite(tr.east_m)) and np.all(tr.east_std_m > 0)
    # TTW = OTG - current at the glider depth; at the surface the TTW is ~0.
    assert sol.n_observations == int(np.isfinite(dive.record.cell_velocity_east_m_s).sum())
    assert sol.settings["depth_bin_m"] == InverseConfig().depth_bin_m
    assert sol.diagnostics["variance_factor"] > 0
    one = solve_inverse(dive.record)
    assert one.method == "inverse" and [p.label for p in one.profiles] == ["combined"]


def test_positions_end_at_the_post_dive_fix(dive):
    sol = solve_two_profile_inverse(dive.record)
    post = dive.record.post_dive_fix
    plane = LocalTangentPlane(sol.datum_latitude_deg, sol.datum_longitude_deg)
    e, n = plane.to_enu(post.latitude_deg, post.longitude_deg)
    j = int(np.argmin(np.abs(sol.track.time_s - post.time_s)))
    assert sol.track.time_s[j] == post.time_s  # fix times are time nodes
    # The fix holds the track there to its 5 m error (with the datum's: ~7 m); 3 sigma.
    assert abs(sol.track.east_m[j] - e) < 21 and abs(sol.track.north_m[j] - n) < 21
    assert sol.track.east_std_m[j] < 7.0
    assert sol.track.east_std_m.max() > 2 * sol.track.east_std_m[j]


# --- the flight-model scale --------------------------------------------------------------

@pytest.fixture(scope="module")
def slow_model_dive():
    return simulate_dive(load_scenario("realtime_subset").replace(ttw_scale=1.5), 5)


def test_scale_factor_recovered_when_model_is_1p5x_slow(slow_model_dive):
    truth = slow_model_dive.truth
    fitted = solve_two_profile_inverse(slow_model_dive.record)
    # Its std is ~0.01 (diagnostics); 0.05 is a > 4 sigma bound.
    assert fitted.ttw_scale == pytest.approx(1.5, abs=0.05)
    assert fitted.diagnostics["ttw_scale_std"] < 0.03
    trusted = solve_two_profile_inverse(slow_model_dive.record,
                                        InverseConfig(fit_ttw_scale=False))
    # Trusting a model 1.5x slow, the TTW rows claim the glider moves 0.1 m/s slower
    # through the water than the ADCP shows: the profile is bent by several cm/s.
    # Fitting the scale removes that: the error is at least halved.
    err_fit = skill.profile_rmse(fitted.profiles, truth)
    err_trusted = skill.profile_rmse(trusted.profiles, truth)
    assert err_fit < 0.5 * err_trusted
    # And no worse than for the same dive with a correct model (+25 % for the noise of
    # estimating the scale).
    calibrated = simulate_dive(load_scenario("realtime_subset").replace(ttw_scale=1.0), 5)
    err_ok = skill.profile_rmse(solve_two_profile_inverse(calibrated.record).profiles,
                                calibrated.truth)
    assert err_fit < 1.25 * err_ok + 0.005


def test_heading_offset_recovered():
    sim = simulate_dive(load_scenario("model_slow"), 3)
    sol = solve_two_profile_inverse(sim.record)
    # model_slow: model direction 6 deg off; the fit resolves it to ~0.5 deg.
    assert sol.ttw_heading_offset_rad == pytest.approx(sim.truth.ttw_heading_offset_rad,
                                                       abs=math.radians(1.5))
    assert sol.ttw_scale == pytest.approx(sim.truth.ttw_scale, abs=0.05)


# --- robust loss --------------------------------------------------------------------------

def test_huber_loss_resists_outlier_cells(dive):
    rng = np.random.default_rng(21)
    ens = []
    for e in dive.record.ensembles:
        u = np.array(e.velocity_east_m_s)
        hit = rng.random(u.size) < 0.05
        u[hit] += 0.5  # 5 % of the cells biased by +0.5 m/s east (e.g. fish, side lobes)
        ens.append(dataclasses.replace(e, velocity_east_m_s=u))
    corrupt = dataclasses.replace(dive.record, ensembles=tuple(ens))
    clean = solve_two_profile_inverse(dive.record)  # robust by default

    def deviation(sol):
        d = [np.nanmean((a.velocity_east_m_s - b.velocity_east_m_s) ** 2)
             for a, b in zip(sol.profiles, clean.profiles)]
        return math.sqrt(np.mean(d))

    plain = solve_two_profile_inverse(corrupt, InverseConfig(robust=False))
    robust = solve_two_profile_inverse(corrupt, InverseConfig(robust=True))
    # Least squares moves the profile by ~5 % x 0.5 m/s = 2.5 cm/s; Huber bounds each
    # outlier's pull, leaving well under half of that.
    assert deviation(plain) > 0.01
    assert deviation(robust) < 0.4 * deviation(plain)
    assert robust.diagnostics["downweighted_cells"] > 0.03 * robust.n_observations
    assert robust.diagnostics["robust_iterations"] > 1


# --- data-quality outcomes -----------------------------------------------------------------

def _without_fixes(record, keep):
    return dataclasses.replace(record, gps_fixes=tuple(f for f in record.gps_fixes if keep(f)))


@pytest.mark.parametrize("solver", SOLVERS)
def test_missing_post_dive_fix_still_solves(dive, solver):
    rec = dive.record
    _, end = rec.submerged_interval_s
    partial = _without_fixes(rec, lambda f: f.time_s < end)
    full = solver(rec)
    sol = solver(partial)
    assert sol.status is SolutionStatus.NO_POST_DIVE_FIX
    assert sol.datum_latitude_deg == full.datum_latitude_deg
    assert np.all(np.isfinite(sol.track.east_m))
    # Without the fix the end position is known only from the weak level prior: far
    # less certain than with it.
    assert sol.track.east_std_m[-1] > 5 * full.track.east_std_m[-1]
    # The partial solution is honest about what it lost: the full-data profile lies
    # within its 95 % band at >= 90 % of the bins.
    for a, b in zip(sol.profiles, full.profiles):
        ok = np.isfinite(a.velocity_east_m_s) & np.isfinite(b.velocity_east_m_s)
        inside = np.abs(a.velocity_east_m_s - b.velocity_east_m_s)[ok] < 1.96 * a.std_east_m_s[ok]
        assert inside.mean() >= 0.9
    assert sol.ttw_scale == pytest.approx(full.ttw_scale, abs=0.02)


def test_no_gps_at_all(dive):
    sol = solve_two_profile_inverse(_without_fixes(dive.record, lambda f: False))
    assert sol.status is SolutionStatus.NO_GPS
    assert math.isnan(sol.datum_latitude_deg)
    assert sol.track.east_m[0] == pytest.approx(0.0, abs=1e-9)


def test_too_few_ensembles(dive):
    rec = dataclasses.replace(dive.record, ensembles=dive.record.ensembles[:5])
    sol = solve_inverse(rec)
    assert sol.status is SolutionStatus.TOO_FEW_ENSEMBLES
    assert np.all(np.isnan(sol.profiles[0].velocity_east_m_s))
    assert np.all(np.isfinite(sol.track.east_m))  # the dead-reckoned track with the DAC


def test_record_without_ttw_raises(dive):
    with pytest.raises(EstimationError, match="TTW"):
        solve_inverse(dataclasses.replace(dive.record, ttw=()))


def test_all_cells_missing_is_too_few(dive):
    ens = tuple(dataclasses.replace(e, velocity_east_m_s=np.full(e.n_cells, np.nan))
                for e in dive.record.ensembles)
    sol = solve_two_profile_inverse(dataclasses.replace(dive.record, ensembles=ens))
    assert sol.status is SolutionStatus.TOO_FEW_ENSEMBLES
    assert isinstance(dive.record.ensembles[0], AdcpEnsemble)


# --- uncertainty bookkeeping -------------------------------------------------------------------

def test_subsampled_position_std_matches_exact(dive):
    exact = solve_two_profile_inverse(dive.record, InverseConfig(position_std_max_points=0))
    sub = solve_two_profile_inverse(dive.record, InverseConfig(position_std_max_points=40))
    # The variance is a smooth function of time (an integral of velocity errors):
    # linear interpolation of the std between 40 exact nodes (refined around the fixes;
    # about every third node of this short dive) is within 5 % everywhere.
    np.testing.assert_allclose(sub.track.east_std_m, exact.track.east_std_m, rtol=0.05)
    np.testing.assert_allclose(sub.track.east_m, exact.track.east_m)


def test_optimistic_noise_levels_are_scaled_up(dive):
    sol = solve_two_profile_inverse(dive.record, InverseConfig(adcp_noise_m_s=0.004,
                                                               ttw_noise_m_s=0.004))
    f = sol.diagnostics["variance_factor"]
    assert f > 2.0  # 4 mm/s is far below the simulated 2 cm/s cells
    assert sol.diagnostics["variance_scale_applied"] == pytest.approx(f)
    raw = solve_two_profile_inverse(dive.record, InverseConfig(
        adcp_noise_m_s=0.004, ttw_noise_m_s=0.004, scale_by_variance_factor=False))
    np.testing.assert_allclose(sol.profiles[0].std_east_m_s,
                               raw.profiles[0].std_east_m_s * math.sqrt(f), rtol=1e-9)


# --- configuration errors ----------------------------------------------------------------------

POSITIVE = ["adcp_noise_m_s", "ttw_noise_m_s", "surface_drift_noise_m_s",
            "ocean_smoothness_m_s", "glider_smoothness_m_s", "depth_bin_m",
            "ttw_scale_prior_std", "bottom_match_m_s", "huber_threshold",
            "deep_current_prior_m_s", "bottom_match_range_m", "ttw_scale_node_spacing_s",
            "ttw_scale_drift_std"]


@pytest.mark.parametrize("name", POSITIVE)
@pytest.mark.parametrize("value", [0.0, -1.0, math.nan, math.inf, "1", True])
def test_positive_settings_reject_bad_values(name, value):
    with pytest.raises(ConfigError, match=name):
        InverseConfig(**{name: value})


@pytest.mark.parametrize("name", ["gps_error_m", "profile_difference_m_s"])
@pytest.mark.parametrize("value", [-1.0, math.nan, "x"])
def test_non_negative_settings_reject_bad_values(name, value):
    with pytest.raises(ConfigError, match=name):
        InverseConfig(**{name: value})
    InverseConfig(**{name: 0.0})  # zero means "from the fix" / "no prior"


@pytest.mark.parametrize("name", ["fit_ttw_scale", "robust", "scale_by_variance_factor"])
def test_flags_must_be_bools(name):
    with pytest.raises(ConfigError, match=name):
        InverseConfig(**{name: 1})


@pytest.mark.parametrize("name,value", [("robust_max_iterations", 0),
                                        ("robust_max_iterations", 2.5),
                                        ("min_ensembles", 1), ("min_ensembles", True),
                                        ("position_std_max_points", -1),
                                        ("position_std_max_points", 1)])
def test_integer_settings(name, value):
    with pytest.raises(ConfigError, match=name):
        InverseConfig(**{name: value})


def test_from_mapping_and_wrong_config_type(dive):
    with pytest.raises(ConfigError, match="unknown setting"):
        InverseConfig.from_mapping({"adcp_noise": 0.02})
    with pytest.raises(ConfigError, match="must be a number"):
        InverseConfig.from_mapping({"adcp_noise_m_s": "fast"})
    assert InverseConfig.from_mapping({"depth_bin_m": 5}).depth_bin_m == 5.0
    with pytest.raises(ConfigError, match="InverseConfig"):
        solve_inverse(dive.record, {"depth_bin_m": 5.0})
    for name, _default, _units, doc in InverseConfig.describe():
        assert doc, f"{name} has no description"
