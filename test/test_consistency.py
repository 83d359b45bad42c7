"""The consistency check (inverse2 vs statespace) and `process --method both`."""

import dataclasses
import json

import netCDF4
import numpy as np
import pytest

from glider_adcp_nav.cli import main
from glider_adcp_nav.estimators.consistency import (
    consistency,
    leg_mean_profile,
    profile_rms_difference,
)
from glider_adcp_nav.estimators.inverse import solve_two_profile_inverse
from glider_adcp_nav.estimators.statespace import solve_state_space
from glider_adcp_nav.io.bag import write_dive_bag
from glider_adcp_nav.simulation import load_scenario, simulate_dive


@pytest.fixture(scope="module")
def sim():
    return simulate_dive(load_scenario("realtime_subset"), 3)


@pytest.fixture(scope="module")
def solutions(sim):
    return solve_two_profile_inverse(sim.record), solve_state_space(sim.record)


def _shifted(solution, shift):
    """The solution with every profile and the ocean velocity at the glider shifted by
    the complex `shift` (m/s)."""
    profiles = tuple(dataclasses.replace(p, velocity_east_m_s=p.velocity_east_m_s + shift.real,
                                         velocity_north_m_s=p.velocity_north_m_s + shift.imag)
                     for p in solution.profiles)
    tr = solution.track
    track = dataclasses.replace(tr, velocity_otg_east_m_s=tr.velocity_otg_east_m_s + shift.real,
                                velocity_otg_north_m_s=tr.velocity_otg_north_m_s + shift.imag)
    return dataclasses.replace(solution, profiles=profiles, track=track)


def test_a_known_shift_is_reported_as_its_size(sim, solutions):
    inverse2, _ = solutions
    shift = 0.03 - 0.04j
    rms, n = profile_rms_difference(inverse2, _shifted(inverse2, shift))
    assert n > 10 and rms == pytest.approx(0.05, abs=1e-9)
    c = consistency(inverse2, _shifted(inverse2, shift), sim.record.submerged_interval_s)
    assert c["consistency_dac_difference_m_s"] == pytest.approx(0.05, abs=1e-9)


def test_legs_are_compared_with_the_same_legs(solutions):
    # The descent of `a` resolves no top bins; `b`'s descent has values there. Leg by
    # leg those bins are not compared (0); a mean of the legs would compare a's ascent
    # alone with the mean of b's two legs there (0.15 m/s off in those bins).
    inverse2, _ = solutions
    descent, ascent = inverse2.profiles
    index = np.arange(descent.depth_m.size)
    top = (index >= 1) & (index <= 5)
    assert np.isfinite(ascent.velocity_east_m_s[top]).all()
    nan_top = lambda v: np.where(top, np.nan, v)  # noqa: E731
    a_descent = dataclasses.replace(descent, velocity_east_m_s=nan_top(descent.velocity_east_m_s),
                                    velocity_north_m_s=nan_top(descent.velocity_north_m_s))
    b_descent = dataclasses.replace(
        descent, velocity_east_m_s=np.where(top, ascent.velocity_east_m_s + 0.3,
                                            descent.velocity_east_m_s),
        velocity_north_m_s=np.where(top, ascent.velocity_north_m_s,
                                    descent.velocity_north_m_s))
    a = dataclasses.replace(inverse2, profiles=(a_descent, ascent))
    b = dataclasses.replace(inverse2, profiles=(b_descent, ascent))
    rms, n = profile_rms_difference(a, b)
    assert rms == 0.0
    assert n == np.isfinite(a_descent.velocity_east_m_s).sum() \
        + np.isfinite(ascent.velocity_east_m_s).sum()
    _, mean_a = leg_mean_profile(a)
    _, mean_b = leg_mean_profile(b)
    assert np.abs(mean_a - mean_b)[top] == pytest.approx(np.full(5, 0.15))


def test_a_one_profile_solution_is_compared_with_the_legs_mean(solutions):
    inverse2, _ = solutions
    ascent = inverse2.profiles[1]
    one_profile = dataclasses.replace(inverse2, profiles=(ascent,))
    shift = 0.03 - 0.04j
    rms, n = profile_rms_difference(one_profile, _shifted(inverse2, shift))
    _, legs_mean = leg_mean_profile(inverse2)
    d = ascent.velocity_east_m_s + 1j * ascent.velocity_north_m_s - (legs_mean + shift)
    d = d[np.isfinite(d)]
    assert n == d.size > 10
    assert rms == pytest.approx(np.sqrt(np.mean(np.abs(d) ** 2)), rel=1e-9)


def test_on_a_simulated_dive_the_two_estimators_agree(sim, solutions):
    c = consistency(*solutions, sim.record.submerged_interval_s)
    assert c["consistency_profile_rms_m_s"] < 0.05
    assert c["consistency_dac_difference_m_s"] < 0.02


def test_process_consistency_and_cv_keys(sim, tmp_path, capsys):
    bag = tmp_path / "dive.mcap-bag"
    write_dive_bag(sim.record, bag)
    out, summary, plot = tmp_path / "o.nc", tmp_path / "s.json", tmp_path / "p.png"
    assert main(["process", str(bag), "--method", "inverse2", "--output", str(out),
                 "--summary-json", str(summary), "--plot", str(plot), "--consistency",
                 "--cv-folds", "4"]) == 0
    printed = capsys.readouterr().out
    assert "profile RMS difference" in printed and "CV ADCP RMS" in printed
    assert plot.exists()
    s = json.loads(summary.read_text())
    assert 0 <= s["consistency_profile_rms_m_s"] < 0.05
    assert np.isfinite(s["consistency_dac_difference_m_s"])
    assert s["adcp_noise_floor_m_s"] > 0 and s["cv_adcp_rms_m_s"] > 0
    assert s["statespace_cv_adcp_rms_m_s"] > 0
    assert s["cv_adcp_rms_m_s"] ** 2 == pytest.approx(
        s["cv_adcp_ensemble_mean_rms_m_s"] ** 2 + s["cv_adcp_within_ensemble_rms_m_s"] ** 2)
    assert 0 < s["cv_within_ensemble_floor_m_s"] < s["adcp_noise_floor_m_s"]


@pytest.mark.parametrize("method", ["inverse2", "statespace"])
def test_process_tune_records_the_choice_in_summary_and_product(sim, tmp_path, capsys,
                                                                 method):
    """--tune: the settings chosen by CV are the product's, and the summary's CV is the
    lowest of the grid's (the grid's CV recomputed for the chosen settings)."""
    from glider_adcp_nav.estimators import cross_validation as cv
    from glider_adcp_nav.io.products import read_solution_netcdf

    bag = tmp_path / "dive.mcap-bag"
    write_dive_bag(sim.record, bag)
    out, summary = tmp_path / "o.nc", tmp_path / "s.json"
    assert main(["process", str(bag), "--method", method, "--output", str(out),
                 "--summary-json", str(summary), "--tune", "--cv-folds", "3"]) == 0
    assert "tuned by 3-fold CV" in capsys.readouterr().out
    s = json.loads(summary.read_text())
    chosen = json.loads(s["tuned_settings"])
    assert set(chosen) == set(cv.TUNE_GRID[method])
    settings = read_solution_netcdf(out).settings
    for name, value in chosen.items():
        assert float(settings[name]) == pytest.approx(value)
    with netCDF4.Dataset(out) as ds:  # the choice itself, beside what was asked for
        assert json.loads(ds.tuned_settings) == chosen
        assert ds.tuned_cv_adcp_rms_m_s == pytest.approx(s["tuned_cv_adcp_rms_m_s"])
        assert json.loads(ds.processing_settings)["tune_folds"] == 3
    tuning = cv.tune(method, sim.record, n_folds=3)
    assert s["tuned_cv_adcp_rms_m_s"] == pytest.approx(min(v for _, v in tuning.candidates),
                                                      rel=1e-3)


def test_process_consistency_needs_inverse2(sim, tmp_path):
    bag = tmp_path / "dive.mcap-bag"
    write_dive_bag(sim.record, bag)
    assert main(["process", str(bag), "--method", "statespace", "--output",
                 str(tmp_path / "o.nc"), "--consistency"]) == 2


def test_consistency_takes_from_a_config_what_the_state_space_has(sim, tmp_path, capsys):
    """--config's top-level keys are inverse2's: the state space of --consistency takes
    those it has too (it used to fail on the others, after the product was written), its
    own `statespace:` section when there is one; a bad key is a usage error naming
    --config before anything is written."""
    bag = tmp_path / "dive.mcap-bag"
    write_dive_bag(sim.record, bag)
    out, summary = tmp_path / "o.nc", tmp_path / "s.json"
    config = tmp_path / "c.yaml"
    config.write_text("ttw_noise_m_s: 0.05\nsurface_drift_noise_m_s: 0.04\n")
    assert main(["process", str(bag), "--method", "inverse2", "--output", str(out),
                 "--summary-json", str(summary), "--consistency", "--config",
                 str(config)]) == 0
    assert json.loads(summary.read_text())["consistency_profile_rms_m_s"] < 0.05
    from glider_adcp_nav.cli.process import load_config

    assert load_config("statespace", config, shared_only=True).surface_drift_noise_m_s == 0.04
    config.write_text("ttw_noise_m_s: 0.05\nstatespace:\n  adcp_cell_noise_m_s: 0.03\n")
    assert load_config("statespace", config, shared_only=True).adcp_cell_noise_m_s == 0.03
    config.write_text("ttw_noise_m_s: 0.05\nttw_nosie_m_s: 0.05\n")
    bad = tmp_path / "bad.nc"
    assert main(["process", str(bag), "--method", "inverse2", "--output", str(bad),
                 "--consistency", "--config", str(config)]) == 2
    err = capsys.readouterr().err
    assert "--config: inverse setting 'ttw_nosie_m_s': unknown setting" in err
    assert "InverseConfig" not in err and not bad.exists()


def test_process_cv_on_a_dive_with_too_few_ensembles(sim, tmp_path, capsys):
    """The inverse cannot fit three ensembles (status too_few_ensembles): the product and
    the summary are still written, the CV keys are null, the reason is printed and the
    exit status says the dive has no profile."""
    few = dataclasses.replace(sim.record, ensembles=sim.record.ensembles[40:43])
    bag = tmp_path / "few.mcap-bag"
    write_dive_bag(few, bag)
    summary = tmp_path / "s.json"
    assert main(["process", str(bag), "--method", "inverse2", "--output",
                 str(tmp_path / "o.nc"), "--summary-json", str(summary), "--cv-folds", "5",
                 "--consistency"]) == 1  # no profile: not a dive done
    printed = capsys.readouterr()
    assert "CV ADCP RMS not computed: " in printed.out and "no profile: " in printed.err
    s = json.loads(summary.read_text())
    assert s["status"] == "too_few_ensembles"
    assert s["cv_adcp_rms_m_s"] is None and s["statespace_cv_adcp_rms_m_s"] is None
