"""The surfacing-fix gate (`input_checks.SurfacingPrediction`, issue #14 item 3): a fix
after a dive far from the dead-reckoned prediction is rejected with one reason in the
gate, the window and navigate; real fixes of every shared real dive pass."""

from __future__ import annotations

import dataclasses
import heapq
import math
from pathlib import Path

import numpy as np
import pytest

from glider_adcp_nav.dive import DiveRecord
from glider_adcp_nav.estimators import window_state
from glider_adcp_nav.estimators.mission import navigate_records
from glider_adcp_nav.estimators.sliding_window import SlidingWindowConfig
from glider_adcp_nav.geodesy import LocalTangentPlane
from glider_adcp_nav.input_checks import InputCheckConfig, InputGate, Rejection
from glider_adcp_nav.io.load import load_dives
from glider_adcp_nav.simulation import load_scenario, simulate_mission

REASON = Rejection.FIX_DISAGREES_WITH_PREDICTION
#: The dives reach 150 m: a 200 m grid keeps the window small (as test_navigate).
WINDOW = SlidingWindowConfig(max_depth_m=200.0)


def moved(fix, east_m: float, north_m: float):
    lat, lon = LocalTangentPlane(fix.latitude_deg, fix.longitude_deg).to_geodetic(east_m,
                                                                                  north_m)
    return dataclasses.replace(fix, latitude_deg=float(lat), longitude_deg=float(lon))


def with_post_fix_moved(record: DiveRecord, north_m: float) -> DiveRecord:
    post = record.post_dive_fix
    fixes = tuple(moved(f, 0.0, north_m) if f is post else f for f in record.gps_fixes)
    return dataclasses.replace(record, gps_fixes=fixes)


def _keyed(k, record):  # a function, so that each generator keeps its own k
    return ((t, k, i, s, x) for i, (t, s, x) in enumerate(record.iter_samples()))


def run_gate(records, config=None) -> list[tuple]:
    """(fix, verdict) of every GPS fix of `records` through one InputGate, in time order."""
    gate = InputGate(config or InputCheckConfig())
    keyed = [_keyed(k, r) for k, r in enumerate(records)]
    out = []
    for _t, _k, _i, stream, sample in heapq.merge(*keyed):
        verdict = gate.check(stream, sample)
        if stream == "gps_fixes":
            out.append((sample, verdict))
        if verdict.reason is None:
            gate.accept(stream, sample, verdict)
    return out


@pytest.fixture(scope="module")
def mission():
    """Two consecutive short simulated dives (0.84 h, 150 m), three fixes at each end."""
    return [d.record for d in simulate_mission(load_scenario("downlooking_shallow"), 2,
                                               seed=5)]


def test_real_fixes_of_a_simulated_mission_pass(mission):
    reasons = [v.reason for _f, v in run_gate(mission)]
    assert reasons.count(REASON) == 0


def test_a_3_km_error_on_the_second_post_dive_fix_is_rejected(mission):
    bad = with_post_fix_moved(mission[1], 3000.0)
    verdicts = run_gate([mission[0], bad])
    rejected = [f for f, v in verdicts if v.reason is REASON]
    assert rejected == [bad.post_dive_fix]
    # the next fix at the surface is the good one, and it is accepted
    after = [v for f, v in verdicts if f.time_s > bad.post_dive_fix.time_s]
    assert after and all(v.reason is None for v in after)


def test_the_first_dive_has_only_the_current_a_glider_can_meet(mission):
    """Without a previous dive's DAC the bound is max_depth_mean_current_m_s x duration:
    3 km passes on a 0.84 h dive (it would need 1 m/s), 10 km does not."""
    for north_m, caught in ((3000.0, False), (10_000.0, True)):
        verdicts = run_gate([with_post_fix_moved(mission[0], north_m)])
        assert any(v.reason is REASON for _f, v in verdicts) is caught, north_m


def test_a_tighter_floor_rejects_and_a_looser_one_accepts(mission):
    """The bound is what decides (a test that fails if the floor is not used)."""
    bad = [mission[0], with_post_fix_moved(mission[1], 1000.0)]
    tight = InputCheckConfig(surfacing_current_change_m_s=0.05)
    loose = InputCheckConfig(surfacing_current_change_m_s=1.0)
    assert any(v.reason is REASON for _f, v in run_gate(bad, tight))
    assert not any(v.reason is REASON for _f, v in run_gate(bad, loose))


def test_two_agreeing_fixes_overrule_the_prediction(mission):
    """A current change beyond the bound moves every fix after the dive alike: the second
    such fix that agrees with the first is accepted (the dive is not lost)."""
    post = mission[1].post_dive_fix
    fixes = tuple(moved(f, 0.0, 3000.0) if f.time_s >= post.time_s else f
                  for f in mission[1].gps_fixes)
    verdicts = run_gate([mission[0], dataclasses.replace(mission[1], gps_fixes=fixes)])
    after = [v.reason for f, v in verdicts if f.time_s >= post.time_s]
    assert after[0] is REASON and after[1] is None


def test_the_gate_state_survives_a_checkpoint(mission):
    gate = InputGate(InputCheckConfig())
    for _t, stream, sample in mission[0].iter_samples():
        if gate.check(stream, sample).reason is None:
            gate.accept(stream, sample)
    arrays = window_state.to_arrays({"gate": gate})
    back = window_state.from_arrays(arrays)["gate"]
    assert back.surfacing.dive_current_m_s == pytest.approx(gate.surfacing.dive_current_m_s)
    assert back.surfacing.dive_current_m_s is not None


@pytest.mark.slow
def test_navigate_rejects_the_bad_fix_and_ends_the_dive_at_the_next_good_one(mission):
    bad = [mission[0], with_post_fix_moved(mission[1], 3000.0)]
    summaries = navigate_records(bad, WINDOW)
    assert summaries[1]["rejected"].get(f"gps_fixes:{REASON.value}") == 1
    clean = navigate_records(mission, WINDOW)
    # judged at the next fix, 240 s later: the error is that of a good fix, not 3 km
    assert summaries[1]["surfacing_error_m"] < clean[1]["surfacing_error_m"] + 200.0
    assert summaries[1]["surfacing_error_m"] < 1000.0


def test_every_fix_of_the_shared_real_dives_passes(seaglider_data_dir: Path):
    """0 false rejections over the 13 real dives (3 missions, incl. the EKAMSAT ones)."""
    n_fixes = 0
    for folder in ("sg171_upward", "sg265_downward", "sg171_ekamsat"):
        records = load_dives(sorted((seaglider_data_dir / folder).glob("p*.nc")))
        verdicts = run_gate(records)
        n_fixes += len(verdicts)
        assert [f.time_s for f, v in verdicts if v.reason is REASON] == [], folder
    assert n_fixes >= 13 * 2


def test_a_3_km_error_on_a_real_ekamsat_fix_is_caught(seaglider_data_dir: Path):
    records = load_dives(sorted((seaglider_data_dir / "sg171_ekamsat").glob("p*.nc")))
    for north_m in (3000.0, -3000.0):
        bad = records[:1] + [with_post_fix_moved(records[1], north_m)] + records[2:]
        rejected = [f for f, v in run_gate(bad) if v.reason is REASON]
        assert len(rejected) == 1 and math.isclose(rejected[0].time_s,
                                                    records[1].post_dive_fix.time_s)
    assert np.isfinite(records[1].post_dive_fix.latitude_deg)


def test_a_dive_with_lost_ttw_gives_no_dac_and_no_false_rejection(mission):
    """Half of the first dive's TTW samples lost (a replay's `late` rejections): its DAC
    would be wrong, so none is learned and the next dive gets the broad bound."""
    t0, t1 = mission[0].submerged_interval_s
    kept = tuple(s for s in mission[0].ttw if not t0 < s.time_s < 0.5 * (t0 + t1))
    lossy = dataclasses.replace(mission[0], ttw=kept)
    gate = InputGate(InputCheckConfig())
    verdicts = []
    for _t, _k, _i, stream, sample in heapq.merge(_keyed(0, lossy), _keyed(1, mission[1])):
        verdict = gate.check(stream, sample)
        if stream == "gps_fixes":
            verdicts.append(verdict.reason)
            if sample is mission[1].gps_fixes[0]:
                assert gate.surfacing.dive_current_m_s is None
        if verdict.reason is None:
            gate.accept(stream, sample, verdict)
    assert REASON not in verdicts
    assert gate.surfacing.dive_current_m_s is not None   # the complete second dive's
