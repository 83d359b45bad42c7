"""`glider-adcp-nav process`: products from a simulated dive bag; product I/O; loading."""

import json

import netCDF4
import numpy as np
import pytest

from glider_adcp_nav.cli import main
from glider_adcp_nav.errors import DataFileError
from glider_adcp_nav.estimators.inverse import InverseConfig, solve_two_profile_inverse
from glider_adcp_nav.io.bag import write_dive_bag
from glider_adcp_nav.io.load import load_dives
from glider_adcp_nav.io.products import (
    read_solution_netcdf,
    solution_summary,
    write_solution_netcdf,
)
from glider_adcp_nav.io.truth import write_truth_netcdf
from glider_adcp_nav.simulation import load_scenario, simulate_dive


@pytest.fixture(scope="module")
def sim():
    return simulate_dive(load_scenario("realtime_subset"), 7)


@pytest.fixture(scope="module")
def bag_and_truth(sim, tmp_path_factory):
    d = tmp_path_factory.mktemp("dive")
    bag = d / "dive.mcap-bag"
    write_dive_bag(sim.record, bag)
    truth = d / "truth.nc"
    write_truth_netcdf(sim.truth, truth)
    return bag, truth


@pytest.mark.parametrize("method,n_profiles", [("inverse", 1), ("inverse2", 2),
                                               ("statespace", 2)])
@pytest.mark.slow
def test_process_writes_cf_product_summary_and_plot(bag_and_truth, tmp_path, capsys,
                                                    method, n_profiles):
    bag, truth = bag_and_truth
    out, summary, plot = tmp_path / "out.nc", tmp_path / "s.json", tmp_path / "p.png"
    rc = main(["process", str(bag), "--method", method, "--output", str(out),
               "--summary-json", str(summary), "--plot", str(plot), "--truth", str(truth)])
    assert rc == 0
    assert "profile RMSE" in capsys.readouterr().out
    with netCDF4.Dataset(out) as ds:
        assert ds.Conventions.split(", ") == ["CF-1.8", "ACDD-1.3"]
        assert ds.method == method
        assert ds.package_version
        assert ds.dimensions["profile"].size == n_profiles
        expect = {"depth": ("m", "depth"), "u": ("m s-1", "eastward_sea_water_velocity"),
                  "v": ("m s-1", "northward_sea_water_velocity"),
                  "time": ("seconds since 1970-01-01 00:00:00 UTC", "time"),
                  "latitude": ("degrees_north", "latitude"),
                  "longitude": ("degrees_east", "longitude"),
                  "glider_depth": ("m", "depth")}
        for name, (units, std_name) in expect.items():
            assert ds[name].units == units and ds[name].standard_name == std_name
        for name in ("profile", "u_std", "v_std", "east", "north", "east_std", "north_std",
                     "u_otg", "v_otg", "u_ttw", "v_ttw"):
            assert name in ds.variables
            if name != "profile":
                assert ds[name].units
        assert ds["u"].dimensions == ("profile", "depth")
        assert ds["depth"].positive == "down"
        settings = [a for a in ds.ncattrs() if a.startswith("setting_")]
        assert len(settings) >= 10  # every estimator setting is recorded
        assert np.isfinite(ds["east"][:]).all()
    s = json.loads(summary.read_text())
    for key in ("method", "n_ensembles", "n_observations", "solve_seconds",
                "adcp_residual_rms_m_s", "ttw_scale", "profile_rmse_m_s", "position_rmse_m"):
        assert key in s
    assert s["method"] == method and s["n_ensembles"] > 50
    # The estimate is a real one: within 0.2 m/s and 500 m of the truth on this dive
    # (the DAC baseline is ~60 m; these bounds only catch a broken pipeline).
    assert s["profile_rmse_m_s"] < 0.2 and s["position_rmse_m"] < 500
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_config_yaml_top_level_and_section(bag_and_truth, tmp_path):
    bag, _ = bag_and_truth
    for text in ("depth_bin_m: 4\n", "inverse:\n  depth_bin_m: 4\n"):
        cfg = tmp_path / "c.yaml"
        cfg.write_text(text)
        out = tmp_path / "o.nc"
        assert main(["process", str(bag), "--method", "inverse2", "--output", str(out),
                     "--config", str(cfg), "--overwrite"]) == 0
        with netCDF4.Dataset(out) as ds:
            assert ds.setting_depth_bin_m == 4.0  # not the default
            assert np.allclose(np.diff(ds["depth"][:]), 4.0)


def test_errors_are_one_line_exit_2(bag_and_truth, tmp_path, capsys):
    bag, _ = bag_and_truth
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("adcp_noise_m_s: -1\n")
    out = tmp_path / "o.nc"
    assert main(["process", str(bag), "--output", str(out), "--config", str(cfg)]) == 2
    assert "adcp_noise_m_s" in capsys.readouterr().err
    assert main(["process", str(tmp_path / "missing"), "--output", str(out)]) == 2
    assert "no such file" in capsys.readouterr().err
    out.write_text("x")
    assert main(["process", str(bag), "--output", str(out)]) == 2
    assert "--overwrite" in capsys.readouterr().err


def test_a_truth_of_another_dive_is_refused_before_the_product(sim, tmp_path, capsys):
    """It used to end in a TypeError after the product was written (no submerged node
    to compare: position RMSE None), or with -q in exit 0 and a meaningless RMSE."""
    import dataclasses

    bag = tmp_path / "dive.mcap-bag"
    write_dive_bag(sim.record, bag)
    day = 86400.0
    other = dataclasses.replace(sim.truth, submerge_time_s=sim.truth.submerge_time_s + day,
                                surface_time_s=sim.truth.surface_time_s + day)
    truth = tmp_path / "other_truth.nc"
    write_truth_netcdf(other, truth)
    out = tmp_path / "o.nc"
    assert main(["process", str(bag), "--output", str(out), "--truth", str(truth),
                 "-q"]) == 1
    assert "--truth: the truth's dive is submerged from" in capsys.readouterr().err
    assert not out.exists()


def test_the_vertical_coverage_is_what_the_product_resolves(sim, tmp_path):
    """geospatial_vertical_*: the bins a profile resolves and the glider's depths
    (clipped at the surface), not the empty bins of the grid."""
    import dataclasses

    sol = solve_two_profile_inverse(sim.record, InverseConfig())
    above = dataclasses.replace(sol.track, glider_depth_m=sol.track.glider_depth_m - 1.0)
    path = tmp_path / "p.nc"
    write_solution_netcdf(dataclasses.replace(sol, track=above), path)
    deepest = max(float(p.depth_m[np.isfinite(p.velocity_east_m_s)].max())
                  for p in sol.profiles)
    with netCDF4.Dataset(path) as ds:
        assert ds.geospatial_vertical_max == max(deepest, float(above.glider_depth_m.max()))
        assert ds.geospatial_vertical_max < float(sol.profiles[0].depth_m.max())
        assert ds.geospatial_vertical_min == 0.0


def test_product_round_trip(sim, tmp_path):
    sol = solve_two_profile_inverse(sim.record, InverseConfig(robust=True))
    path = tmp_path / "p.nc"
    write_solution_netcdf(sol, path)
    back = read_solution_netcdf(path)
    assert back.method == sol.method and back.status == sol.status
    for a, b in zip(sol.profiles, back.profiles):
        assert a.label == b.label
        np.testing.assert_array_equal(a.velocity_east_m_s, b.velocity_east_m_s)
        np.testing.assert_array_equal(a.std_north_m_s, b.std_north_m_s)
        np.testing.assert_array_equal(a.observation_count, b.observation_count)
    np.testing.assert_array_equal(back.track.north_m, sol.track.north_m)
    np.testing.assert_array_equal(back.track.velocity_ttw_east_m_s,
                                  sol.track.velocity_ttw_east_m_s)
    assert back.settings["robust"] == 1
    assert back.settings["depth_bin_m"] == InverseConfig().depth_bin_m
    assert back.ttw_scale == sol.ttw_scale
    summary = solution_summary(back, sim.truth)
    assert summary["profile_rmse_m_s"] == pytest.approx(
        solution_summary(sol, sim.truth)["profile_rmse_m_s"])


def test_reading_a_non_product_raises(tmp_path):
    path = tmp_path / "x.nc"
    with netCDF4.Dataset(path, "w") as ds:
        ds.createDimension("a", 1)
    with pytest.raises(DataFileError, match="x.nc"):
        read_solution_netcdf(path)
    with pytest.raises(DataFileError, match="cannot open"):
        read_solution_netcdf(tmp_path / "missing.nc")


def test_load_dives_dispatch(bag_and_truth, tmp_path, sim):
    bag, truth = bag_and_truth
    (record,) = load_dives(bag)
    assert len(record.ensembles) == len(sim.record.ensembles)
    with pytest.raises(DataFileError, match="a simulator truth file"):
        load_dives(truth)
    other = tmp_path / "notes.txt"
    other.write_text("x")
    with pytest.raises(DataFileError, match="not a dive input"):
        load_dives([other])
    with pytest.raises(DataFileError, match="neither a rosbag2"):
        load_dives(tmp_path)


def test_process_a_real_seaglider_dive(seaglider_data_dir, tmp_path):
    path = sorted((seaglider_data_dir / "sg265_downward").glob("p*.nc"))[0]
    (record,) = load_dives(path)  # dispatched to the Seaglider reader
    assert len(record.ensembles) > 0
    out = tmp_path / "real.nc"
    assert main(["process", str(path), "--method", "inverse2", "--output", str(out)]) == 0
    with netCDF4.Dataset(out) as ds:
        assert ds.status in ("ok", "no_post_dive_fix")
        assert np.isfinite(ds["u"][:]).any()
        assert np.isfinite(ds["latitude"][:]).all()
    # A renamed dive file is judged by its contents; a product is not a dive, and one
    # written into the mission folder is not read back as one.
    import shutil

    from glider_adcp_nav.io.load import expand_inputs

    renamed = tmp_path / "sg265 dive 1.nc"
    shutil.copy(path, renamed)
    (again,) = load_dives(renamed)
    assert len(again.ensembles) == len(record.ensembles)
    with pytest.raises(DataFileError, match="a glider_adcp_nav product"):
        load_dives(out)
    folder = tmp_path / "mission"
    folder.mkdir()
    shutil.copy(path, folder / path.name)
    shutil.copy(out, folder / f"{path.stem}_inverse2.nc")
    assert expand_inputs(folder) == [folder / path.name]
    (tmp_path / "cut.nc").write_bytes(path.read_bytes()[:4000])
    with pytest.raises(DataFileError, match="cannot be read as netCDF"):
        load_dives(tmp_path / "cut.nc")


def test_the_product_holds_both_dacs(bag_and_truth, sim, tmp_path):
    """dac_* is the basestation's (GPS minus the unscaled flight model); estimated_dac_*
    the estimator's own (its ocean velocity at the glider, submerged time mean)."""
    from glider_adcp_nav.estimators import baselines
    from glider_adcp_nav.estimators.consistency import dive_averaged_current

    bag, _ = bag_and_truth
    out = tmp_path / "out.nc"
    assert main(["process", str(bag), "--output", str(out), "-q"]) == 0
    record = load_dives([bag])[0]
    own = dive_averaged_current(read_solution_netcdf(out), record.submerged_interval_s)
    with netCDF4.Dataset(out) as ds:
        assert (ds.estimated_dac_east_m_s, ds.estimated_dac_north_m_s) == \
            pytest.approx((own.real, own.imag), abs=1e-6)
        assert (ds.dac_east_m_s, ds.dac_north_m_s) == \
            pytest.approx(baselines.dive_averaged_current(record), abs=1e-9)
        # the simulated flight model is slow: the two are not the same figure
        assert abs(ds.estimated_dac_east_m_s - ds.dac_east_m_s) > 1e-3
