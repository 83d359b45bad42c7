"""`glider-adcp-nav simulate`: outputs, overrides, missions and error paths."""

import numpy as np
import pytest

from glider_adcp_nav.cli import main
from glider_adcp_nav.io.bag import read_dive_bag
from glider_adcp_nav.io.truth import read_truth_netcdf
from glider_adcp_nav.simulation import load_scenario, simulate_dive


@pytest.mark.slow
def test_simulate_writes_bag_and_truth_matching_the_simulation(tmp_path, capsys):
    rc = main(["simulate", "--scenario", "downlooking_shallow", "--seed", "3",
               "--output", str(tmp_path / "out"), "--set", "max_depth_m=60",
               "--set", "seafloor_depth_m=80"])
    assert rc == 0
    bag = tmp_path / "out" / "downlooking_shallow_seed3.mcap-bag"
    record, rejected = read_dive_bag(bag)
    assert not rejected
    truth = read_truth_netcdf(tmp_path / "out" / "downlooking_shallow_seed3_truth.nc")
    expected = simulate_dive(load_scenario("downlooking_shallow").replace(
        max_depth_m=60.0, seafloor_depth_m=80.0), 3)
    assert len(record.ensembles) == len(expected.record.ensembles) > 20
    # the PointCloud2 carries float32 velocities: 1e-7 relative of < 1 m/s
    np.testing.assert_allclose(record.cell_velocity_east_m_s,
                               expected.record.cell_velocity_east_m_s, atol=1e-6)
    np.testing.assert_array_equal(truth.east_m, expected.truth.east_m)
    assert record.metadata["scenario"] == "downlooking_shallow"
    assert "mcap-bag" in capsys.readouterr().out


@pytest.mark.slow
def test_existing_output_is_refused_unless_overwrite(tmp_path, capsys):
    args = ["simulate", "--scenario", "realtime_subset", "--seed", "1", "--output",
            str(tmp_path), "--set", "max_depth_m=40", "--set", "descent_gap_depth_m=10"]
    assert main(args) == 0
    assert main(args) == 2
    assert "already exists" in capsys.readouterr().err
    assert main(args + ["--overwrite"]) == 0


@pytest.mark.slow
def test_mission_writes_one_bag_per_dive(tmp_path):
    assert main(["simulate", "--scenario", "realtime_subset", "--seed", "2", "--dives", "2",
                 "--output", str(tmp_path), "--set", "max_depth_m=40",
                 "--set", "descent_gap_depth_m=10", "--namespace", "sg171"]) == 0
    first, _ = read_dive_bag(tmp_path / "realtime_subset_seed2_dive001.mcap-bag",
                             namespace="sg171")
    second, _ = read_dive_bag(tmp_path / "realtime_subset_seed2_dive002.mcap-bag",
                              namespace="sg171")
    assert second.depths[0].time_s > first.depths[-1].time_s
    assert second.metadata["dive_number"] == "2"


@pytest.mark.parametrize("extra, message", [
    (["--set", "max_depth_m"], "FIELD=VALUE"),
    (["--set", "max_depht_m=5"], "--set max_depht_m: unknown setting"),
    (["--set", "max_depth_m=[1"], "cannot parse"),
    (["--set", "pitch_deg=80"], "--set pitch_deg"),
    (["--dives", "0"], "--dives"),
    (["--seed", "-4"], "seed"),
    (["--scenario", "atlantis"], "neither a scenario name"),
])
def test_bad_arguments_exit_2_with_one_line(tmp_path, capsys, extra, message):
    assert main(["simulate", "--output", str(tmp_path)] + extra) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_help_lists_every_named_scenario():
    import argparse

    from glider_adcp_nav.cli import simulate
    from glider_adcp_nav.simulation import SCENARIO_NAMES

    parser = argparse.ArgumentParser()
    simulate.add_arguments(parser)
    text = " ".join(parser.format_help().split())
    for name in SCENARIO_NAMES:
        assert name in text
