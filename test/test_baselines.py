"""The dead-reckoning baselines of docs/method.md §9 on simulated dives with known truth."""

from __future__ import annotations

import numpy as np
import pytest

from glider_adcp_nav.estimators import baselines
from glider_adcp_nav.estimators.mission import baseline_errors
from glider_adcp_nav.simulation import load_scenario, simulate_mission


@pytest.fixture(scope="module")
def mission():
    """Two real_like dives: flight model 1.5x slow, ~20 cm/s windage at the surface."""
    return simulate_mission(load_scenario("real_like"), 2, seed=3)


def test_the_near_cell_ratio_measures_the_flight_model_scale(mission):
    for dive in mission:
        assert baselines.near_cell_ttw_ratio(dive.record) == pytest.approx(
            dive.truth.ttw_scale, rel=0.06)


def test_the_currents_of_a_dive_match_the_truth(mission):
    dive = mission[0]
    tr = dive.truth
    cur = baselines.dive_currents(dive.record, tr.ttw_scale)
    # Surface drift = surface current + that surfacing's windage (GPS noise 5 m over
    # the 480 s between the first and the pre-dive fix: ~1.5 cm/s).
    pre = dive.record.pre_dive_fix.time_s
    sel = (tr.time_s > pre - 480) & (tr.time_s <= pre)
    true_drift = np.mean(tr.velocity_otg_east_m_s[sel] + 1j * tr.velocity_otg_north_m_s[sel])
    assert abs(cur.surface_drift - true_drift) < 0.03
    # The submerged current: the mean water velocity the glider flew through (to the
    # 5 deg heading error of the model, 0.28 m/s x 0.09 = 2.4 cm/s, which a speed
    # ratio does not correct).
    sub = (tr.time_s >= tr.submerge_time_s) & (tr.time_s <= tr.surface_time_s)
    u, v = tr.ocean_velocity(tr.depth_m[sub], tr.time_s[sub])
    assert abs(cur.submerged_current - np.mean(u + 1j * v)) < 0.035
    # ... which the basestation's DAC (the unscaled TTW and the surface drift inside)
    # misses by far more.
    base = complex(*baselines.dive_averaged_current(dive.record))
    truth = np.mean(u + 1j * v)
    assert abs(base - truth) > 3 * abs(cur.submerged_current - truth)
    assert abs(cur.surface_drift - cur.submerged_current) > 0.1  # the windage at work


def test_every_baseline_has_a_figure_and_the_scaled_ones_use_the_ratio(mission):
    first, second = (d.record for d in mission)
    errors = baseline_errors(second, first)
    assert all(v is not None and v > 0 for v in errors.values())
    assert baseline_errors(first, None)["dr_previous_dac_error_m"] is None
    # The flight model is 1.5x slow: scaling it by the near-cell ratio removes most of
    # the model-only error (~700 m over a 1.9 h dive).
    scaled = baselines.dead_reckon_scaled_persistence(second, first)
    plain = baselines.dead_reckon_with_dac(second, *baselines.dive_averaged_current(first))
    ratio = baselines.near_cell_ttw_ratio(second)
    np.testing.assert_allclose(scaled.velocity_ttw_east_m_s,
                               ratio * plain.velocity_ttw_east_m_s, rtol=1e-12)
    assert errors["dr_scaled_persistence_error_m"] < errors["dr_model_only_error_m"]
