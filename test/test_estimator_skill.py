"""Skill of the post-dive estimators on simulator truth, against the paper's baselines.

Baselines (`glider_adcp_nav.estimators.baselines`): dead reckoning with the flight
model's TTW alone (its implied profile: no current) and TTW plus the dive-averaged
current applied uniformly (its profile: the DAC at every depth). Metrics
(`glider_adcp_nav.estimators.skill`): vector RMSE of the profiles against the true
descent/ascent currents and of the submerged track. The table is printed (pytest -s).
"""

import numpy as np
import pytest

from glider_adcp_nav.estimators import baselines, skill
from glider_adcp_nav.estimators.inverse import solve_inverse, solve_two_profile_inverse
from glider_adcp_nav.estimators.statespace import solve_state_space
from glider_adcp_nav.simulation import load_scenario, simulate_dive

METHODS = {"inverse": solve_inverse, "inverse2": solve_two_profile_inverse,
           "statespace": solve_state_space}
SCENARIOS = ("paper_like", "realtime_subset", "downlooking_shallow", "strong_shear",
             "model_slow", "turning")
PAPER_SEEDS = (1, 2, 3)


def _uniform_profile_rmse(truth, velocity: complex) -> float:
    """RMSE of a depth-uniform profile against both true legs."""
    err = []
    for leg in ("descent", "ascent"):
        te, tn = skill.true_profile(truth, leg, truth.profile_depth_m)
        err.append((velocity.real - te) ** 2 + (velocity.imag - tn) ** 2)
    return float(np.sqrt(np.mean(np.concatenate(err))))


def _evaluate(scenario_name: str, seed: int) -> dict:
    sim = simulate_dive(load_scenario(scenario_name), seed)
    rec, truth = sim.record, sim.truth
    lat, lon = rec.pre_dive_fix.latitude_deg, rec.pre_dive_fix.longitude_deg
    dac = complex(*baselines.dive_averaged_current(rec))
    row = {
        "model_only": {"position_rmse_m": skill.position_rmse(
            baselines.dead_reckon_model_only(rec), truth, lat, lon),
            "profile_rmse_m_s": _uniform_profile_rmse(truth, 0j)},
        "ttw_plus_dac": {"position_rmse_m": skill.position_rmse(
            baselines.dead_reckon_with_dac(rec, dac.real, dac.imag), truth, lat, lon),
            "profile_rmse_m_s": _uniform_profile_rmse(truth, dac)},
    }
    for name, solver in METHODS.items():
        row[name] = skill.solution_skill(solver(rec), truth)
    return row


@pytest.fixture(scope="module")
def table():
    rows = {(s, 1): _evaluate(s, 1) for s in SCENARIOS}
    rows.update({("paper_like", seed): _evaluate("paper_like", seed)
                 for seed in PAPER_SEEDS if seed != 1})
    print("\nscenario/seed           method        profile RMSE m/s  position RMSE m")
    for (scen, seed), row in rows.items():
        for method, s in row.items():
            print(f"{scen:18s} {seed:3d}   {method:12s}  {s['profile_rmse_m_s']:10.3f}"
                  f"  {s['position_rmse_m']:14.1f}")
    return rows


def _paper_mean(table, method, key):
    return float(np.mean([table[("paper_like", s)][method][key] for s in PAPER_SEEDS]))


@pytest.mark.slow
@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_beats_both_baselines_on_paper_like(table, method):
    # Means over three seeded dives. Margins: positions >= 5 % better than TTW+DAC (the
    # one-profile methods cannot follow the internal tide, so their gain is ~10 %; the
    # two-profile inverse gains ~50 %) and >= 2x better than the model alone (which
    # misses ~500 m of current drift); profiles >= 40 % better than either baseline
    # profile (~0.08 m/s; the methods reach 0.02-0.04).
    pos = _paper_mean(table, method, "position_rmse_m")
    prof = _paper_mean(table, method, "profile_rmse_m_s")
    assert pos < 0.95 * _paper_mean(table, "ttw_plus_dac", "position_rmse_m")
    assert pos < 0.5 * _paper_mean(table, "model_only", "position_rmse_m")
    assert prof < 0.6 * _paper_mean(table, "ttw_plus_dac", "profile_rmse_m_s")
    assert prof < 0.6 * _paper_mean(table, "model_only", "profile_rmse_m_s")


def test_two_profile_inverse_is_the_best_navigator_on_paper_like(table):
    # Resolving descent and ascent separately follows the tide: about half the TTW+DAC
    # position error (0.6 leaves margin).
    assert _paper_mean(table, "inverse2", "position_rmse_m") < \
        0.6 * _paper_mean(table, "ttw_plus_dac", "position_rmse_m")


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_profiles_beat_the_baseline_profiles_in_every_scenario(table, scenario):
    row = table[(scenario, 1)]
    base = min(row["model_only"]["profile_rmse_m_s"], row["ttw_plus_dac"]["profile_rmse_m_s"])
    for method in METHODS:
        # A real profile must at least beat a uniform one (by 25 %: the scenarios all
        # have >= 5 cm/s of vertical structure, the estimates resolve it to 2-4 cm/s).
        assert row[method]["profile_rmse_m_s"] < 0.75 * base, method


def test_two_profile_inverse_resolves_descent_ascent_difference():
    # The tidal scenario: a barotropic tide changes the current by 10-20 cm/s between
    # the passages of a depth on the way down and up.
    sim = simulate_dive(load_scenario("tidal"), 2)
    truth = sim.truth
    two = solve_two_profile_inverse(sim.record)
    one = solve_inverse(sim.record)
    down, up = two.profile("descent"), two.profile("ascent")
    z = down.depth_m
    ok = np.isfinite(down.velocity_east_m_s) & np.isfinite(up.velocity_east_m_s)
    td = [skill.true_profile(truth, leg, z) for leg in ("descent", "ascent")]
    true_diff = (td[0][0] - td[1][0]) + 1j * (td[0][1] - td[1][1])
    est_diff = (down.velocity_east_m_s - up.velocity_east_m_s) \
        + 1j * (down.velocity_north_m_s - up.velocity_north_m_s)
    ok &= np.isfinite(true_diff)
    true_rms = np.sqrt(np.mean(np.abs(true_diff[ok]) ** 2))
    err_rms = np.sqrt(np.mean(np.abs(est_diff[ok] - true_diff[ok]) ** 2))
    assert true_rms > 0.05  # the scenario does what it says
    # The one-profile inverse has no difference by construction: its error in the
    # difference is the whole true difference. The two-profile estimate must explain
    # most of it: an error below half of it.
    print(f"\ntidal: true descent-ascent difference {true_rms:.3f} m/s RMS, "
          f"two-profile error {err_rms:.3f} m/s")
    assert err_rms < 0.5 * true_rms
    assert one.profiles[0].label == "combined"


def test_inverse_and_state_space_profiles_agree():
    sim = simulate_dive(load_scenario("paper_like"), 1)
    inv = solve_inverse(sim.record).profiles[0]
    ss = solve_state_space(sim.record).profiles[0]
    ok_ss = np.isfinite(ss.velocity_east_m_s)
    z = inv.depth_m
    inside = np.isfinite(inv.velocity_east_m_s) & (z >= ss.depth_m[ok_ss].min()) \
        & (z <= ss.depth_m[ok_ss].max())
    a = np.concatenate([inv.velocity_east_m_s[inside], inv.velocity_north_m_s[inside]])
    b = np.concatenate([np.interp(z[inside], ss.depth_m[ok_ss], ss.velocity_east_m_s[ok_ss]),
                        np.interp(z[inside], ss.depth_m[ok_ss], ss.velocity_north_m_s[ok_ss])])
    rms = float(np.sqrt(np.mean((a - b) ** 2)))
    corr = float(np.corrcoef(a, b)[0, 1])
    print(f"\ninverse vs state-space: RMS difference {rms:.4f} m/s, correlation {corr:.3f}")
    # Same data, different discretisation (2 m vs 5 m nodes, second vs first
    # differences): they agree within their own errors (2-4 cm/s) and are highly
    # correlated (the profiles span ~15 cm/s of structure).
    assert rms < 0.04
    assert corr > 0.9
