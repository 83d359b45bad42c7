"""`glider-adcp-nav navigate`: the sliding window offline over consecutive dives."""

from __future__ import annotations

import json

import pytest

from glider_adcp_nav.cli import main
from glider_adcp_nav.estimators.mission import navigate_records
from glider_adcp_nav.estimators.sliding_window import SlidingWindowConfig
from glider_adcp_nav.io.bag import write_dive_bag
from glider_adcp_nav.simulation import load_scenario, simulate_mission

#: The dives reach 150 m: a 200 m profile grid instead of the default 1000 m keeps the
#: window small (and the tests fast) without changing the model above 200 m.
CONFIG = SlidingWindowConfig(max_depth_m=200.0)


@pytest.fixture(scope="module")
def mission():
    """Two consecutive short simulated dives (0.84 h, 150 m each)."""
    return simulate_mission(load_scenario("downlooking_shallow"), 2, seed=5)


@pytest.fixture(scope="module")
def summaries(mission):
    surfacing = {}
    result = navigate_records([d.record for d in mission], CONFIG,
                              on_surfacing=lambda k, est: surfacing.setdefault(k, est))
    without = navigate_records([d.record for d in mission], CONFIG, prior_method="none")
    return result, surfacing, without


@pytest.mark.slow
def test_each_dive_is_judged_at_its_own_post_dive_fix(mission, summaries):
    result, surfacing, _ = summaries
    assert [s["dive"] for s in result] == [0, 1]
    for k, (dive, s) in enumerate(zip(mission, result)):
        fix = dive.record.post_dive_fix
        # The estimate from the data before that fix, carried to its time.
        assert surfacing[k].state.time_s == fix.time_s
        assert 0 < s["surfacing_gap_s"] < 60.0
        assert s["rejected"] == {}
        # The window beats the flight model alone on these dives (TTW 10 % slow, a
        # 0.15 m/s tide): measured 182 m against 640 m and 223 m against 418 m.
        assert s["surfacing_error_m"] < 0.6 * s["dr_model_only_error_m"]
        # The TTW scale: the simulator's flight model is 1/1.1 too slow; the window
        # learns it within a few percent over one dive.
        assert s["ttw_scale"] == pytest.approx(dive.truth.ttw_scale, rel=0.05)
    assert result[0]["dr_previous_dac_error_m"] is None
    assert result[1]["dr_previous_dac_error_m"] > 0
    assert "prior_error" not in result[0]


def test_the_prior_changes_the_second_dive_only(summaries):
    result, _, without = summaries
    assert without[0]["surfacing_error_m"] == result[0]["surfacing_error_m"]
    assert without[1]["surfacing_error_m"] != result[1]["surfacing_error_m"]


@pytest.mark.slow
def test_cli_writes_one_summary_per_dive(mission, summaries, tmp_path, capsys):
    _, _, without = summaries
    bags = []
    for k, dive in enumerate(mission):
        bags.append(tmp_path / f"dive{k}")
        write_dive_bag(dive.record, bags[-1])
    params = tmp_path / "params.yaml"
    params.write_text("/**:\n  ros__parameters:\n    estimator:\n      max_depth_m: 200.0\n")
    out = tmp_path / "summary.json"
    assert main(["navigate", *map(str, bags), "--prior", "none", "--params", str(params),
                 "--output", str(out)]) == 0
    data = json.loads(out.read_text())
    assert [d["dive"] for d in data["dives"]] == [0, 1]
    for got, want in zip(data["dives"], without):
        # Through a bag the ADCP velocities are float32 (1e-8 m/s): centimetres at most.
        assert got["surfacing_error_m"] == pytest.approx(want["surfacing_error_m"], abs=0.05)
    # The printed table and the JSON summary hold the same figures.
    printed = capsys.readouterr().out
    summary = data["summary"]
    assert summary["n_dives"] == 1
    window = data["dives"][1]["surfacing_error_m"]
    assert summary["window"]["median_m"] == pytest.approx(window)
    assert summary["window_median_ratio"]["previous_dac"] == pytest.approx(
        window / data["dives"][1]["dr_previous_dac_error_m"])
    assert f"{window:.0f}" in printed.splitlines()[3]
    for key in ("dr_model_only_error_m", "dr_previous_dac_error_m",
                "dr_scaled_persistence_error_m", "dr_surface_aware_error_m"):
        assert data["dives"][1][key] > 0


def test_cli_refuses_to_overwrite_an_output_unless_asked(mission, tmp_path, capsys):
    bag = tmp_path / "dive0"
    write_dive_bag(mission[0].record, bag)
    out = tmp_path / "summary.json"
    out.write_text("keep me\n")
    args = ["navigate", str(bag), "--prior", "none", "--output", str(out)]
    assert main(args) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert out.read_text() == "keep me\n"
    assert main(args + ["--overwrite"]) == 0
    assert json.loads(out.read_text())["dives"][0]["dive"] == 0


@pytest.mark.slow
def test_cli_errors_are_one_readable_line(tmp_path, capsys):
    assert main(["navigate", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err
    assert "missing" in err and "Traceback" not in err
    params = tmp_path / "bad.yaml"
    params.write_text("/**:\n  ros__parameters:\n    estimator:\n      window_s: -5\n")
    bag = tmp_path / "bag"
    write_dive_bag(simulate_mission(load_scenario("downlooking_shallow"), 1, seed=1)[0].record,
                   bag)
    assert main(["navigate", str(bag), "--params", str(params)]) == 2
    assert "window_s" in capsys.readouterr().err


@pytest.mark.parametrize("distance_km", [100.0, 1000.0])
def test_the_datum_holds_over_a_mission(mission, summaries, distance_km):
    """The same dives with the mission's start (the map datum) 0, 100 or 1000 km south:
    each dive's surfacing error is the same within 1 m, because the window re-anchors
    its datum at the first fix and at each surfacing fix (one flat plane at the start
    made the second dive's error 4.6 m shorter at 1000 km, a few percent of a dive's
    displacement)."""
    result, _, _ = summaries
    first = mission[0].record.gps_fixes[0]
    south = first.latitude_deg - distance_km / 111.2
    far = navigate_records([d.record for d in mission], CONFIG,
                           datum=(south, first.longitude_deg))
    for got, want in zip(far, result):
        assert got["surfacing_error_m"] == pytest.approx(want["surfacing_error_m"], abs=1.0)


#: `navigate`'s window surfacing errors (m) on the shared real missions, dives 1.. (the
#: later dives, with a previous dive to hand over from): bench/bench_sliding_window.py
#: --missions 3 (docs/method.md section 12).
MEASURED_REAL_SURFACING_M = {
    "sg171_ekamsat": (36, 116),
    "sg265_downward": (436, 431, 125, 477),
    "sg171_upward": (226, 155, 176, 91),
}


@pytest.mark.slow
@pytest.mark.parametrize("folder", sorted(MEASURED_REAL_SURFACING_M))
def test_real_missions_surfacing_errors_do_not_grow(seaglider_data_dir, folder):
    # Each later dive within 1.25 x measured + 20 m. The hand-over's smoother once took
    # the batch's post-dive settings (#15: Huber, q = 1e-3, 0.02 m/s) instead of the
    # window's model: ekamsat dive 1 read 77 m (this bound: 65 m), dive 2 159 m (2.3x the
    # previous-DAC baseline), the real later-dive median 200 m instead of 165 m.
    from glider_adcp_nav.io.load import load_dives

    records = load_dives(sorted((seaglider_data_dir / folder).glob("p*.nc")))
    later = [d["surfacing_error_m"] for d in navigate_records(records)[1:]]
    measured = MEASURED_REAL_SURFACING_M[folder]
    assert len(later) == len(measured)
    for k, (got, want) in enumerate(zip(later, measured), start=1):
        assert got < 1.25 * want + 20.0, (folder, k, got, want)
