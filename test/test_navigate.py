"""`glider-adcp-nav navigate`: the sliding window offline over consecutive dives."""

from __future__ import annotations

import dataclasses
import json
from collections import Counter
from pathlib import Path

import netCDF4
import numpy as np
import pytest

from glider_adcp_nav.cli import main
from glider_adcp_nav.estimators.mission import mission_summary, navigate_records
from glider_adcp_nav.estimators.sliding_window import SlidingWindowConfig
from glider_adcp_nav.io.bag import write_dive_bag
from glider_adcp_nav.simulation import load_scenario, simulate_mission

#: The dives reach 150 m: a 200 m profile grid instead of the default 1000 m keeps the
#: window small (and the tests fast) without changing the model above 200 m.
CONFIG = SlidingWindowConfig(max_depth_m=200.0)
BAG = Path(__file__).resolve().parents[1] / "bags" / "downlooking_shallow_seed1.mcap-bag"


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
    """The window re-anchors its datum at the first fix and at each surfacing fix, so a
    dive is always within a dive of its datum, where the tangent plane is exact. One
    flat plane at a mission start 100 or 1000 km south (a datum fixed there, as the
    node's datum_*_deg parameters fix it) puts each dive's surfacing error metres off at
    1000 km (the plane stretches east by ~1.2 %): the following datum holds the errors
    of the dive's own plane to 1 m."""
    result, _, _ = summaries
    records = [d.record for d in mission]
    first = records[0].gps_fixes[0]
    south = first.latitude_deg - distance_km / 111.2
    far = SlidingWindowConfig(max_depth_m=200.0, max_datum_distance_m=2e6)
    fixed_far = navigate_records(records, far, datum=(south, first.longitude_deg))
    own_plane = navigate_records(records, CONFIG,
                                 datum=(first.latitude_deg, first.longitude_deg))
    shift = [abs(f["surfacing_error_m"] - o["surfacing_error_m"])
             for f, o in zip(fixed_far, own_plane)]
    if distance_km == 1000.0:
        assert max(shift) > 1.0     # what following the glider avoids
    for got, want in zip(result, own_plane):
        assert got["surfacing_error_m"] == pytest.approx(want["surfacing_error_m"], abs=1.0)


def test_a_fixed_datum_judges_the_fixes_as_the_node_does(mission, tmp_path, capsys):
    """`navigate --params` with datum_*_deg keeps that datum (the estimator node does not
    move a datum fixed by parameter): fixes farther than max_datum_distance_m from it
    are rejected and counted, as on the vehicle."""
    bag = tmp_path / "dive0"
    write_dive_bag(mission[0].record, bag)
    params = tmp_path / "far.yaml"
    params.write_text("/**:\n  ros__parameters:\n    datum_latitude_deg: 0.0\n"
                      "    datum_longitude_deg: 0.0\n")
    out = tmp_path / "far.json"
    assert main(["navigate", str(bag), "--prior", "none", "--params", str(params),
                 "--output", str(out)]) == 0
    dive = json.loads(out.read_text())["dives"][0]
    assert dive["rejected"].get("gps_fixes:far_from_datum", 0) >= 2, dive["rejected"]
    assert dive["surfacing_error_m"] is None
#: `navigate`'s window surfacing errors (m) on the shared real missions, dives 1.. (the
#: later dives, with a previous dive to hand over from): bench/bench_sliding_window.py
#: --missions 3 (docs/method.md section 12).
MEASURED_REAL_SURFACING_M = {
    "sg171_ekamsat": (36, 116),
    # (dive 1 follows p2650001, whose ascent is not recorded: 436 m while the estimators
    # took that span as drifting with the water at 51 m, 596 m since its TTW displacement
    # is unknown, docs/method.md section 12)
    "sg265_downward": (596, 431, 125, 477),
    "sg171_upward": (226, 155, 176, 91),
}
#: ... and how many of their east and north errors the window's 95 % intervals hold
#: (within 1.96 sigma; 4 / 5 / 5 of them before the level's change was in the
#: reported covariance, docs/method.md §6 "Reported uncertainty").
MEASURED_REAL_WITHIN_95 = {"sg171_ekamsat": 4, "sg265_downward": 6, "sg171_upward": 7}


@pytest.mark.slow
@pytest.mark.parametrize("folder", sorted(MEASURED_REAL_SURFACING_M))
def test_real_missions_surfacing_errors_do_not_grow(seaglider_data_dir, folder):
    # Each later dive within 1.25 x measured + 20 m. The hand-over's smoother once took
    # the batch's post-dive settings (#15: Huber, q = 1e-3, 0.02 m/s) instead of the
    # window's model: ekamsat dive 1 read 77 m (this bound: 65 m), dive 2 159 m (2.3x the
    # previous-DAC baseline), the real later-dive median 200 m instead of 165 m.
    from glider_adcp_nav.io.load import load_dives

    records = load_dives(sorted((seaglider_data_dir / folder).glob("p*.nc")))
    dives = navigate_records(records)
    later = [d["surfacing_error_m"] for d in dives[1:]]
    measured = MEASURED_REAL_SURFACING_M[folder]
    assert len(later) == len(measured)
    for k, (got, want) in enumerate(zip(later, measured), start=1):
        assert got < 1.25 * want + 20.0, (folder, k, got, want)
    interval = mission_summary(dives)["window_interval"]
    assert interval["components"] == 2 * len(measured)
    assert interval["within_95"] >= MEASURED_REAL_WITHIN_95[folder], (folder, interval)


def _combined(records):
    from glider_adcp_nav.cli.convert import combine_records

    record, _removed = combine_records(records)
    return record


def test_a_record_of_several_dives_splits_into_them(mission):
    from glider_adcp_nav.dive import STREAMS
    from glider_adcp_nav.estimators.mission import split_dives

    records = [d.record for d in mission]
    parts = split_dives(_combined(records))
    assert len(parts) == len(records)
    for k, (part, record) in enumerate(zip(parts, records)):
        assert part.pre_dive_fix == record.pre_dive_fix
        assert part.post_dive_fix == record.post_dive_fix
        assert part.submerged_interval_s == record.submerged_interval_s
        assert part.metadata["dive_in_input"] == f"{k + 1}/2"
        for stream in STREAMS:  # every sample of the dive, and the surface around it
            assert {s.time_s for s in getattr(record, stream)} <= \
                {s.time_s for s in getattr(part, stream)}, (k, stream)
    # the surface interval between the dives is in both: after dive 1, before dive 2
    between = [f.time_s for f in parts[1].gps_fixes if f.time_s <= records[1].pre_dive_fix.time_s]
    assert between == [f.time_s for f in parts[0].gps_fixes
                       if f.time_s >= records[0].post_dive_fix.time_s]
    assert split_dives(records[0]) == [records[0]]  # one dive: as it is
    # a dive begun at the end of the recording is a dive (with no post-dive fix)
    under_way = _combined([records[0], dataclasses.replace(
        records[1], gps_fixes=records[1].gps_fixes[:3])])
    last = split_dives(under_way)[-1]
    assert last.post_dive_fix is None and last.max_depth_m > 10.0
    # a fix from under water (refused by the nodes' input gate) ends nothing
    one = records[0]
    deep = next(d for d in one.depths if d.depth_m > 50.0)
    stray = dataclasses.replace(one.gps_fixes[0], time_s=deep.time_s + 1.0)
    with_stray = dataclasses.replace(one, gps_fixes=tuple(sorted(
        one.gps_fixes + (stray,), key=lambda f: f.time_s)))
    assert split_dives(with_stray) == [with_stray]
    # per-dive metadata of another count than the parts: left out, not misattributed
    listed = dataclasses.replace(_combined(records), metadata={"dive": "7,8,9", "glider": "5"})
    assert [("dive" in p.metadata, p.metadata["glider"]) for p in split_dives(listed)] == \
        [(False, "5"), (False, "5")]


def test_a_recording_that_stops_early_in_a_descent_keeps_its_last_dive(mission):
    from glider_adcp_nav.io.load import LoadedDive, dives_of

    records = [d.record for d in mission]
    # the second dive's first 200 s after its pre-dive fix: a descent (its ADCP not
    # recording yet)
    cut = records[1].pre_dive_fix.time_s + 200.0
    start = dataclasses.replace(records[1], ensembles=(), **{
        name: tuple(x for x in getattr(records[1], name) if x.time_s <= cut)
        for name in ("depths", "attitudes", "ttw", "gps_fixes")})
    assert start.max_depth_m > 10.0 and not start.ensembles
    loaded = LoadedDive(Path("rec.mcap-bag"), _combined([records[0], start]), Counter())
    (dive,) = dives_of(loaded)
    assert dive.record.post_dive_fix == records[0].post_dive_fix
    assert dive.record.submerged_interval_s == records[0].submerged_interval_s
    (warning,) = dive.warnings
    assert "in another descent" in warning and "not processed" in warning


def test_process_takes_a_recording_s_dive_without_its_adcp_less_tail(mission, tmp_path,
                                                                      capsys):
    records = [d.record for d in mission]
    cut = records[1].pre_dive_fix.time_s + 200.0
    start = dataclasses.replace(records[1], ensembles=(), **{
        name: tuple(x for x in getattr(records[1], name) if x.time_s <= cut)
        for name in ("depths", "attitudes", "ttw", "gps_fixes")})
    bag = tmp_path / "rec.mcap-bag"
    write_dive_bag(_combined([records[0], start]), bag)
    summary = tmp_path / "s.json"
    assert main(["process", str(bag), "-o", str(tmp_path / "x.nc"), "-q", "--summary-json",
                 str(summary), "--cv-folds", "3"]) == 0
    assert "in another descent" in capsys.readouterr().err
    assert json.loads(summary.read_text())["status"] == "ok"  # the post-dive fix is found


def test_end_times_are_the_streaming_detectors():
    """`DiveEndDetector.end_times` (fix by fix) against the detector fed every sample in
    `iter_samples` order, skipping fixes from under water, on combined simulated dives
    with fixes added at random times (some on depth stamps)."""
    import numpy as np

    from glider_adcp_nav.estimators.mission import DiveEndDetector
    from glider_adcp_nav.estimators.state_space_model import gps_usable

    def streamed(record, threshold):
        detector, last, ends = DiveEndDetector(threshold), None, []
        for t, stream, sample in record.iter_samples():
            if stream == "depths":
                last = (t, sample.depth_m)
            if stream == "gps_fixes" and last is not None \
                    and not gps_usable(last[1], t - last[0]):
                continue
            if detector.observe(stream, sample):
                ends.append(t)
        return ends

    rng = np.random.default_rng(3)
    base = _combined([d.record for d in simulate_mission(load_scenario("downlooking_shallow"),
                                                         2, seed=2)])
    depth_t = base.depth_time_s
    for _ in range(12):
        extra = rng.choice(depth_t, 4) + rng.choice([0.0, 1e-6, -1e-6, 3.0], 4)
        times = {f.time_s for f in base.gps_fixes}
        fixes = base.gps_fixes + tuple(
            dataclasses.replace(base.gps_fixes[0], time_s=float(t))
            for t in extra if t not in times)
        record = dataclasses.replace(base, gps_fixes=tuple(sorted(fixes,
                                                                   key=lambda f: f.time_s)))
        for threshold in (0.5, 10.0, 60.0):
            assert DiveEndDetector(threshold).end_times(record) == streamed(record, threshold)


@pytest.mark.slow
def test_navigate_and_process_take_a_bag_of_several_dives(mission, tmp_path, capsys):
    from glider_adcp_nav.estimators.mission import split_dives

    combined = tmp_path / "m" / "both.mcap-bag"
    combined.parent.mkdir()
    record = _combined([d.record for d in mission])
    write_dive_bag(record, combined)
    single = []  # each dive as the split gives it, in a bag of its own
    for k, part in enumerate(split_dives(record)):
        single.append(tmp_path / f"dive{k}.mcap-bag")
        write_dive_bag(part, single[-1])
    outs = []
    for inputs in ([combined], single):
        outs.append(tmp_path / f"n{len(outs)}.json")
        assert main(["navigate", *map(str, inputs), "--prior", "none", "--output",
                     str(outs[-1])]) == 0
    got, want = (json.loads(o.read_text())["dives"] for o in outs)
    assert len(got) == 2 and [d["surfacing_error_m"] for d in got] == \
        pytest.approx([d["surfacing_error_m"] for d in want], abs=1e-6)
    # process: a product per dive, the same as each dive's own bag gives
    assert main(["process", str(combined.parent), "-o", str(tmp_path / "p"), "-q"]) == 0
    assert "2 of 2 dives done" in capsys.readouterr().out
    for k, bag in enumerate(single):
        assert main(["process", str(bag), "-o", str(tmp_path / f"s{k}.nc"), "-q"]) == 0
        with netCDF4.Dataset(tmp_path / "p" / f"both_dive{k + 1}_inverse2.nc") as a, \
                netCDF4.Dataset(tmp_path / f"s{k}.nc") as b:
            # (a bag's depths use its first fix's latitude: 1e-7 m/s here)
            for name in ("u", "v", "u_std", "latitude"):
                assert np.allclose(a[name][:], b[name][:], rtol=0, atol=1e-6,
                                   equal_nan=True), name
    assert main(["process", str(combined.parent), "-o", str(tmp_path / "p"), "-q"]) == 0
    assert "2 of 2 dives done" in capsys.readouterr().out  # done before, each
    # one output file cannot hold two dives: refused as a usage error, saying what to do
    assert main(["process", str(combined), "-o", str(tmp_path / "x.nc"), "-q"]) == 2
    assert "holds 2 dives" in capsys.readouterr().err


def test_navigate_refuses_dives_out_of_order_or_of_two_gliders(mission, tmp_path, capsys):
    bags = []
    for k, dive in enumerate(mission):
        bags.append(tmp_path / f"dive{k}.mcap-bag")
        write_dive_bag(dive.record, bags[-1])
    assert main(["navigate", str(bags[1]), str(bags[0])]) == 2
    assert "give the dives in time order" in capsys.readouterr().err
    other = tmp_path / "other.mcap-bag"
    record = mission[1].record
    write_dive_bag(dataclasses.replace(record, metadata=dict(record.metadata, glider="999")),
                   other)
    first = mission[0].record
    write_dive_bag(dataclasses.replace(first, metadata=dict(first.metadata, glider="171")),
                   tmp_path / "g171.mcap-bag")
    assert main(["navigate", str(tmp_path / "g171.mcap-bag"), str(other)]) == 2
    assert "gliders 171, 999" in capsys.readouterr().err


def test_a_parameter_file_in_another_shape_or_with_a_misspelt_section_is_refused(tmp_path):
    from glider_adcp_nav.errors import DataFileError
    from glider_adcp_nav.estimators.sliding_window import SlidingWindowConfig
    from glider_adcp_nav.nodes.params import config_from_params

    flat = tmp_path / "flat.yaml"
    flat.write_text("adcp_cell_noise_m_s: 0.02\n")
    with pytest.raises(DataFileError, match="not in the --params-file format: top-level "
                                            "key 'adcp_cell_noise_m_s'"):
        config_from_params(flat, SlidingWindowConfig, "estimator.")
    misspelt = tmp_path / "misspelt.yaml"
    for text in ("estimatr:\n      window_s: 200.0\n", "estimatr.window_s: 200.0\n"):
        misspelt.write_text("/**:\n  ros__parameters:\n    " + text)  # nested, dotted
        with pytest.raises(DataFileError, match="unknown section.*'estimatr' .*estimator"):
            config_from_params(misspelt, SlidingWindowConfig, "estimator.")
    # rclpy's own nested parameters stay allowed (docs/topics.md: QoS overrides)
    qos = tmp_path / "qos.yaml"
    qos.write_text("/**:\n  ros__parameters:\n    qos_overrides:\n      /sg171/adcp/ensemble:"
                   "\n        subscription: {reliability: reliable}\n    estimator:\n"
                   "      window_s: 200.0\n")
    assert config_from_params(qos, SlidingWindowConfig, "estimator.").window_s == 200.0


def test_navigate_takes_the_estimator_node_s_parameters_as_the_node_does(tmp_path, capsys):
    """The entries addressed to the estimator node only (config/postdive.yaml is
    refused, not silently ignored); its top-level keys checked and those with an
    offline meaning used; the post-dive node's names warned about as unused."""
    from glider_adcp_nav.cli.navigate import _from_params

    repo = Path(__file__).resolve().parents[1]
    assert main(["navigate", str(BAG), "--params", str(repo / "config" / "postdive.yaml")]) == 2
    assert "no parameters addressed to the estimator node" in capsys.readouterr().err
    shared = tmp_path / "both.yaml"
    shared.write_text("/**:\n  ros__parameters:\n    use_sim_time: true\n"
                      "    end_of_dive_depth_m: 60.0\n    prior_method: inverse2\n"
                      "    datum_latitude_deg: 47.5\n    datum_longitude_deg: -122.5\n"
                      "    statespace:\n      depth_bin_m: 5.0\n"
                      "/**/postdive:\n  ros__parameters:\n    estimator:\n"
                      "      window_s: 100.0\n"
                      "/sg171/estimator:\n  ros__parameters:\n    estimator:\n"
                      "      window_s: 200.0\n")
    window, options = _from_params(shared)
    assert window.window_s == 200.0  # the postdive node's entry is not the estimator's
    assert options == {"end_of_dive_depth_m": 60.0, "datum": (47.5, -122.5)}
    err = capsys.readouterr().err
    assert "prior_method is a parameter of the postdive node: not used" in err
    assert "section statespace is the postdive node's: not used" in err
    typo = tmp_path / "typo.yaml"
    typo.write_text("/**:\n  ros__parameters:\n    end_of_dive_depht_m: 60.0\n")
    assert main(["navigate", str(BAG), "--params", str(typo)]) == 2
    assert "end_of_dive_depht_m: unknown setting" in capsys.readouterr().err


def test_a_vehicle_s_parameter_file_is_read_and_a_fleet_s_refused(tmp_path):
    """Entries for one namespace (a vehicle's file, `/sg171/estimator:`) are read with
    the wildcard ones; a file for several gliders does not say which one navigate is."""
    from glider_adcp_nav.cli.navigate import _from_params
    from glider_adcp_nav.errors import DataFileError

    entry = "{}:\n  ros__parameters:\n    estimator:\n      window_s: {}\n"
    one = tmp_path / "sg171.yaml"
    one.write_text(entry.format("/**", 100.0) + entry.format("/sg171/estimator", 200.0))
    assert _from_params(one)[0].window_s == 200.0
    fleet = tmp_path / "fleet.yaml"
    fleet.write_text(entry.format("/sg171/estimator", 200.0)
                     + entry.format("/sg172/estimator", 900.0))
    with pytest.raises(DataFileError, match="several namespaces .*/sg171, /sg172"):
        _from_params(fleet)
    other = tmp_path / "other_node.yaml"
    other.write_text(entry.format("/sg171/postdive", 200.0))
    with pytest.raises(DataFileError, match="no parameters addressed to the estimator"):
        _from_params(other)
    typo = tmp_path / "typo.yaml"
    typo.write_text(entry.format("/**", 100.0).replace("window_s", "window_sz"))
    with pytest.raises(DataFileError, match=r"estimator\.window_sz: unknown setting") as info:
        _from_params(typo)
    assert "SlidingWindowConfig" not in str(info.value)
    nested = tmp_path / "nested.yaml"
    nested.write_text("/**:\n  ros__parameters:\n    estimator:\n      forecast:\n"
                      "        model: trend\n")
    with pytest.raises(DataFileError, match="estimator.forecast is a section, but"):
        _from_params(nested)


def test_dotted_parameter_names_configure_the_window_as_nested_ones_do(tmp_path):
    # rcl reads `estimator.window_s: 200.0` as the parameter estimator.window_s (checked
    # with the PyPI rclpy): navigate used to ignore that form without a word
    from glider_adcp_nav.errors import DataFileError
    from glider_adcp_nav.estimators.sliding_window import SlidingWindowConfig
    from glider_adcp_nav.nodes.params import config_from_params

    dotted = tmp_path / "dotted.yaml"
    dotted.write_text("/**:\n  ros__parameters:\n    estimator.window_s: 200.0\n"
                      "/**/estimator:\n  ros__parameters:\n    estimator:\n"
                      "      max_gap_s: 5000.0\n")
    config = config_from_params(dotted, SlidingWindowConfig, "estimator.")
    assert (config.window_s, config.max_gap_s) == (200.0, 5000.0)
    clash = tmp_path / "clash.yaml"
    clash.write_text("/**:\n  ros__parameters:\n    estimator: 1.0\n"
                     "    estimator.window_s: 200.0\n")
    with pytest.raises(DataFileError, match="both a value and a section"):
        config_from_params(clash, SlidingWindowConfig, "estimator.")
