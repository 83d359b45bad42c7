"""The 13 real Seaglider dives through every estimator, and the comparison with the
APL-UW inverse products stored in the SG171 files (figures in docs/seaglider.md,
regenerated with `bench/bench_seaglider.py --tables`)."""

import math

import numpy as np
import pytest

from glider_adcp_nav.estimators.consistency import consistency
from glider_adcp_nav.estimators.inverse import solve_inverse, solve_two_profile_inverse
from glider_adcp_nav.estimators.result import SolutionStatus
from glider_adcp_nav.estimators.statespace import StateSpaceConfig, solve_state_space
from glider_adcp_nav.io.apl_uw import (
    apl_uw_inverse_config,
    profile_rms_difference,
    read_like_apl_uw,
)
from glider_adcp_nav.io.seaglider import read_seaglider_dive

METHODS = {"inverse": solve_inverse, "inverse2": solve_two_profile_inverse,
           "statespace": solve_state_space}

#: Measured RMS |ours - APL-UW| (m/s) of the (descent, ascent) profiles on their grid:
#: (our defaults, our mimic of their settings); None = the profiles do not overlap.
#: Measured with bench/bench_seaglider.py --tables (docs/seaglider.md).
MEASURED_RMS_DIFFERENCE = {
    "p1710100.nc": ((0.148, 0.142), (0.092, 0.079)),
    "p1710101.nc": ((0.067, 0.148), (0.139, 0.167)),
    "p1710102.nc": ((0.148, 0.201), (0.091, 0.161)),
    "p1710001.nc": ((0.065, None), (0.042, None)),
    "p1710002.nc": ((0.040, 0.067), (0.090, 0.087)),
    "p1710003.nc": ((0.047, 0.104), (0.059, 0.076)),
    "p1710004.nc": ((0.037, 0.117), (0.076, 0.086)),
    "p1710005.nc": ((0.077, 0.054), (0.099, 0.090)),
}


@pytest.fixture(scope="module")
def dives(seaglider_data_dir):
    files = sorted(seaglider_data_dir.glob("*/p*.nc"))
    assert len(files) == 13
    return [(f, read_seaglider_dive(f)) for f in files]


@pytest.fixture(scope="module")
def solutions(dives):
    return {(f.name, name): solve(dive.record)
            for f, dive in dives for name, solve in METHODS.items()}


@pytest.mark.slow
def test_every_method_processes_every_dive(dives, solutions, record_property):
    for f, dive in dives:
        for name in METHODS:
            sol = solutions[(f.name, name)]
            assert sol.status is SolutionStatus.OK, (f.name, name, sol.status)
            assert sol.n_ensembles >= 10 and sol.n_observations >= 80
            # ADCP residuals: measured 0.013-0.056 m/s on these dives (real-time
            # single ensembles are noisy, EKAMSAT most); 0.08 flags a broken fit
            assert 0.0 < sol.adcp_residual_rms_m_s < 0.08, (f.name, name)
            record_property(f"{f.stem}_{name}_residual_rms_m_s", sol.adcp_residual_rms_m_s)
            track = sol.track
            for field in track.__dataclass_fields__:
                assert np.all(np.isfinite(getattr(track, field))), (f.name, name, field)
            r = dive.record
            has_data = {"combined": len(r.ensembles) > 0,
                        "descent": bool(np.any(r.ensemble_time_s <= r.bottom_time_s)),
                        "ascent": bool(np.any(r.ensemble_time_s > r.bottom_time_s))}
            for profile in sol.profiles:
                observed = profile.observation_count > 0
                # (the 29 m trim dive p1710001 keeps no ascent ensemble)
                assert observed.any() == has_data[profile.label], (f.name, name, profile.label)
                assert np.all(np.isfinite(profile.velocity_east_m_s[observed]))
                assert np.all(np.isfinite(profile.std_east_m_s[observed]))
                speed = np.hypot(profile.velocity_east_m_s, profile.velocity_north_m_s)
                # ocean currents at these sites: < 0.9 m/s measured; 1 m/s is implausible
                assert not np.any(speed[np.isfinite(speed)] >= 1.0), (f.name, name,
                                                                     profile.label)
            # the flight model is 1.5-1.7x too slow on EKAMSAT, within ~30 % elsewhere
            assert 0.6 < sol.ttw_scale < 2.0, (f.name, name, sol.ttw_scale)


def _max_glider_speeds(dive, solution):
    t0, t1 = dive.record.submerged_interval_s
    tr = solution.track
    sub = (tr.time_s >= t0) & (tr.time_s <= t1)
    otg = np.hypot(tr.velocity_otg_east_m_s, tr.velocity_otg_north_m_s)[sub]
    ttw = np.hypot(tr.velocity_ttw_east_m_s, tr.velocity_ttw_north_m_s)[sub]
    return float(otg.max()), float(ttw.max())


def test_glider_speeds_are_plausible(dives, solutions):
    """Over-ground and through-water speeds of a Seaglider stay below 1 m/s in these
    currents (measured <= 0.9 m/s)."""
    bad = [(f.name, name, _max_glider_speeds(dive, solutions[(f.name, name)]))
           for f, dive in dives for name in METHODS
           if max(_max_glider_speeds(dive, solutions[(f.name, name)])) >= 1.0]
    assert not bad, f"implausible glider speeds: {bad}"


def test_methods_agree_on_the_dive_averaged_profile(dives):
    """The one-profile inverse and the one-profile state-space smoother solve the same
    model."""
    one = StateSpaceConfig(descent_ascent_profiles=False)
    for f, dive in dives:
        a = solve_inverse(dive.record).profile("combined")
        b = solve_state_space(dive.record, one).profile("combined")
        za = a.depth_m[a.observation_count > 0]
        zb = b.depth_m[b.observation_count > 0]
        lo, hi = max(za.min(), zb.min()), min(za.max(), zb.max())
        z = np.linspace(lo, hi, 20)
        d = np.hypot(np.interp(z, a.depth_m, a.velocity_east_m_s)
                     - np.interp(z, b.depth_m, b.velocity_east_m_s),
                     np.interp(z, a.depth_m, a.velocity_north_m_s)
                     - np.interp(z, b.depth_m, b.velocity_north_m_s))
        # measured <= 0.17 m/s (different grids, 2 m vs 5 m, and priors); 0.25 m/s,
        # about the current speed itself, means the two no longer solve the same problem
        assert np.sqrt(np.mean(d ** 2)) < 0.25, f.name


#: The paper's check, inverse2 against the state space (profile RMS, m/s), measured with
#: `bench/bench_postdive.py` (docs/seaglider.md, the trust table).
MEASURED_CONSISTENCY = {
    "p1710100.nc": 0.053, "p1710101.nc": 0.038, "p1710102.nc": 0.046,
    "p1710001.nc": 0.024, "p1710002.nc": 0.031, "p1710003.nc": 0.021,
    "p1710004.nc": 0.016, "p1710005.nc": 0.025, "p2650001.nc": 0.015,
    "p2650002.nc": 0.013, "p2650003.nc": 0.016, "p2650004.nc": 0.015,
    "p2650005.nc": 0.017,
}


def test_inverse2_and_state_space_agree_as_measured(dives, solutions):
    # Each dive's figure may not grow past 1.25 x measured + 0.01 m/s; with one profile in
    # the state space (before its descent and ascent profiles) p1710100 read 0.119, and
    # 0.073 compared by the legs' mean instead of leg by leg.
    for f, dive in dives:
        c = consistency(solutions[(f.name, "inverse2")], solutions[(f.name, "statespace")],
                        dive.record.submerged_interval_s)
        bound = 1.25 * MEASURED_CONSISTENCY[f.name] + 0.01
        assert c["consistency_profile_rms_m_s"] < bound, (f.name, c)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(MEASURED_RMS_DIFFERENCE))
def test_difference_from_apl_uw_does_not_grow(seaglider_data_dir, name):
    path = next(seaglider_data_dir.glob(f"*/{name}"))
    dive = read_seaglider_dive(path)
    like = read_like_apl_uw(path)
    ours = solve_two_profile_inverse(dive.record)
    mimic = solve_two_profile_inverse(like.record, apl_uw_inverse_config(like.record))
    for (sol, ref), measured in zip(((ours, dive.reference), (mimic, like.reference)),
                                    MEASURED_RMS_DIFFERENCE[name]):
        for label, figure in zip(("descent", "ascent"), measured):
            rms, n = profile_rms_difference(sol.profile(label), ref, label)
            if figure is None:
                assert n == 0 and math.isnan(rms)
                continue
            assert n >= 5
            # 25 % of the measured figure plus 0.01 m/s (the ADCP noise averaged over
            # a profile) absorbs solver refinements; a real regression is larger
            assert rms <= 1.25 * figure + 0.01, (name, label, rms, figure)


def test_a_real_dive_without_post_dive_fix_is_processed(dives):
    """What the reader reports as missing, the estimators work around (status)."""
    from glider_adcp_nav.dive import DiveRecord

    _f, dive = next((f, d) for f, d in dives if f.name == "p2650003.nc")
    r = dive.record
    _t0, t1 = r.submerged_interval_s
    cut = DiveRecord(ensembles=r.ensembles, depths=r.depths, attitudes=r.attitudes,
                     ttw=r.ttw, gps_fixes=tuple(g for g in r.gps_fixes if g.time_s < t1),
                     metadata=r.metadata)
    assert cut.post_dive_fix is None
    for name, solve in METHODS.items():
        sol = solve(cut)
        assert sol.status is SolutionStatus.NO_POST_DIVE_FIX, name
        assert np.all(np.isfinite(sol.track.east_m)), name
        for profile in sol.profiles:
            speed = np.hypot(profile.velocity_east_m_s, profile.velocity_north_m_s)
            assert not np.any(speed[np.isfinite(speed)] >= 1.0), name


def test_statespace_irls_stop_rule_is_close_to_the_converged_irls(seaglider_data_dir,
                                                                  monkeypatch):
    """p1710102, the real dive slowest to settle: the Huber IRLS stopped by
    IRLS_WEIGHT_TOL is within 0.05 std of the IRLS run to 1e-9 (profile and track;
    0.021 / 0.017 std measured, bench/bench_postdive.py --irls), in fewer solves."""
    from glider_adcp_nav.estimators import statespace

    record = read_seaglider_dive(seaglider_data_dir / "sg171_ekamsat" / "p1710102.nc").record
    stopped = solve_state_space(record)
    monkeypatch.setattr(statespace, "IRLS_WEIGHT_TOL", 1e-9)
    converged = solve_state_space(record,
                                  statespace.StateSpaceConfig(robust_max_iterations=1000))
    assert (stopped.diagnostics["robust_iterations"]
            < converged.diagnostics["robust_iterations"] < 1000)
    p, p0 = stopped.profiles[0], converged.profiles[0]
    dp = np.hypot(p.velocity_east_m_s - p0.velocity_east_m_s,
                  p.velocity_north_m_s - p0.velocity_north_m_s) / p0.std_east_m_s
    t, t0 = stopped.track, converged.track
    dx = np.hypot(t.east_m - t0.east_m, t.north_m - t0.north_m) / t0.east_std_m
    assert np.nanmax(dp) < 0.05 and np.nanmax(dx) < 0.05, (np.nanmax(dp), np.nanmax(dx))
