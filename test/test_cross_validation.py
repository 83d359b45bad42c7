"""k-fold CV over ADCP ensembles and the ADCP noise floor, on simulated dives."""

import numpy as np
import pytest

from glider_adcp_nav.estimators import cross_validation as cv
from glider_adcp_nav.estimators.inverse import solve_two_profile_inverse
from glider_adcp_nav.simulation import load_scenario, simulate_dive


@pytest.fixture(scope="module")
def sim():
    return simulate_dive(load_scenario("realtime_subset"), 5)


def test_noise_floor_recovers_the_simulated_cell_noise():
    """Without outliers and range growth every cell has the same noise; the floor finds
    it (the ensemble-common noise and a linear shear cancel in second differences)."""
    scenario = load_scenario("realtime_subset").replace(outlier_probability=0.0,
                                                        cell_noise_range_growth=0.0)
    record = simulate_dive(scenario, 2).record
    assert cv.adcp_noise_floor(record) == pytest.approx(scenario.cell_noise_m_s, rel=0.1)


@pytest.mark.parametrize("method", ["inverse2", "statespace"])
def test_cv_rms_is_out_of_sample(sim, method):
    """Held-out cells are predicted worse than fitted ones (the fit has not seen them),
    but not much worse than the cell noise on a dive the model describes."""
    noise = load_scenario("realtime_subset").cell_noise_m_s
    rms = cv.cv_adcp_rms(method, sim.record, n_folds=5)
    fitted = solve_two_profile_inverse(sim.record).adcp_residual_rms_m_s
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
