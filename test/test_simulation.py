"""Simulator physics, determinism, scenario sanity and every configuration error path."""

import math

import numpy as np
import pytest

from glider_adcp_nav.errors import ConfigError, DataFileError
from glider_adcp_nav.geodesy import LocalTangentPlane
from glider_adcp_nav.simulation import (
    SCENARIO_NAMES,
    DiveScenario,
    iter_mission,
    load_scenario,
    simulate_dive,
    simulate_mission,
)
from glider_adcp_nav.simulation.flight import ar1


@pytest.fixture(scope="module")
def paper():
    return simulate_dive(load_scenario("paper_like"), seed=3)


@pytest.fixture(scope="module")
def dives():
    return {name: simulate_dive(load_scenario(name), seed=7) for name in SCENARIO_NAMES}


def _expected_cells(dive):
    r, tr = dive.record, dive.truth
    t = r.ensemble_time_s
    u_o, v_o = tr.ocean_velocity(r.cell_depth_m, t[:, None])
    g_e, g_n = tr.velocity_otg_at(t)
    rel_e, rel_n = u_o - g_e[:, None], v_o - g_n[:, None]
    c, s = math.cos(tr.adcp_rotation_rad), math.sin(tr.adcp_rotation_rad)
    return (c * rel_e - s * rel_n + tr.adcp_noise_east_m_s,
            s * rel_e + c * rel_n + tr.adcp_noise_north_m_s)


# --- physics ---------------------------------------------------------------------------

@pytest.mark.parametrize("changes", [{}, {"adcp_heading_offset_deg": 7.0},
                                     {"adcp_orientation": "down"},
                                     {"beyond_range_noise_m_s": 0.3}])
def test_each_adcp_cell_is_ocean_minus_glider_plus_noise(changes):
    dive = simulate_dive(load_scenario("realtime_subset").replace(**changes), seed=2)
    exp_e, exp_n = _expected_cells(dive)
    got_e = dive.record.cell_velocity_east_m_s
    got_n = dive.record.cell_velocity_north_m_s
    ok = np.isfinite(got_e)
    assert ok.sum() > 500
    assert np.array_equal(ok, np.isfinite(got_n))
    # the same float64 operations in another order: rounding only (1e-12 m/s)
    np.testing.assert_allclose(got_e[ok], exp_e[ok], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got_n[ok], exp_n[ok], rtol=0, atol=1e-12)


def test_adcp_up_velocity_is_glider_sink_rate_plus_noise(paper):
    r, tr = paper.record, paper.truth
    sink = -np.gradient(tr.depth_m, tr.time_s) * -1.0  # dz/dt, positive descending
    up = np.full((len(r.ensembles), r.max_cells), np.nan)
    for k, e in enumerate(r.ensembles):
        up[k, :e.n_cells] = e.velocity_up_m_s
    idx = np.searchsorted(tr.time_s, r.ensemble_time_s)
    ok = np.isfinite(up)
    resid = up - tr.adcp_noise_up_m_s - sink[idx, None]
    # central differences of the trapezoid-integrated depth differ from the sampled sink
    # rate by the rate's change over one step (smooth AR(1) speed, < 1 mm/s)
    assert np.max(np.abs(resid[ok])) < 1e-3


def test_cell_depth_from_range_and_tilt(dives):
    for name, dive in dives.items():
        s, r, tr = dive.scenario, dive.record, dive.truth
        idx = np.searchsorted(tr.time_s, r.ensemble_time_s)
        tilt = np.cos(tr.pitch_rad[idx]) * np.cos(tr.roll_rad[idx])
        expected = tr.depth_m[idx, None] + s.looking_sign * s.cell_range_m * tilt[:, None]
        present = np.isfinite(r.cell_depth_m)
        np.testing.assert_allclose(r.cell_depth_m[present], expected[present], rtol=0,
                                   atol=1e-9, err_msg=name)
        # only cells more than 10 m above the sea surface are left out
        np.testing.assert_array_equal(present, expected >= -10.0, err_msg=name)
        np.testing.assert_allclose(r.ensembles[0].cell_range_m,
                                   np.arange(1, 16) * 2.0 + 0.1, atol=1e-12)


def test_positions_integrate_over_ground_velocity_and_ttw_is_otg_minus_current(paper):
    tr = paper.truth
    dt = np.diff(tr.time_s)
    np.testing.assert_allclose(
        np.diff(tr.east_m), 0.5 * dt * (tr.velocity_otg_east_m_s[1:]
                                        + tr.velocity_otg_east_m_s[:-1]), atol=1e-12)
    np.testing.assert_allclose(
        np.diff(tr.north_m), 0.5 * dt * (tr.velocity_otg_north_m_s[1:]
                                         + tr.velocity_otg_north_m_s[:-1]), atol=1e-12)
    u_o, v_o = tr.ocean_velocity(tr.depth_m, tr.time_s)
    np.testing.assert_allclose(tr.velocity_otg_east_m_s - u_o, tr.velocity_ttw_east_m_s,
                               atol=1e-14)
    np.testing.assert_allclose(tr.velocity_otg_north_m_s - v_o, tr.velocity_ttw_north_m_s,
                               atol=1e-14)
    surface = (tr.time_s < tr.submerge_time_s) | (tr.time_s >= tr.surface_time_s)
    assert np.all(tr.velocity_ttw_east_m_s[surface] == 0.0)  # drifting with the current


def test_gps_fixes_match_track_within_noise():
    errors = []
    for seed in range(6):
        dive = simulate_dive(load_scenario("realtime_subset"), seed=seed)
        r, tr = dive.record, dive.truth
        plane = LocalTangentPlane(tr.datum_latitude_deg, tr.datum_longitude_deg)
        for fix in r.gps_fixes:
            e, n = plane.to_enu(fix.latitude_deg, fix.longitude_deg)
            te, tn = tr.position_at(fix.time_s)
            errors += [(e - te) / fix.horizontal_std_m, (n - tn) / fix.horizontal_std_m]
            assert tr.depth_at(fix.time_s) < 1.0  # fixes only at the surface
        assert r.pre_dive_fix is r.gps_fixes[2] and r.post_dive_fix is r.gps_fixes[3]
        assert tr.position_at(r.pre_dive_fix.time_s) == (0.0, 0.0)  # the datum
    z = np.array(errors)
    # 72 standard normal draws: |z| < 4.5 (p ~ 5e-4 in all) and the std within
    # +-35 % of 1 (chi2 with 72 dof: 99.9 % interval is 0.66-1.38 for the std)
    assert np.max(np.abs(z)) < 4.5
    assert 0.65 < np.std(z) < 1.38


def test_surface_drift_between_fixes_follows_surface_current(paper):
    tr = paper.truth
    r = paper.record
    a, b = r.gps_fixes[0].time_s, r.gps_fixes[2].time_s
    sel = (tr.time_s >= a) & (tr.time_s <= b)
    u, v = tr.ocean_velocity(tr.depth_m[sel], tr.time_s[sel])
    e0, n0 = tr.position_at(a)
    assert np.hypot(*tr.position_at(b)) == 0.0
    np.testing.assert_allclose(-e0, np.trapezoid(u, tr.time_s[sel]), atol=1e-9)
    np.testing.assert_allclose(-n0, np.trapezoid(v, tr.time_s[sel]), atol=1e-9)
    assert abs(e0) > 10.0  # 8 minutes at ~0.2 m/s: the drift is not negligible


def test_true_profiles_are_the_current_at_passage(paper):
    tr = paper.truth
    z = tr.profile_depth_m
    assert z[0] == 0.0 and z[-1] >= 749.0 and np.all(np.diff(z) == 1.0)
    assert np.all(np.diff(tr.descent_time_s[1:]) > 0) and np.all(np.diff(tr.ascent_time_s) <= 0)
    # passage time: the glider is at that depth then (1 s steps at 0.1 m/s: 0.1 m)
    np.testing.assert_allclose(tr.depth_at(tr.descent_time_s[5:]), z[5:], atol=0.11)
    np.testing.assert_allclose(tr.depth_at(tr.ascent_time_s[5:]), z[5:], atol=0.11)
    u, v = tr.profile_at(z, "descent")
    np.testing.assert_allclose(u, tr.descent_velocity_east_m_s, atol=1e-15)
    np.testing.assert_allclose(v, tr.descent_velocity_north_m_s, atol=1e-15)
    u, v = tr.profile_at(z, "ascent")
    np.testing.assert_allclose(u, tr.ascent_velocity_east_m_s, atol=1e-15)
    diff = np.hypot(tr.descent_velocity_east_m_s - tr.ascent_velocity_east_m_s,
                    tr.descent_velocity_north_m_s - tr.ascent_velocity_north_m_s)
    assert 0.05 < diff.max() < 0.2  # the internal tide: descent differs from ascent
    with pytest.raises(ValueError, match="leg"):
        tr.profile_at(z, "sideways")


# --- determinism -------------------------------------------------------------------------

def _record_arrays(dive):
    r = dive.record
    return [r.cell_velocity_east_m_s, r.cell_velocity_north_m_s, r.cell_depth_m,
            r.depth_m, r.ttw_velocity_east_m_s,
            np.array([(f.time_s, f.latitude_deg, f.longitude_deg) for f in r.gps_fixes]),
            np.array([(a.yaw_rad, a.pitch_rad, a.roll_rad) for a in r.attitudes])]


def test_same_seed_same_dive_other_seed_other_dive():
    s = load_scenario("downlooking_shallow")
    a, b, c = simulate_dive(s, 5), simulate_dive(s, 5), simulate_dive(s, 6)
    for x, y in zip(_record_arrays(a), _record_arrays(b)):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a.record.depth_m, c.record.depth_m)
    assert a.record.metadata == {"source": "simulation", "scenario": "downlooking_shallow",
                                 "seed": "5", "dive_number": "1", "adcp_orientation": "down"}


def test_mission_dives_are_consecutive_and_continuous():
    s = load_scenario("realtime_subset").replace(mission_gap_s=600.0)
    dives = simulate_mission(s, 3, seed=4)
    first = simulate_dive(s, 4)
    for x, y in zip(_record_arrays(dives[0]), _record_arrays(first)):
        np.testing.assert_array_equal(x, y)
    for prev, nxt in zip(dives, dives[1:]):
        pt, nt = prev.truth, nxt.truth
        assert nt.time_s[0] == pt.time_s[-1] + 601.0
        assert nxt.record.depths[0].time_s > prev.record.depths[-1].time_s
        # where the next record starts = where the last ended + surface drift over the gap
        u, v = pt.ocean_velocity(s.surface_depth_m, pt.time_s[-1])
        prev_plane = LocalTangentPlane(pt.datum_latitude_deg, pt.datum_longitude_deg)
        lat, lon = LocalTangentPlane(nt.datum_latitude_deg, nt.datum_longitude_deg) \
            .to_geodetic(nt.east_m[0], nt.north_m[0])
        e, n = prev_plane.to_enu(lat, lon)
        # the two tangent planes' east scales differ by ~tan(lat) * dnorth / R ~ 1e-5
        # relative, i.e. < 5 cm over the 3 km between their datums
        np.testing.assert_allclose([e, n], [pt.east_m[-1] + u * 601.0,
                                            pt.north_m[-1] + v * 601.0], atol=0.05)
        assert nxt.record.metadata["dive_number"] == str(prev.truth.dive_number + 1)
        # one current field for the mission
        assert nt.current_field is pt.current_field


def test_mission_heading_change_turns_each_dive():
    s = load_scenario("realtime_subset").replace(mission_heading_change_deg=180.0,
                                                 heading_wobble_deg=0.0)
    a, b = simulate_mission(s, 2, seed=1)
    sel_a = a.truth.depth_m > 50
    sel_b = b.truth.depth_m > 50
    ya = np.median(a.truth.yaw_rad[sel_a])
    yb = np.median(b.truth.yaw_rad[sel_b])
    # 180 deg apart; the median of an AR(1) free (wobble 0) heading is exact to 1e-9
    assert abs(abs(np.remainder(yb - ya + np.pi, 2 * np.pi) - np.pi) - np.pi) < 1e-9
    assert b.scenario.heading_deg == 225.0


def test_iter_mission_is_lazy():
    it = iter_mission(load_scenario("realtime_subset"), 700, seed=1)
    assert next(it).truth.dive_number == 1  # generating one dive does not build 700


# --- scenario sanity ----------------------------------------------------------------------

def test_named_scenarios_are_realistic(dives):
    for name, dive in dives.items():
        s, r, tr = dive.scenario, dive.record, dive.truth
        assert s.name == name
        assert abs(tr.depth_m.max() - s.max_depth_m) < 2.0, name
        # duration = depth / speed both ways + the ramp and the turn, +-10 % (speed noise)
        nominal = s.max_depth_m * (1 / s.descent_speed_m_s + 1 / s.ascent_speed_m_s)
        assert 0.9 < tr.duration_s / nominal < 1.1, name
        deep = tr.depth_m > 20
        speed = np.hypot(tr.velocity_ttw_east_m_s, tr.velocity_ttw_north_m_s)[deep]
        assert abs(np.median(speed) / s.horizontal_ttw_speed_m_s - 1) < 0.05, name
        vz = np.abs(np.gradient(r.depth_m, r.depth_time_s))[r.depth_m > 20]
        assert 0.07 < np.median(vz) < 0.2, name  # ~10-15 cm/s
        dt_ens = np.diff(r.ensemble_time_s)
        assert np.all(np.remainder(dt_ens, s.ensemble_interval_s) == 0), name
        assert np.median(dt_ens) == s.ensemble_interval_s, name
        assert r.max_cells == 15
        # ensembles, depths and TTW come on different sensor schedules
        assert not np.isin(r.ensemble_time_s, r.depth_time_s).any(), name
        assert not np.isin(r.ttw_time_s, r.depth_time_s).any(), name
        ens_z = r.glider_depth_at(r.ensemble_time_s)
        down = r.ensemble_time_s < tr.bottom_time_s
        assert ens_z[down].min() > s.descent_gap_depth_m, name  # the descent gap
        assert np.min(np.abs(r.ensemble_time_s - tr.bottom_time_s)) > s.bottom_gap_s / 2
        assert r.pre_dive_fix is not None and r.post_dive_fix is not None
        model = np.hypot(r.ttw_velocity_east_m_s, r.ttw_velocity_north_m_s)
        true_at = np.interp(r.ttw_time_s, tr.time_s, np.hypot(tr.velocity_ttw_east_m_s,
                                                              tr.velocity_ttw_north_m_s))
        sub = true_at > 0.1
        # model speed = true / ttw_scale * (1 + 3 % AR(1) drift of 30 min + 3 % white):
        # over >= 0.8 h the drift's mean has std <= 3 % / sqrt(1.5); 3 sigma ~ 7 %
        # (leg_model_error: another scale after the deepest point)
        scale = np.where((r.ttw_time_s > tr.bottom_time_s) & (s.ascent_ttw_scale > 0),
                         s.ascent_ttw_scale, s.ttw_scale)
        assert abs(np.median(model[sub] / true_at[sub] * scale[sub]) - 1) < 0.07, name
        up = s.adcp_orientation == "up"
        present = np.isfinite(r.cell_depth_m)
        assert np.all((r.cell_depth_m < ens_z[:, None])[present] == up), name


def test_adcp_noise_usable_range_outliers_and_dropouts(paper):
    s, r, tr = paper.scenario, paper.record, paper.truth
    noise = tr.adcp_noise_east_m_s
    core = np.abs(noise) < 5 * 0.0225  # drop the rare wide outliers
    # first-cell std = cell_noise_m_s, last = 1.5x, each with the ensemble-common part
    # in quadrature; 900 draws per cell: +-7 % (3 sigma of a std estimate)
    first = math.hypot(s.cell_noise_m_s, s.ensemble_noise_m_s)
    last = math.hypot(1.5 * s.cell_noise_m_s, s.ensemble_noise_m_s)
    assert abs(np.std(noise[:, 0][core[:, 0]]) / first - 1) < 0.07
    assert abs(np.std(noise[:, -1][core[:, -1]]) / last - 1) < 0.07
    # the part common to an ensemble shows as a covariance between its cells
    ok = core.all(axis=1)
    cov = np.cov(noise[ok, 0], noise[ok, 1])[0, 1]
    # covariance of two cells = ensemble_noise^2 = 2.5e-5; its estimate from ~800
    # pairs has std ~ 0.016 * 0.017 / sqrt(800) = 1e-5
    assert abs(cov - s.ensemble_noise_m_s ** 2) < 3e-5
    outliers = np.mean(~core)
    assert 0.0005 < outliers < 0.01  # 0.3 % outliers, most beyond 5 sigma
    valid = np.isfinite(r.cell_velocity_east_m_s)
    last_valid_range = np.array([e.cell_range_m[v[:e.n_cells]].max() if v.any() else 0
                                 for e, v in zip(r.ensembles, valid)])
    assert 9.0 < np.median(last_valid_range) < 16.0  # usable range 10-15 m
    assert np.std(last_valid_range) > 0.5  # it varies with the scatterers
    assert valid[:, 0].mean() > 0.95  # the first cell is nearly always good
    assert valid[:, 0].mean() < 1.0  # ... but not always (dropouts)
    q = np.full(valid.shape, np.nan)
    for k, e in enumerate(r.ensembles):
        q[k, :e.n_cells] = e.quality
    assert np.nanmean(q[valid]) > np.nanmean(q[~valid])


def test_raw_mode_keeps_noisy_cells_beyond_the_usable_range():
    s = load_scenario("realtime_subset")
    clean = simulate_dive(s, 5)
    raw = simulate_dive(s.replace(beyond_range_noise_m_s=0.3), 5)
    extra = np.isfinite(raw.record.cell_velocity_east_m_s) & ~np.isfinite(
        clean.record.cell_velocity_east_m_s)
    assert extra.mean() > 0.3  # about half the cells lie beyond 10-15 m
    noise = raw.truth.adcp_noise_east_m_s[extra]
    assert 0.2 < np.std(noise) < 0.4  # the 0.3 m/s extra noise dominates there
    q = np.full(extra.shape, np.nan)
    for k, e in enumerate(raw.record.ensembles):
        q[k, :e.n_cells] = e.quality
    assert np.nanmean(q[extra]) < 0.5 < np.nanmean(q[np.isfinite(
        clean.record.cell_velocity_east_m_s)])


def test_ensembles_without_a_representable_cell_are_not_recorded():
    s = load_scenario("realtime_subset").replace(cell_size_m=20.0, n_cells=3,
                                                 usable_range_m=60.0)
    dive = simulate_dive(s, 1)
    r, tr = dive.record, dive.truth
    z = tr.depth_at(r.ensemble_time_s)
    # up-looking, the first cell (20.1 m range) is above -10 m when the glider is
    # shallower than ~10 m / cos(tilt): those ensembles are gone, the others aligned
    assert z.min() > 9.0
    assert tr.adcp_noise_east_m_s.shape == (len(r.ensembles), 3)
    exp_e, _ = _expected_cells(dive)
    ok = np.isfinite(r.cell_velocity_east_m_s)
    np.testing.assert_allclose(r.cell_velocity_east_m_s[ok], exp_e[ok], atol=1e-12)


def test_data_gaps_at_start_bottom_and_end(paper):
    r, tr = paper.record, paper.truth
    t = r.ensemble_time_s
    first_z = tr.depth_at(t[0])
    assert 60.0 < first_z < 65.0  # top 60 m of the descent without data
    gaps = np.diff(t)
    assert gaps.max() >= 240.0  # the bottom turn gap
    last_z = tr.depth_at(t[-1])
    assert 5.0 < last_z < 10.0  # ensembles stop near the surface on the ascent
    assert r.ensembles[-1].n_cells < 15  # cells above the sea surface are left out
    assert t[-1] < tr.surface_time_s


def test_ar1_statistics():
    x = ar1(np.random.default_rng(0), 200000, 2.0, 50.0, 1.0)
    # 200000 samples with 50-sample correlation ~ 2000 independent: std within 5 %
    assert abs(np.std(x) / 2.0 - 1) < 0.05
    lag = np.corrcoef(x[:-50], x[50:])[0, 1]
    assert abs(lag - math.exp(-1)) < 0.05


# --- configuration errors -----------------------------------------------------------------

@pytest.mark.parametrize("field, value, match", [
    ("name", "", "non-empty"),
    ("record_start_time_s", 0.0, "epoch"),
    ("latitude_deg", 85.0, "80 deg"),
    ("longitude_deg", 200.0, "-180, 180"),
    ("max_depth_m", -5.0, "> 0"),
    ("max_depth_m", 5.0, "10, 6000"),
    ("descent_speed_m_s", 0.0, "> 0"),
    ("ascent_speed_m_s", 0.8, "0.5"),
    ("horizontal_ttw_speed_m_s", 2.0, "1 m/s"),
    ("pitch_deg", 70.0, "5, 60"),
    ("roll_bias_deg", 45.0, "30"),
    ("pitch_noise_deg", 20.0, "15 deg"),
    ("flight_speed_noise_fraction", 0.5, "0.3"),
    ("flight_speed_noise_fraction", -0.1, ">= 0"),
    ("surface_depth_m", 3.0, "2 m"),
    ("ttw_scale", 0.1, "0.3, 3"),
    ("ttw_scale", float("nan"), "finite"),
    ("heading_deg", float("inf"), "finite"),
    ("heading_deg", "north", "finite"),
    ("surface_current_east_m_s", 2.0, "1.5"),
    ("oscillation_ellipticity", 1.5, "-1, 1"),
    ("oscillation_mode", "mode2", "barotropic"),
    ("finestructure_components", 2.5, "integer"),
    ("finestructure_max_wavelength_m", 10.0, "finestructure_min"),
    ("depth_interval_s", 2.5, "multiple of truth_interval_s"),
    ("ensemble_interval_s", 0.0, "> 0"),
    ("truth_interval_s", 10.0, "5 s"),
    ("gps_fixes_before", -1, "integer"),
    ("gps_fixes_after", True, "integer"),
    ("surface_before_s", 300.0, "pre-dive fixes"),
    ("surface_after_s", 300.0, "post-dive fixes"),
    ("adcp_orientation", "sideways", "'up', 'down'"),
    ("n_cells", 0, "integer"),
    ("cell_size_m", 50.0, "20 m"),
    ("n_cells", 100, "farthest cell"),
    ("outlier_probability", 1.0, "probability"),
    ("cell_dropout_probability", -0.1, "probability"),
    ("ensemble_dropout_probability", 1.2, "probability"),
    ("cell_noise_m_s", 0.9, "0.5"),
    ("outlier_std_m_s", 2.0, "1 m/s"),
    ("sidelobe_fraction", 1.0, "< 1"),
    ("descent_gap_depth_m", 800.0, "shallower than max_depth_m"),
    ("ascent_gap_depth_m", 900.0, "shallower than max_depth_m"),
    ("seafloor_depth_m", 700.0, "deeper than max_depth_m"),
    ("bottom_gap_s", -1.0, ">= 0"),
    ("ensemble_offset_s", 15.0, "below ensemble_interval_s"),
    ("ttw_offset_s", 2.5, "multiple of truth_interval_s"),
    ("ensemble_noise_m_s", 0.6, "0.5"),
    ("usable_range_loss_m_per_km", 20.0, "10 m/km"),
    ("beyond_range_noise_m_s", 1.5, "1 m/s"),
    ("ttw_drift_fraction", 0.4, "0.3"),
    ("ttw_drift_correlation_s", 0.0, "> 0"),
])
def test_scenario_config_errors(field, value, match):
    with pytest.raises(ConfigError, match=match) as info:
        DiveScenario(**{field: value})
    assert info.value.field == f"DiveScenario.{field}"


def test_default_scenario_is_valid_and_every_field_documented():
    s = DiveScenario()
    for name, _default, _units, doc in DiveScenario.describe():
        assert doc, name
    assert s.cell_range_m[0] == pytest.approx(2.1)


def test_load_scenario_errors(tmp_path):
    with pytest.raises(ConfigError, match="neither a scenario name"):
        load_scenario("no_such_scenario")
    with pytest.raises(DataFileError, match="cannot read"):
        load_scenario(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("max_depth_m: [1, 2\n")
    with pytest.raises(DataFileError, match="cannot read"):
        load_scenario(bad)
    listing = tmp_path / "list.yaml"
    listing.write_text("- 1\n- 2\n")
    with pytest.raises(DataFileError, match="mapping"):
        load_scenario(listing)
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text("max_depht_m: 500\n")
    with pytest.raises(ConfigError, match="unknown setting"):
        load_scenario(unknown)
    wrong_type = tmp_path / "wrong.yaml"
    wrong_type.write_text("max_depth_m: deep\n")
    with pytest.raises(ConfigError, match="must be a number"):
        load_scenario(wrong_type)
    base = tmp_path / "base.yaml"
    base.write_text("base: atlantis\n")
    with pytest.raises(ConfigError, match="atlantis"):
        load_scenario(base)


def test_load_scenario_from_yaml_with_base(tmp_path):
    path = tmp_path / "deeper.yaml"
    path.write_text("base: realtime_subset\nmax_depth_m: 600\n")
    s = load_scenario(path)
    assert s.name == "deeper" and s.max_depth_m == 600.0 and s.ensemble_interval_s == 60.0
    assert load_scenario("model_slow").ttw_scale == 1.6


@pytest.mark.parametrize("seed", [-1, 1.5, "1", True])
def test_bad_seed(seed):
    with pytest.raises(ConfigError, match="seed"):
        simulate_dive(DiveScenario(), seed)


@pytest.mark.parametrize("n", [0, 2.0, None])
def test_bad_mission_length(n):
    with pytest.raises(ConfigError, match="n_dives"):
        simulate_mission(DiveScenario(), n, 1)


def test_surface_windage_varies_per_surfacing_and_is_shared_across_a_mission():
    """At the surface the glider drifts with the surface current plus that surfacing's
    windage; the surfacing after dive k is the one before dive k + 1."""
    s = load_scenario("real_like")
    mission = simulate_mission(s, 3, seed=4)

    def slip(dive, before: bool):
        tr = dive.truth
        sel = tr.time_s < tr.submerge_time_s - 5 if before else tr.time_s > tr.surface_time_s + 5
        u, v = tr.ocean_velocity(s.surface_depth_m, tr.time_s[sel])
        w = (tr.velocity_otg_east_m_s[sel] - u) + 1j * (tr.velocity_otg_north_m_s[sel] - v)
        assert np.ptp(w.real) < 1e-9 and np.ptp(w.imag) < 1e-9  # constant per surfacing
        return complex(w[0])

    before = [slip(d, True) for d in mission]
    after = [slip(d, False) for d in mission]
    assert after[:2] == pytest.approx(before[1:], abs=1e-12)
    assert len({round(abs(w), 6) for w in before}) == 3       # each surfacing its own
    mean = complex(s.surface_windage_east_m_s, s.surface_windage_north_m_s)
    assert all(abs(w - mean) < 5 * s.surface_windage_std_m_s for w in before)
    # Without windage the glider drifts exactly with the surface current, as before.
    calm = simulate_mission(s.replace(surface_windage_east_m_s=0.0,
                                      surface_windage_north_m_s=0.0,
                                      surface_windage_std_m_s=0.0), 1, seed=4)
    assert slip(calm[0], True) == pytest.approx(0.0, abs=1e-12)
