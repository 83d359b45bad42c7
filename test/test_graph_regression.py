"""Regression through the real multi-process graph.

estimator_node and postdive_node run as separate processes from their console scripts
(.venv/bin, installed by `pip install -e .`), recorder_node records their outputs, and
replay_node publishes (a) a bundled simulated dive and (b) a real shared Seaglider dive
converted to a bag. Checked: every process exits 0 on SIGINT; every input message is
accounted for (received = bag count = accepted + rejected, none rejected for these clean
bags); the graph's numbers equal the offline `navigate` run and the post-dive solvers
(`process`) on the same input; and for the simulated dive, the truth.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from glider_adcp_nav.estimators.inverse import solve_two_profile_inverse
from glider_adcp_nav.estimators.mission import fix_distance_m, navigate_records
from glider_adcp_nav.estimators.sliding_window import SlidingWindowConfig
from glider_adcp_nav.estimators.statespace import solve_state_space, truncate_record
from glider_adcp_nav.geodesy import LocalTangentPlane
from glider_adcp_nav.io.bag import read_dive_bag, write_dive_bag
from glider_adcp_nav.nodes.graph import run_graph
from glider_adcp_nav.nodes.recorded import read_graph_outputs, surfacing_estimate

from conftest import REPO_ROOT

SIMULATED = REPO_ROOT / "bags" / "downlooking_shallow_seed1.mcap-bag"
SIMULATED_TRUTH = REPO_ROOT / "bags" / "downlooking_shallow_seed1_truth.nc"
#: A real dive: EKAMSAT SG171 dive 100 (505 m, 1.5 h; flight model ~1.5x too slow).
REAL_DIVE = ("sg171_ekamsat", "p1710100.nc")
#: The simulated dive is replayed as fast as the subscribers keep up (rate 0, at up to
#: 1000 messages/s into keep-all queues, put back in order by the nodes' watermark; a
#: 150 m dive with a 200 m profile grid is cheap for the window), the real one at
#: 500x real time (timed replay; the reorder window follows the rate, see nodes.graph).
#: idle_flush_s 2 s: a topic counts as silent after 2 s without a message, so a
#: process starved of CPU for a second on a loaded machine does not release early.
RATES = {"simulated": 0.0, "real": 500.0}
IDLE_S = 2.0


class Run:
    """One dive through the graph and offline. `max_depth_m`: the window's profile grid,
    a little deeper than the dive (the 1000 m default makes every update ~10x dearer)."""

    def __init__(self, bag, out, max_depth_m, rate, one_process=False, executor=""):
        self.bag = bag
        self.record, self.bag_rejected = read_dive_bag(bag)
        self.graph = run_graph(bag, out, rate=rate,
                               estimator_params={"estimator.max_depth_m": max_depth_m,
                                                 "idle_flush_s": IDLE_S},
                               postdive_params={"idle_flush_s": IDLE_S},
                               replay_params={"max_messages_per_s": 1000.0},
                               one_process=one_process, executor=executor)
        first = self.record.gps_fixes[0]
        self.datum = (first.latitude_deg, first.longitude_deg)
        self.outputs = read_graph_outputs(self.graph.recorded_bag, self.datum)
        self.surfacing = {}
        self.navigate = navigate_records(
            [self.record], SlidingWindowConfig(max_depth_m=max_depth_m),
            on_surfacing=lambda k, est: self.surfacing.setdefault(k, est))[0]


@pytest.fixture(scope="module")
def simulated(tmp_path_factory, monkeypatch_module):
    return Run(SIMULATED, tmp_path_factory.mktemp("graph_sim"), max_depth_m=200.0,
               rate=RATES["simulated"])


@pytest.fixture(scope="module")
def simulated_one_process(tmp_path_factory, monkeypatch_module):
    return Run(SIMULATED, tmp_path_factory.mktemp("graph_sim_one"), max_depth_m=200.0,
               rate=RATES["simulated"], one_process=True)


@pytest.fixture(scope="module")
def real(tmp_path_factory, seaglider_data_dir, monkeypatch_module):
    from glider_adcp_nav.io.seaglider import read_seaglider_dive

    folder, name = REAL_DIVE
    bag = tmp_path_factory.mktemp("real_bag") / name.replace(".nc", "")
    write_dive_bag(read_seaglider_dive(seaglider_data_dir / folder / name).record, bag)
    # (under rclpy's EventsExecutor, GLIDER_ADCP_NAV_EXECUTOR=events: the same checks
    # against navigate and the batch solvers as the simulated dive's default executor)
    return Run(bag, tmp_path_factory.mktemp("graph_real"), max_depth_m=600.0,
               rate=RATES["real"], executor="events")


@pytest.fixture(scope="module")
def monkeypatch_module(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("ROS_LOG_DIR", str(tmp_path_factory.mktemp("roslog")))
    mp.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    yield mp
    mp.undo()


RUNS = ("simulated", "real")


@pytest.fixture(params=RUNS)
def run(request):
    return request.getfixturevalue(request.param)


@pytest.mark.slow
def test_every_process_exits_zero_on_sigint(run):
    assert run.graph.return_codes == {"recorder": 0, "estimator": 0, "postdive": 0,
                                      "replay": 0}, run.graph.logs


def test_every_input_message_is_accounted_for(run):
    for node in ("estimator", "postdive"):
        values = {k: int(float(v)) for k, v in run.outputs.diagnostics[node]["values"].items()
                  if k.startswith(("received.", "accepted.", "rejected."))}
        for topic, sent in run.graph.input_counts.items():
            received = values.get(f"received.{topic}", 0)
            rejected = sum(n for k, n in values.items() if k.startswith(f"rejected.{topic}:"))
            assert received == sent, (node, topic)
            assert values.get(f"accepted.{topic}", 0) + rejected == received, (node, topic)
        # Clean bags: nothing malformed, nothing late (a late sample would also change the
        # numbers compared below).
        assert values["rejected.total"] == 0, (node, values)
        assert run.outputs.diagnostics[node]["values"]["held_for_ordering"] == "0"


def test_the_surfacing_estimate_equals_navigate(run):
    fix = run.record.post_dive_fix
    lat, lon, state = surfacing_estimate(run.outputs.odometry, fix)
    offline = run.surfacing[0].state
    # Same samples in the same order into the same estimator, float64 Odometry: equal but
    # for the depths of pressure samples before the first GPS fix (fallback latitude in
    # the node, the first fix's in the bag reader): ~1e-7 m, 1e-5 m allowed.
    assert state.time_s == offline.time_s
    np.testing.assert_allclose([state.east_m, state.north_m],
                               [offline.east_m, offline.north_m], atol=1e-5)
    np.testing.assert_allclose([state.velocity_east_m_s, state.velocity_north_m_s],
                               [offline.velocity_east_m_s, offline.velocity_north_m_s],
                               atol=1e-8)
    assert fix_distance_m(lat, lon, fix) == pytest.approx(run.navigate["surfacing_error_m"],
                                                          abs=1e-4)
    # The window's profile on surfacing (published with that estimate, at the fix time),
    # through a float32 PointCloud2.
    profile = next(p for p in run.outputs.window_profiles if p.time_s >= fix.time_s)
    assert profile.time_s == fix.time_s
    np.testing.assert_allclose(profile.velocity_east_m_s,
                               run.surfacing[0].profile.velocity_east_m_s,
                               atol=1e-6, equal_nan=True)


def test_the_post_dive_outputs_equal_the_batch_solvers(run):
    record = run.record
    # The node's dive ends at the first post-dive fix (what it knows on surfacing).
    dive = truncate_record(record, record.post_dive_fix.time_s)
    inverse = solve_two_profile_inverse(dive)
    got = run.outputs.dive_profiles[-1]
    assert [p.label for p in got] == ["descent", "ascent"]
    for g, w in zip(got, inverse.profiles):
        # Same record (depths at the first fix's latitude, as the bag reader): equal to the
        # float32 precision of the cloud fields (1e-7 relative of ~0.3 m/s).
        np.testing.assert_allclose(g.velocity_east_m_s, w.velocity_east_m_s, atol=1e-5,
                                   equal_nan=True)
        np.testing.assert_allclose(g.velocity_north_m_s, w.velocity_north_m_s, atol=1e-5,
                                   equal_nan=True)
    # `process` on the whole bag also uses the surface samples after that fix (drift,
    # later fixes): close, not equal (5e-4 m/s on these dives; 5e-3 leaves margin while
    # still catching a wrong dive split, which moves bins by several cm/s).
    whole = solve_two_profile_inverse(record)
    for g, w in zip(got, whole.profiles):
        np.testing.assert_allclose(g.velocity_east_m_s, w.velocity_east_m_s, atol=5e-3,
                                   equal_nan=True)
    statespace = solve_state_space(dive)
    t, east, north = run.outputs.paths[-1]
    plane = LocalTangentPlane(*run.datum)
    lat, lon = LocalTangentPlane(statespace.datum_latitude_deg,
                                 statespace.datum_longitude_deg).to_geodetic(
        statespace.track.east_m, statespace.track.north_m)
    want_e, want_n = plane.to_enu(lat, lon)
    np.testing.assert_allclose(t, statespace.track.time_s, atol=1e-6)
    # Positions in float64 Path poses (the only rounding: datum re-expression, ~1e-9 m).
    np.testing.assert_allclose(east, want_e, atol=1e-3)
    np.testing.assert_allclose(north, want_n, atol=1e-3)
    # The prior is the hand-over's: the same smoother with the surface layer w on (the
    # node's handover_surface_layer_std_m_s), the model `navigate` hands over.
    prior = run.outputs.priors[-1]
    assert prior.label == "prior"
    handing = solve_state_space(dive, SlidingWindowConfig().post_dive_config())
    np.testing.assert_allclose(prior.velocity_east_m_s, handing.profiles[0].velocity_east_m_s,
                               atol=1e-5, equal_nan=True)


def test_the_onboard_estimate_beats_dead_reckoning(simulated):
    # With the ADCP and the online TTW scale the window surfaces closer to the fix than
    # the flight model alone. Simulated (TTW 10 % slow, a 0.15 m/s tide): ~70 m vs
    # ~620 m, so half of it is a safe bound. (The real dive's figure is the estimator's
    # skill, judged in its own tests; here only graph == offline matters for it.)
    assert simulated.navigate["surfacing_error_m"] < \
        0.5 * simulated.navigate["dr_model_only_error_m"]


def test_simulated_outputs_against_truth(simulated):
    from glider_adcp_nav.io.truth import read_truth_netcdf

    truth = read_truth_netcdf(SIMULATED_TRUTH)
    descent, ascent = simulated.outputs.dive_profiles[-1]
    for profile, leg in ((descent, "descent"), (ascent, "ascent")):
        ok = np.isfinite(profile.velocity_east_m_s)
        u, v = truth.profile_at(profile.depth_m[ok], leg)
        err = np.hypot(profile.velocity_east_m_s[ok] - u, profile.velocity_north_m_s[ok] - v)
        # ADCP noise averaged over ~10 cells per bin plus the profile's absolute level
        # (set by ~10 m GPS fixes over a 0.84 h dive: ~0.005 m/s): RMS well under 0.05.
        assert np.sqrt(np.mean(err ** 2)) < 0.05, leg
    # The smoothed path against the true track (datum = true position at the pre-dive fix).
    t, east, north = simulated.outputs.paths[-1]
    plane = LocalTangentPlane(*simulated.datum)
    tlat, tlon = LocalTangentPlane(truth.datum_latitude_deg, truth.datum_longitude_deg) \
        .to_geodetic(*truth.position_at(t))
    te, tn = plane.to_enu(tlat, tlon)
    inside = (t >= truth.submerge_time_s) & (t <= truth.surface_time_s)
    rms = math.sqrt(np.mean((east[inside] - te[inside]) ** 2 + (north[inside] - tn[inside]) ** 2))
    # The smoother is pinned by 10 m fixes at both ends and the ADCP in between; a track
    # error of a few tens of metres at most mid-dive.
    assert rms < 50.0
    # The onboard surfacing estimate against the true position at the fix time.
    fix = simulated.record.post_dive_fix
    lat, lon, _state = surfacing_estimate(simulated.outputs.odometry, fix)
    true_lat, true_lon = LocalTangentPlane(truth.datum_latitude_deg, truth.datum_longitude_deg) \
        .to_geodetic(*truth.position_at(fix.time_s))
    dr = simulated.navigate["dr_model_only_error_m"]
    assert fix_distance_m(lat, lon, type(fix)(fix.time_s, float(true_lat), float(true_lon))) \
        < 0.5 * dr


def test_one_process_gives_the_outputs_of_the_multi_process_graph(simulated,
                                                                 simulated_one_process):
    """onboard_node (estimator + post-dive in one executor) against the two processes:
    the same input sequence, hence the same estimates up to the surfacing fix, the same
    dive solutions and prior. (After the fix the estimator applies the prior when it
    arrives; in a flood replay that is after some later samples, at a point that varies
    from run to run in either graph: those estimates are not compared.)"""
    one, multi = simulated_one_process, simulated
    assert one.graph.return_codes == {"recorder": 0, "onboard": 0, "replay": 0}, \
        one.graph.logs
    a, b = one.outputs, multi.outputs
    end_s = multi.record.post_dive_fix.time_s
    before = [(s1, s2) for s1, s2 in zip(a.odometry, b.odometry) if s2.time_s <= end_s]
    assert len(a.odometry) == len(b.odometry) and len(before) > 10
    for s1, s2 in before:
        assert s1.time_s == s2.time_s
        # float64 pose of the same computation on the same samples
        assert (s1.east_m, s1.north_m, s1.depth_m) == pytest.approx(
            (s2.east_m, s2.north_m, s2.depth_m), abs=1e-9)
    assert len(a.dive_profiles) == len(b.dive_profiles) == 1
    for p1, p2 in zip(a.dive_profiles[0], b.dive_profiles[0]):
        np.testing.assert_array_equal(p1.velocity_east_m_s, p2.velocity_east_m_s)
    for p1, p2 in zip(a.priors, b.priors):
        np.testing.assert_array_equal(p1.velocity_north_m_s, p2.velocity_north_m_s)
    np.testing.assert_array_equal(a.paths[-1][1], b.paths[-1][1])
    assert a.diagnostics["estimator"]["hardware_id"] == "/"
