"""A flight model whose error differs between descent and ascent (`leg_model_error`):
the per-leg TTW scale recovers each leg's scale and the profile of the correct model."""

import dataclasses

import numpy as np
import pytest

from glider_adcp_nav.estimators import skill
from glider_adcp_nav.estimators.inverse import InverseConfig, solve_two_profile_inverse
from glider_adcp_nav.estimators.statespace import StateSpaceConfig, solve_state_space
from glider_adcp_nav.simulation import load_scenario, simulate_dive

SEEDS = (1, 2, 3)
ESTIMATORS = {"inverse2": (solve_two_profile_inverse, InverseConfig),
              "statespace": (solve_state_space, StateSpaceConfig)}


@pytest.fixture(scope="module")
def sims():
    return [simulate_dive(load_scenario("leg_model_error"), seed) for seed in SEEDS]


def realised_scales(sim) -> tuple[float, float]:
    """Per leg, the ratio of the mean true TTW speed to the mean model speed at the TTW
    samples (the scenario's scale times its realised slow drift)."""
    r, truth = sim.record, sim.truth
    t = r.ttw_time_s
    model = np.hypot(r.ttw_velocity_east_m_s, r.ttw_velocity_north_m_s)
    true = np.hypot(np.interp(t, truth.time_s, truth.velocity_ttw_east_m_s),
                    np.interp(t, truth.time_s, truth.velocity_ttw_north_m_s))
    inside = (t > truth.submerge_time_s + 120) & (t < truth.surface_time_s - 120)
    out = []
    for leg in (t <= r.bottom_time_s, t > r.bottom_time_s):
        m = leg & inside
        out.append(float(true[m].sum() / model[m].sum()))
    return tuple(out)


def oracle_record(sim):
    """The record with the flight model corrected to the descent's scale on both legs:
    the single-scale model is then the correct one."""
    sc = load_scenario("leg_model_error")
    r = sim.record
    fix = sc.ascent_ttw_scale / sc.ttw_scale
    ttw = tuple(dataclasses.replace(s, velocity_east_m_s=s.velocity_east_m_s * fix,
                                    velocity_north_m_s=s.velocity_north_m_s * fix)
                if s.time_s > r.bottom_time_s else s for s in r.ttw)
    return dataclasses.replace(r, ttw=ttw)


def test_scenario_flight_model_differs_between_legs(sims):
    for sim in sims:
        descent, ascent = realised_scales(sim)
        assert descent - ascent > 0.15


@pytest.mark.parametrize("name", ESTIMATORS)
def test_per_leg_scale_is_recovered(sims, name):
    """Within 2 % on average over the seeds (at most 3 % on one leg of one seed: the
    estimators' scale runs ~1-2 % low where the speed varies, the one-scale oracle
    alike)."""
    solve, cls = ESTIMATORS[name]
    errors = []
    for sim in sims:
        sol = solve(sim.record, cls(ttw_scale_per_leg=True))
        for leg, true in zip(("descent", "ascent"), realised_scales(sim)):
            errors.append(sol.diagnostics[f"ttw_scale_{leg}"] / true - 1.0)
    assert np.mean(np.abs(errors)) < 0.02 and np.max(np.abs(errors)) < 0.03, errors


@pytest.mark.parametrize("name", ESTIMATORS)
def test_per_leg_profile_is_as_good_as_the_correct_model(sims, name):
    solve, cls = ESTIMATORS[name]
    leg = [skill.profile_rmse(solve(s.record, cls(ttw_scale_per_leg=True)).profiles,
                              s.truth) for s in sims]
    oracle = [skill.profile_rmse(solve(oracle_record(s), cls()).profiles, s.truth)
              for s in sims]
    one = [skill.profile_rmse(solve(s.record, cls()).profiles, s.truth) for s in sims]
    assert np.mean(leg) <= 1.10 * np.mean(oracle)
    assert np.mean(leg) < np.mean(one)      # the one-scale model is the wrong one here


def test_estimated_ttw_noise_follows_the_flight_model_error():
    """VCE of the TTW sigma: a flight model with 5x the speed noise and 6x the direction
    noise gets a clearly larger sigma; both inside the allowed range."""
    base = load_scenario("realtime_subset")
    noisy = base.replace(ttw_speed_noise_fraction=0.15, ttw_heading_noise_deg=12.0)
    config = InverseConfig(estimate_ttw_noise=True)
    quiet_sigma = solve_two_profile_inverse(simulate_dive(base, 4).record,
                                            config).diagnostics["ttw_noise_m_s"]
    noisy_sigma = solve_two_profile_inverse(simulate_dive(noisy, 4).record,
                                            config).diagnostics["ttw_noise_m_s"]
    assert 0.005 < quiet_sigma < noisy_sigma < 0.5
    assert noisy_sigma > 1.5 * quiet_sigma
