"""k-fold CV over ADCP ensembles and the ADCP noise floor, on simulated dives."""

import dataclasses

import numpy as np
import pytest

from glider_adcp_nav.estimators import cross_validation as cv
from glider_adcp_nav.estimators.inverse import InverseConfig, solve_two_profile_inverse
from glider_adcp_nav.estimators.statespace import StateSpaceConfig, solve_state_space
from glider_adcp_nav.simulation import load_scenario, simulate_dive


@pytest.fixture(scope="module")
def sim():
    return simulate_dive(load_scenario("realtime_subset"), 5)


def _white_noise_dive(seed=2):
    scenario = load_scenario("paper_like").replace(outlier_probability=0.0,
                                                   cell_noise_range_growth=0.0)
    return scenario, simulate_dive(scenario, seed).record


def test_noise_floors_recover_the_simulated_white_cell_noise():
    """Without outliers and range growth every cell has the same independent noise: both
    floors find it (the ensemble-common noise and the glider's velocity change cancel)."""
    scenario, record = _white_noise_dive()
    assert cv.adcp_noise_floor(record) == pytest.approx(scenario.cell_noise_m_s, rel=0.1)
    assert cv.second_difference_noise(record) == pytest.approx(scenario.cell_noise_m_s,
                                                               rel=0.1)


def test_repeat_floor_sees_noise_correlated_along_the_beam():
    """Noise correlated between neighbouring cells (a moving average over two cells, rho
    0.5) cancels in second differences but not between ensembles: the repeat floor finds
    the total sigma, the second-difference one is low (the reason it is not the floor)."""
    scenario, record = _white_noise_dive()
    rng = np.random.default_rng(7)
    extra = 0.02

    def correlated(n):
        w = rng.standard_normal(n + 1) + 1j * rng.standard_normal(n + 1)
        return extra * (w[1:] + w[:-1]) / np.sqrt(2.0)

    ensembles = []
    for e in record.ensembles:
        noise = correlated(e.velocity_east_m_s.size)
        ensembles.append(dataclasses.replace(e, velocity_east_m_s=e.velocity_east_m_s
                                             + noise.real,
                                             velocity_north_m_s=e.velocity_north_m_s
                                             + noise.imag))
    noisy = dataclasses.replace(record, ensembles=tuple(ensembles))
    total = np.hypot(scenario.cell_noise_m_s, extra)
    assert cv.adcp_noise_floor(noisy) == pytest.approx(total, rel=0.1)
    assert cv.second_difference_noise(noisy) < 0.85 * total


def test_within_ensemble_floor_counts_the_removed_mean():
    _, record = _white_noise_dive()
    n = np.isfinite(record.cell_velocity_east_m_s).sum(axis=1)
    n = n[n >= 1]
    assert cv.within_ensemble_floor(record, 0.01) == pytest.approx(
        0.01 * np.sqrt((n - 1).sum() / n.sum()))


def test_cv_parts_add_up(sim):
    """Total^2 = ensemble-mean^2 + within^2 (the deviations sum to zero per ensemble)."""
    result = cv.cross_validate("inverse2", sim.record, n_folds=4)
    assert result.rms_m_s ** 2 == pytest.approx(result.ensemble_mean_rms_m_s ** 2
                                                + result.within_ensemble_rms_m_s ** 2)
    assert result.n_cells > 0


def test_tune_chooses_the_candidate_with_the_lowest_cv(sim):
    """A grid with an absurd TTW sigma: the CV must reject it, and the chosen config is
    the candidate with the lowest CV of the ones tried."""
    grid = {"ttw_noise_m_s": (0.02, 2.0), "ocean_smoothness_m_s": (0.005,)}
    tuning = cv.tune("inverse2", sim.record, grid=grid, n_folds=3)
    scores = [score for _, score in tuning.candidates]
    assert len(scores) == 2 and scores[0] < scores[1]
    assert tuning.config.ttw_noise_m_s == 0.02
    assert tuning.cv_adcp_rms_m_s == min(scores)


@pytest.mark.parametrize("method", ["inverse2", "statespace"])
def test_cv_rms_is_out_of_sample(sim, method):
    """Held-out cells are predicted worse than fitted ones (the fit has not seen them),
    but not much worse than the cell noise on a dive the model describes."""
    noise = load_scenario("realtime_subset").cell_noise_m_s
    rms = cv.cv_adcp_rms(method, sim.record, n_folds=5)
    solve = solve_state_space if method == "statespace" else solve_two_profile_inverse
    fitted = solve(sim.record).adcp_residual_rms_m_s
    assert rms > fitted
    assert noise < rms < 2.0 * noise


def test_folds_deal_ensembles_in_time_order():
    folds = cv.ensemble_folds(np.array([4, 4, 7, 9, 9, 12]), 3)
    assert folds.tolist() == [0, 0, 1, 2, 2, 0]


def test_bad_arguments_raise(sim):
    with pytest.raises(ValueError):
        cv.cv_adcp_rms("kalman", sim.record)
    with pytest.raises(ValueError):
        cv.cv_adcp_rms("inverse2", sim.record, n_folds=1)


def test_tune_keeps_the_config_when_no_candidate_can_be_fitted(sim):
    """Too few ensembles: every candidate's fit raises; tune keeps the given config (the
    estimator then reports too_few_ensembles as without tuning) instead of failing."""
    config = InverseConfig(min_ensembles=10_000)
    tuning = cv.tune("inverse2", sim.record, config, n_folds=3,
                     grid={"ttw_noise_m_s": (0.01, 0.02)})
    assert tuning.config is config and np.isnan(tuning.cv_adcp_rms_m_s)
    assert all(np.isnan(score) for _, score in tuning.candidates)


def _shift_ensemble(record, index, east_m_s):
    """`record` with ensemble `index`'s cells moved by `east_m_s` (m/s) east."""
    ensembles = list(record.ensembles)
    e = ensembles[index]
    ensembles[index] = dataclasses.replace(e, velocity_east_m_s=e.velocity_east_m_s + east_m_s)
    return dataclasses.replace(record, ensembles=tuple(ensembles))


def _plain(method):
    # (without the Huber loss the fit is linear in the data: the check is exact)
    return (StateSpaceConfig if method == "statespace" else InverseConfig)(robust=False)


@pytest.mark.parametrize("method", ["inverse2", "statespace"])
def test_held_out_predictions_never_see_their_fold(sim, method):
    """Moving one ensemble's cells moves its held-out residuals by exactly that (its
    prediction does not depend on its own cells) and leaves the rest of its fold alone;
    the other folds, fitted with it, do move."""
    config, index, shift = _plain(method), 30, 0.3
    t0, r0 = cv.held_out_adcp_residuals(method, sim.record, config, n_folds=3)
    t1, r1 = cv.held_out_adcp_residuals(method, _shift_ensemble(sim.record, index, shift),
                                        config, n_folds=3)
    assert np.array_equal(t0, t1)
    mine = t0 == sim.record.ensembles[index].time_s
    fold = cv.ensemble_folds(t0, 3)
    same_fold = (fold == fold[mine][0]) & ~mine
    assert mine.sum() > 3 and same_fold.any()
    np.testing.assert_allclose(r1[mine, 0] - r0[mine, 0], -shift, atol=1e-6)
    np.testing.assert_allclose(r1[mine, 1], r0[mine, 1], atol=1e-6)
    np.testing.assert_allclose(r1[same_fold], r0[same_fold], atol=1e-6)
    assert np.max(np.abs(r1[~(fold == fold[mine][0])] - r0[~(fold == fold[mine][0])])) > 1e-3


@pytest.mark.parametrize("method", ["inverse2", "statespace"])
def test_near_duplicate_ensembles_are_held_out_together(sim, method):
    """An ensemble repeated 0.05 s later shares its time node (its glider velocity): the
    two fall in one fold, so the twin cannot predict the original."""
    r = sim.record
    index = 30
    twin = dataclasses.replace(r.ensembles[index], time_s=r.ensembles[index].time_s + 0.05)
    record = dataclasses.replace(r, ensembles=r.ensembles[:index + 1] + (twin,)
                                 + r.ensembles[index + 1:])
    config = _plain(method)
    t0, r0 = cv.held_out_adcp_residuals(method, record, config, n_folds=3)
    # moving the twin's cells must not move the original's prediction
    t1, r1 = cv.held_out_adcp_residuals(method, _shift_ensemble(record, index + 1, 0.3),
                                        config, n_folds=3)
    original = np.flatnonzero(t0 == r.ensembles[index].time_s)
    n = original.size // 2      # the original's rows come first
    assert n > 3
    np.testing.assert_allclose(r1[original[:n]], r0[original[:n]], atol=1e-6)


def test_fewer_ensembles_than_folds_give_no_cv(sim):
    """Three ensembles cannot make five folds: NaN, not a CV of the ones there are (each
    'fold' would then hold out every ADCP row); tune then keeps the config."""
    few = dataclasses.replace(sim.record, ensembles=sim.record.ensembles[40:43])
    result = cv.cross_validate("statespace", few, n_folds=5)
    assert np.isnan(result.rms_m_s) and result.n_cells > 0
    assert np.isfinite(cv.cv_adcp_rms("statespace", few, n_folds=3))
    tuning = cv.tune("statespace", few, n_folds=5)
    assert np.isnan(tuning.cv_adcp_rms_m_s)
    assert tuning.config == StateSpaceConfig()
