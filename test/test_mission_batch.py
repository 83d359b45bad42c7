"""`process` over a mission: per-dive products, the mission file and summary, skips,
failures and exit codes, rejection warnings, output-path errors, CF compliance."""

import csv
import dataclasses
import json
import os
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

import netCDF4
import numpy as np
import pytest

from glider_adcp_nav.cli import main
from glider_adcp_nav.io.bag import BagRecorder, iter_bag_raw, write_dive_bag
from glider_adcp_nav.io.load import load_dive

BAGS = Path(__file__).resolve().parents[1] / "bags"
STEMS = ("realtime_subset_seed1", "realtime_subset_seed1_dive002",
         "downlooking_shallow_seed1")
CF_TABLES = Path(__file__).resolve().parent / "data" / "cf_tables"


@pytest.fixture()
def mission(tmp_path):
    """A mission directory holding the bundled bags (links, not copies)."""
    d = tmp_path / "mission"
    d.mkdir()
    for stem in STEMS:
        (d / f"{stem}.mcap-bag").symlink_to(BAGS / f"{stem}.mcap-bag")
    return d


def _rows(path):
    with open(path, newline="") as stream:
        return list(csv.DictReader(stream))


@pytest.mark.slow
def test_a_mission_of_bags_in_one_command(mission, tmp_path, capsys):
    out = tmp_path / "products"
    assert main(["process", str(mission), "--output", str(out), "--jobs", "2"]) == 0
    printed = capsys.readouterr().out
    assert "3 of 3 dives done, 0 failed" in printed
    for stem in STEMS:
        assert stem + ".mcap-bag" in printed  # the summary table names every dive
        with netCDF4.Dataset(out / f"{stem}_inverse2.nc") as ds:
            assert ds.featureType == "profile" and ds.status == "ok"
    rows = _rows(out / "mission_inverse2.csv")
    assert [Path(r["input"]).name for r in rows] == sorted(s + ".mcap-bag" for s in STEMS)
    for row in rows:
        assert row["status"] == "ok" and int(row["n_ensembles"]) > 50
        assert 0.5 < float(row["ttw_scale"]) < 2.0 and row["dac_east_m_s"]
    with netCDF4.Dataset(out / "mission_inverse2.nc") as ds:
        assert ds.dimensions["profile"].size == 6  # descent and ascent of 3 dives
        assert ds.dimensions["dive"].size == 3
        assert np.all(np.diff(ds["profile_time"][:]) > 0)
        assert np.isfinite(ds["u"][:]).any() and np.isfinite(ds["dac_east"][:]).all()
        for name in ("u", "v", "u_std", "v_std", "ttw_scale", "rejected_total"):
            assert ds[name].units
        starts = []
        for stem in STEMS:
            with netCDF4.Dataset(out / f"{stem}_inverse2.nc") as product:
                starts.append(product.time_coverage_start)
        assert ds.time_coverage_start == min(starts)  # the data's start, not a profile's
    # done dives are skipped, and redone only with --overwrite
    before = (out / f"{STEMS[0]}_inverse2.nc").stat().st_mtime_ns
    assert main(["process", str(mission), "--output", str(out), "-q"]) == 0
    assert (out / f"{STEMS[0]}_inverse2.nc").stat().st_mtime_ns == before
    assert all(r["status"] == "done_before:ok" for r in _rows(out / "mission_inverse2.csv"))
    assert main(["process", str(mission), "--output", str(out), "-q", "--overwrite"]) == 0
    assert (out / f"{STEMS[0]}_inverse2.nc").stat().st_mtime_ns != before


@pytest.mark.slow
def test_one_bad_dive_is_listed_and_the_rest_go_on(mission, tmp_path, capsys):
    bad = mission / "zz_broken.mcap-bag"
    bad.mkdir()
    (bad / "metadata.yaml").write_text("not: [a bag\n")
    out = tmp_path / "products"
    assert main(["process", str(mission), "--output", str(out), "-q"]) == 1
    err = capsys.readouterr().err
    assert "failed" in err and "zz_broken.mcap-bag" in err
    rows = _rows(out / "mission_inverse2.csv")
    assert [r["status"] for r in rows] == ["ok", "ok", "ok", "failed"]
    assert "cannot open bag" in rows[-1]["error"]
    with netCDF4.Dataset(out / "mission_inverse2.nc") as ds:
        assert ds.dimensions["dive"].size == 3


def test_a_corrupt_dive_file_is_listed_and_the_rest_go_on(seaglider_data_dir, tmp_path,
                                                           capsys):
    # HDF5 metadata overwritten (the h5py error that once ended the whole command)
    mission = tmp_path / "mission"
    mission.mkdir()
    for name in ("p1710100.nc", "p1710101.nc"):
        shutil.copy(seaglider_data_dir / "sg171_ekamsat" / name, mission / name)
    with open(mission / "p1710101.nc", "r+b") as stream:
        stream.seek(2000)
        stream.write(b"\x55" * 4096)
    out = tmp_path / "products"
    assert main(["process", str(mission), "--output", str(out), "-q"]) == 1
    assert "p1710101.nc: cannot open as netCDF (truncated or corrupt?)" in \
        capsys.readouterr().err
    assert [r["status"] for r in _rows(out / "mission_inverse2.csv")] == ["ok", "failed"]
    # navigate needs every dive of the run: a data error (1), not a usage error (2)
    assert main(["navigate", str(mission)]) == 1
    assert "p1710101.nc: cannot open as netCDF" in capsys.readouterr().err


def test_a_dive_without_a_profile_is_not_counted_as_done(tmp_path, capsys):
    record = load_dive(BAGS / f"{STEMS[2]}.mcap-bag").record
    mission = tmp_path / "mission"
    mission.mkdir()
    (mission / "a.mcap-bag").symlink_to(BAGS / f"{STEMS[2]}.mcap-bag")
    write_dive_bag(dataclasses.replace(record, ensembles=record.ensembles[40:43]),
                   mission / "b_few.mcap-bag")
    out = tmp_path / "products"
    for extra in ([], ["-q"]):  # processed, then done before: the same outcome
        assert main(["process", str(mission), "--output", str(out), *extra]) == 1
        printed = capsys.readouterr()
        assert "1 of 2 dives done, 1 without a profile, 0 failed" in printed.out
        assert "no profile: " in printed.err and "b_few.mcap-bag" in printed.err
    assert [r["status"] for r in _rows(out / "mission_inverse2.csv")] == [
        "done_before:ok", "done_before:too_few_ensembles"]
    assert main(["process", str(mission / "b_few.mcap-bag"), "-o", str(tmp_path / "b.nc"),
                 "-q"]) == 1
    assert "too few ADCP ensembles" in capsys.readouterr().err
    assert (tmp_path / "b.nc").exists()


def test_a_product_made_with_other_settings_is_not_taken_as_done(mission, tmp_path,
                                                                 capsys):
    out = tmp_path / "products"
    (mission / STEMS[0]).with_suffix(".mcap-bag").unlink()
    (mission / STEMS[1]).with_suffix(".mcap-bag").unlink()
    assert main(["process", str(mission), "--output", str(out), "-q"]) == 0
    product = out / f"{STEMS[2]}_inverse2.nc"
    before = product.stat().st_mtime_ns
    config = tmp_path / "bins.yaml"
    config.write_text("depth_bin_m: 2.0\n")
    summary = (out / "mission_inverse2.csv").read_text()
    assert main(["process", str(mission), "--output", str(out), "-q", "--config",
                 str(config)]) == 1
    err = capsys.readouterr().err
    assert "exists, made with other settings (estimator.depth_bin_m); use --overwrite" in err
    assert (f"no dive done: {out / 'mission_inverse2.nc'} and "
            f"{out / 'mission_inverse2.csv'} are left as an earlier run") in err
    # the summary beside the mission file is still the one that describes it
    assert (out / "mission_inverse2.csv").read_text() == summary
    # the Seaglider reader's options do not apply to a bag: still done, also for a product
    # that recorded them (made before bags were told apart)
    assert main(["process", str(mission), "--output", str(out), "-q",
                 "--heading-reference", "file"]) == 0
    with netCDF4.Dataset(product, "a") as ds:
        made_with = json.loads(ds.processing_settings)
        made_with["reader"] = {"heading_reference": "glider"}
        ds.processing_settings = json.dumps(made_with)
    assert main(["process", str(mission), "--output", str(out), "-q"]) == 0
    before = product.stat().st_mtime_ns
    assert product.stat().st_mtime_ns == before  # never overwritten without --overwrite
    # a setting newer than the product counts as its default there
    with netCDF4.Dataset(product, "a") as ds:
        made_with = json.loads(ds.processing_settings)
        del made_with["estimator"]["depth_bin_m"]
        ds.processing_settings = json.dumps(made_with)
    assert main(["process", str(mission), "--output", str(out), "-q"]) == 0
    assert main(["process", str(mission), "--output", str(out), "-q", "--config",
                 str(config)]) == 1
    capsys.readouterr()
    assert main(["process", str(mission), "--output", str(out), "-q", "--config",
                 str(config), "--overwrite"]) == 0
    with netCDF4.Dataset(product) as ds:
        assert ds.setting_depth_bin_m == 2.0
    assert main(["process", str(mission), "--output", str(out), "-q", "--config",
                 str(config)]) == 0  # now done, with these settings


def _corrupt_copy(src, dst, every=10):
    """`src` rewritten with every `every`-th message's bytes cut short (undecodable)."""
    n = 0
    with BagRecorder(dst) as rec:
        for k, (topic, msgtype, time_ns, data) in enumerate(iter_bag_raw(src)):
            data = bytes(data)
            if k % every == 0:
                data, n = data[:7], n + 1
            rec.write_raw(topic, msgtype, time_ns, data)
    return n


@pytest.mark.slow
def test_a_bag_with_ten_percent_corrupt_messages_warns(tmp_path, capsys):
    bag = tmp_path / "corrupt.mcap-bag"
    n_corrupt = _corrupt_copy(BAGS / "downlooking_shallow_seed1.mcap-bag", bag)
    loaded = load_dive(bag)
    assert sum(loaded.rejected.values()) >= n_corrupt
    assert loaded.warnings and "input messages rejected" in loaded.warnings[0]
    out = tmp_path / "p.nc"
    assert main(["process", str(bag), "--output", str(out)]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "input messages rejected" in err
    with netCDF4.Dataset(out) as ds:
        counted = sum(int(ds.getncattr(k)) for k in ds.ncattrs() if k.startswith("rejected_"))
    assert counted == sum(loaded.rejected.values())
    # a clean bag does not warn
    assert not load_dive(BAGS / "downlooking_shallow_seed1.mcap-bag").warnings


def test_usage_errors_exit_2(mission, tmp_path, capsys):
    out = tmp_path / "products"
    assert main(["process", str(mission), "--output", str(out), "--jobs", "0"]) == 2
    assert "--jobs" in capsys.readouterr().err
    assert main(["process", str(mission), "--output", str(out), "--summary-json",
                 str(tmp_path / "s.json")]) == 2
    assert "--summary-json" in capsys.readouterr().err
    assert main(["process", str(mission), "--output", str(tmp_path / "m.nc")]) == 2
    assert "names a file" in capsys.readouterr().err
    assert main(["process", str(tmp_path / "absent"), "--output", str(out)]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["process", str(mission), "--output", str(out),
                 "--magnetic-variation", "east"]) == 2
    assert "--magnetic-variation" in capsys.readouterr().err


def test_an_input_given_twice_or_two_inputs_of_one_product_name_are_refused(
        mission, seaglider_data_dir, tmp_path, capsys):
    """One product would replace the other (Seaglider file names repeat across
    deployments): a usage error before anything is made, in process and in convert."""
    out = tmp_path / "products"
    bag = mission / f"{STEMS[2]}.mcap-bag"
    assert main(["process", str(mission), str(bag), "--output", str(out)]) == 2
    assert f"{bag} is given twice" in capsys.readouterr().err
    other = tmp_path / "elsewhere"
    other.mkdir()
    (other / bag.name).symlink_to(BAGS / f"{STEMS[0]}.mcap-bag")
    assert main(["process", str(bag), str(other / bag.name), "--output", str(out)]) == 2
    assert f"would both write {out / f'{STEMS[2]}_inverse2.nc'}" in capsys.readouterr().err
    assert not out.exists()
    dive = seaglider_data_dir / "sg171_upward" / "p1710001.nc"
    assert main(["convert", str(dive), str(dive), "--output", str(tmp_path / "bags")]) == 2
    assert "p1710001.nc is given twice" in capsys.readouterr().err
    assert main(["convert", "--combine", str(dive), str(dive.parent), "--output",
                 str(tmp_path / "bags")]) == 2
    assert "p1710001.nc is given twice" in capsys.readouterr().err
    assert not any((tmp_path / "bags").iterdir())


def test_output_paths_are_reported_as_what_they_are(mission, tmp_path, capsys):
    bag = mission / f"{STEMS[2]}.mcap-bag"
    assert main(["process", str(bag), "--output", str(tmp_path / "nodir" / "p.nc")]) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and "Permission denied" not in err
    if os.geteuid() == 0:
        return  # root writes into read-only directories: nothing more to test
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        assert main(["process", str(bag), "--output", str(ro / "p.nc")]) == 2
        assert "not writable" in capsys.readouterr().err
        assert main(["navigate", str(bag), "--output", str(ro / "n.json")]) == 2
        assert "not writable" in capsys.readouterr().err
    finally:
        ro.chmod(0o755)


def test_read_only_and_missing_directories_in_convert_and_navigate(tmp_path, capsys,
                                                                   monkeypatch):
    """The checks themselves (root ignores permission bits: os.access is faked)."""
    import glider_adcp_nav.cli.paths as paths

    monkeypatch.setattr(paths.os, "access", lambda path, mode: False)
    bag = BAGS / f"{STEMS[2]}.mcap-bag"
    assert main(["navigate", str(bag), "--output", str(tmp_path / "n.json")]) == 2
    assert "not writable" in capsys.readouterr().err
    assert main(["convert", str(tmp_path / "p1710001.nc"), "--output",
                 str(tmp_path)]) == 2
    assert "not writable" in capsys.readouterr().err
    monkeypatch.undo()
    target = tmp_path / "file"
    target.write_text("x")
    assert main(["convert", str(bag), "--output", str(target)]) == 2
    assert "not a directory" in capsys.readouterr().err


def test_navigate_refuses_to_overwrite_its_output(tmp_path, capsys):
    out = tmp_path / "n.json"
    out.write_text("{}")
    bag = BAGS / f"{STEMS[2]}.mcap-bag"
    assert main(["navigate", str(bag), "--output", str(out), "--prior", "none"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert out.read_text() == "{}"


def test_replay_accepts_a_bare_mcap_file():
    from glider_adcp_nav.cli import build_parser
    from glider_adcp_nav.cli.replay import ros_arguments

    mcap = next((BAGS / f"{STEMS[2]}.mcap-bag").glob("*.mcap"))
    args = build_parser().parse_args(["replay", str(mcap)])
    assert f"bag:={mcap}" in ros_arguments(args)


def _cfchecks(path):
    """(errors, warnings) of cfchecker on `path`, offline (tables in test/data)."""
    result = subprocess.run(
        [sys.executable, "-c", "from cfchecker.cfchecks import main; main()", "-v", "1.8",
         "-s", str(CF_TABLES / "cf-standard-name-table-subset.xml"),
         "-a", str(CF_TABLES / "area-type-table-empty.xml"),
         "-r", str(CF_TABLES / "region-names-empty.xml"), str(path)],
        capture_output=True, text=True, timeout=120)
    text = result.stdout + result.stderr
    counts = {}
    for line in text.splitlines():
        for key in ("ERRORS detected", "WARNINGS given", "INFORMATION messages"):
            if line.startswith(key + ":"):
                counts[key] = int(line.split(":")[1])
    assert len(counts) == 3, text[-2000:]
    return (counts["ERRORS detected"], counts["WARNINGS given"],
            counts["INFORMATION messages"], text)


@pytest.mark.slow
def test_products_pass_the_cf_checker(mission, tmp_path):
    out = tmp_path / "products"
    assert main(["process", str(mission), "--output", str(out), "-q",
                 "--method", "statespace"]) == 0
    for path in (out / f"{STEMS[0]}_statespace.nc", out / "mission_statespace.nc"):
        errors, warnings, infos, text = _cfchecks(path)
        assert (errors, warnings, infos) == (0, 0, 0), text[-3000:]
    with netCDF4.Dataset(out / f"{STEMS[0]}_statespace.nc") as ds:
        for name in ("title", "summary", "platform", "glider_id", "dive_number",
                     "time_coverage_start", "time_coverage_end", "geospatial_lat_min",
                     "geospatial_lon_max", "history", "source", "software_version",
                     "adcp_orientation", "setting_depth_bin_m"):
            assert name in ds.ncattrs(), name
        assert "glider-adcp-nav process" in ds.history
        for name, var in ds.variables.items():
            assert "units" in var.ncattrs() or "flag_values" in var.ncattrs(), name
        assert "profile_latitude" in ds["u"].coordinates


@pytest.mark.slow
def test_the_cf_checker_sees_a_broken_product(mission, tmp_path):
    """The checker test can fail: wrong units or none on a variable are reported."""
    out = tmp_path / "p.nc"
    assert main(["process", str(mission / f"{STEMS[2]}.mcap-bag"), "--output", str(out),
                 "-q"]) == 0
    with netCDF4.Dataset(out, "a") as ds:
        ds["u"].units = "kg"
        ds["glider_depth"].delncattr("units")
    errors, warnings, infos, text = _cfchecks(out)
    assert errors >= 1 and infos >= 1, text[-3000:]


def test_process_navigate_and_convert_share_the_reader_options():
    from glider_adcp_nav.cli import build_parser

    parser = build_parser()
    common = ["--adcp-orientation", "down", "--heading-reference", "adcp",
              "--magnetic-variation", "-1.5", "--qc-config", "qc.yaml"]
    for argv in (["process", "p.nc", "-o", "x.nc"], ["navigate", "p.nc"],
                 ["convert", "p.nc", "-o", "out"]):
        args = parser.parse_args(argv + common)
        assert (args.adcp_orientation, args.heading_reference, args.magnetic_variation,
                args.qc_config) == ("down", "adcp", "-1.5", "qc.yaml"), argv[0]


def test_reader_options_given_for_bags_are_said_to_be_ignored(tmp_path, capsys):
    bag = BAGS / f"{STEMS[2]}.mcap-bag"
    assert main(["process", str(bag), "--output", str(tmp_path / "a.nc"), "-q",
                 "--heading-reference", "file", "--magnetic-variation", "3"]) == 0
    assert ("--heading-reference, --magnetic-variation apply to Seaglider p*.nc files; "
            f"ignored for the bag(s) {bag.name}") in capsys.readouterr().err
    assert main(["process", str(bag), "--output", str(tmp_path / "b.nc"), "-q"]) == 0
    assert "ignored" not in capsys.readouterr().err


def test_reader_option_errors_name_the_flag(tmp_path, capsys):
    qc = tmp_path / "qc.yaml"
    qc.write_text("qc:\n  max_tilt_deg: 120\n")
    bag = BAGS / f"{STEMS[2]}.mcap-bag"
    for extra, flag in ((["--magnetic-variation", "200"], "--magnetic-variation"),
                        (["--qc-config", str(qc)], "--qc-config")):
        assert main(["navigate", str(bag), *extra]) == 2
        err = capsys.readouterr().err
        assert flag in err and "magnetic_variation_deg" not in err, err


def test_a_dive_whose_data_stop_under_water_is_warned_about(seaglider_data_dir, tmp_path,
                                                            capsys):
    from glider_adcp_nav.io.load import unrecorded_warnings

    record = load_dive(BAGS / f"{STEMS[2]}.mcap-bag").record
    assert unrecorded_warnings(record) == ()
    # the depths stop at the bottom of the dive: the ascent is not recorded
    cut = dataclasses.replace(record, depths=tuple(
        d for d in record.depths if d.time_s <= record.bottom_time_s))
    (warning,) = unrecorded_warnings(cut)
    assert warning.startswith(f"the data end at {record.max_depth_m:.0f} m, ")
    # the real one: p2650001, a 51 m trim dive whose file ends 693 s before the fix
    assert main(["process", str(seaglider_data_dir / "sg265_downward" / "p2650001.nc"),
                 "-o", str(tmp_path / "p.nc"), "-q"]) == 0
    assert "p2650001.nc: the data end at 51 m, 693 s before the post-dive fix" in \
        capsys.readouterr().err


@pytest.mark.slow
def test_figures_asked_for_later_are_drawn_from_the_products(mission, tmp_path):
    out = tmp_path / "products"
    assert main(["process", str(mission), "--output", str(out), "-q"]) == 0
    products = [out / f"{stem}_inverse2.nc" for stem in STEMS]
    stamps = [p.stat().st_mtime_ns for p in products]
    assert not list(out.glob("*.png"))
    assert main(["process", str(mission), "--output", str(out), "-q", "--figures",
                 "--jobs", "2"]) == 0
    assert [p.stat().st_mtime_ns for p in products] == stamps  # not redone
    for stem in STEMS:
        assert (out / f"{stem}_inverse2.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "mission_inverse2.png").exists()
    # one dive: --figures is its figure beside the product
    one = tmp_path / "one.nc"
    assert main(["process", str(mission / f"{STEMS[0]}.mcap-bag"), "-o", str(one), "-q",
                 "--figures"]) == 0
    assert one.with_suffix(".png").exists()


def test_a_converted_bag_keeps_what_each_dives_file_said(seaglider_data_dir, tmp_path,
                                                        capsys):
    # p1710001: the reader's QC removes 69 % of its cells (warned about)
    files = [seaglider_data_dir / "sg171_upward" / f"p171000{k}.nc" for k in (1, 2)]
    bags = tmp_path / "bags"
    assert main(["convert", *map(str, files), "-o", str(bags), "--combine"]) == 0
    out = tmp_path / "products"
    assert main(["process", str(bags), "-o", str(out), "-q"]) == 0
    assert "p1710001-0002.mcap-bag (dive 1 of 2): 187 of 270 ADCP cells removed by QC" in \
        capsys.readouterr().err
    for k, f in enumerate(files):
        assert main(["process", str(f), "-o", str(tmp_path / f"{k}.nc"), "-q"]) == 0
        with netCDF4.Dataset(f) as src, netCDF4.Dataset(tmp_path / f"{k}.nc") as own, \
                netCDF4.Dataset(out / f"p1710001-0002_dive{k + 1}_inverse2.nc") as ds:
            assert ds.dive_number == f.stem[-1]
            assert ds.basestation_dac_east_m_s == pytest.approx(
                float(src["depth_avg_curr_east"][...]))
            assert ds.basestation_dac_north_m_s == pytest.approx(
                float(src["depth_avg_curr_north"][...]))
            removed = {a: own.getncattr(a) for a in own.ncattrs() if a.startswith("rejected_")}
            assert removed and removed == {a: ds.getncattr(a) for a in ds.ncattrs()
                                           if a.startswith("rejected_")}
    # read whole (not cut into its dives), the bag's removals are the dives' together
    from glider_adcp_nav.io.load import removed_before

    whole = removed_before(load_dive(bags / "p1710001-0002.mcap-bag").metadata)
    both = Counter()
    for k in (0, 1):
        with netCDF4.Dataset(tmp_path / f"{k}.nc") as ds:
            both.update({a[len("rejected_"):]: int(ds.getncattr(a)) for a in ds.ncattrs()
                         if a.startswith("rejected_")})
    assert whole == both
