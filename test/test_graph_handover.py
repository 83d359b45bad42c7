"""The hand-over through the real multi-process graph on a real mission (#13).

Three consecutive EKAMSAT SG171 dives (100-102, ~505 m, 1.5 h each) as one bag, replayed
at 500x through estimator_node + postdive_node (separate processes): at each surfacing
the post-dive node publishes prior_profile + prior_handover and the estimator applies
both through `hand_over`. The graph's surfacing errors equal the offline `navigate`
run's (which hands the window a whole `Handover` in process): the two paths hand over
the same things. Conditions that make them comparable: the post-dive smoother has the
surface-layer unknown navigate's has (`SlidingWindowConfig.post_dive_config`), and the
estimator's reorder window (measurement time) outlasts a post-dive solve at 500x, so the
hand-over is applied at the fix, as offline, not after later samples.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from glider_adcp_nav.dive import STREAMS, DiveRecord
from glider_adcp_nav.estimators.mission import fix_distance_m, navigate_records
from glider_adcp_nav.estimators.sliding_window import SlidingWindowConfig
from glider_adcp_nav.io.bag import write_dive_bag
from glider_adcp_nav.nodes.graph import run_graph
from glider_adcp_nav.nodes.recorded import read_graph_outputs, surfacing_estimate

DIVES = ("p1710100.nc", "p1710101.nc", "p1710102.nc")
MAX_DEPTH_M = 600.0
#: 3000 s of measurement time = 6 s of wall time at 500x: longer than a post-dive solve.
REORDER_WINDOW_S = 3000.0


@pytest.fixture(scope="module")
def mission(tmp_path_factory, seaglider_data_dir):
    import os

    from glider_adcp_nav.io.seaglider import read_seaglider_dive

    records = [read_seaglider_dive(seaglider_data_dir / "sg171_ekamsat" / name).record
               for name in DIVES]
    combined, _shared = DiveRecord.from_unsorted(
        **{s: [x for r in records for x in getattr(r, s)] for s in STREAMS})
    bag = tmp_path_factory.mktemp("mission_bag") / "sg171_100_102"
    write_dive_bag(combined, bag)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    config = SlidingWindowConfig(max_depth_m=MAX_DEPTH_M)
    graph = run_graph(
        bag, tmp_path_factory.mktemp("graph_mission"), rate=500.0,
        estimator_params={"estimator.max_depth_m": MAX_DEPTH_M, "idle_flush_s": 2.0,
                          "reorder_window_s": REORDER_WINDOW_S},
        # the post-dive node's defaults: its hand-over solve is navigate's model
        postdive_params={"idle_flush_s": 2.0},
        replay_params={"max_messages_per_s": 1000.0})
    first = combined.gps_fixes[0]
    outputs = read_graph_outputs(graph.recorded_bag, (first.latitude_deg, first.longitude_deg))
    return records, outputs, navigate_records(records, config)


@pytest.mark.slow
def test_every_dive_hands_over_profile_and_scalars(mission):
    records, outputs, _ = mission
    values = outputs.diagnostics["estimator"]["values"]
    assert len(outputs.handovers) == len(records) == len(outputs.priors)
    assert [h.time_s for h in outputs.handovers] == [p.time_s for p in outputs.priors]
    # The flight model is ~1.5x too slow on these dives: a far from 1, w measured.
    assert all(1.3 < abs(h.ttw_scale) < 1.8 and h.surface_layer is not None
               for h in outputs.handovers)
    assert values["handovers_received"] == str(len(records))
    assert values["priors_without_handover"] == "0"
    assert values["priors_after_later_samples"] == "0"
    assert values["rejected.total"] == "0"
    # the across-dive level model as it stands after the last hand-over (3 hours of
    # hand-overs: no tide fitted yet, so the covariance carries the walk seen, less what
    # the prior's age inflation carries -- on these dives nothing is left)
    assert values["level.forecast_model"] == "tidal"
    assert values["level.handovers_held"] == str(len(records))
    assert values["level.changes_seen"] == str(len(records) - 1)
    seen = float(values["level.observed_walk_m_s_per_sqrt_h"])
    carried = SlidingWindowConfig().prior_drift_m_s_per_sqrt_h
    assert 0 < seen and float(values["level.walk_m_s_per_sqrt_h"]) == pytest.approx(
        math.sqrt(max(seen ** 2 - carried ** 2, 0.0)), abs=1e-8)


@pytest.mark.slow
def test_the_graphs_surfacing_errors_follow_navigate(mission):
    """Same samples in the same order, the same hand-overs at the same fixes: the
    surfacing errors agree to 1 mm (they differ by ~1e-5 m: the depths of the pressure
    samples before the first fix, and float32/float64 round trips of the messages)."""
    records, outputs, navigate = mission
    for k, record in enumerate(records):
        fix = record.post_dive_fix
        lat, lon, _state = surfacing_estimate(outputs.odometry, fix)
        graph = fix_distance_m(lat, lon, fix)
        print(f"dive {k}: surfacing error graph {graph:.4f} m, navigate "
              f"{navigate[k]['surfacing_error_m']:.4f} m")  # the figure (pytest -s)
        assert graph == pytest.approx(navigate[k]["surfacing_error_m"], abs=1e-3), k
        # ... and so do their stds, which after a hand-over hold the level's change
        # (the window learns it from the profiles handed over, either way)
        std = math.sqrt(0.5 * np.trace(_state.covariance[:2, :2]))
        assert std == pytest.approx(navigate[k]["window_std_m"], rel=1e-4), k
