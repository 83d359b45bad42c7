"""`convert`: real Seaglider dives -> MCAP bags; nc -> core equals nc -> bag -> core."""

from pathlib import Path

import numpy as np
import pytest

from glider_adcp_nav.cli import main as cli_main
from glider_adcp_nav.cli.convert import combine_records, runs_of_consecutive_dives
from glider_adcp_nav.io.bag import read_dive_bag, write_dive_bag
from glider_adcp_nav.io.seaglider import read_seaglider_dive

# Ensemble fields travel as float32 (docs/topics.md): relative precision 6e-8, so depths
# of ~500 m agree to 3e-5 m and velocities to 1e-7 m/s; times travel as integer ns.
FLOAT32_RTOL = 2e-7
TIME_ATOL_S = 1e-6


def assert_records_equal(a, b):
    assert len(a.ensembles) == len(b.ensembles)
    for ea, eb in zip(a.ensembles, b.ensembles):
        assert abs(ea.time_s - eb.time_s) < TIME_ATOL_S
        for name in ("cell_depth_m", "cell_range_m", "velocity_east_m_s",
                     "velocity_north_m_s", "velocity_up_m_s"):
            np.testing.assert_allclose(getattr(eb, name), getattr(ea, name),
                                       rtol=FLOAT32_RTOL, atol=1e-6, err_msg=name)
        np.testing.assert_array_equal(np.isnan(ea.quality), np.isnan(eb.quality))
    for stream, fields, atol in (
            ("depths", ("depth_m",), 1e-6),           # pressure <-> depth by Newton: 1e-9 m
            ("attitudes", ("yaw_rad", "pitch_rad", "roll_rad"), 1e-9),  # quaternion, float64
            ("ttw", ("velocity_east_m_s", "velocity_north_m_s"), 1e-12),
            ("gps_fixes", ("latitude_deg", "longitude_deg", "horizontal_std_m"), 1e-9)):
        sa, sb = getattr(a, stream), getattr(b, stream)
        assert len(sa) == len(sb), stream
        np.testing.assert_allclose([s.time_s for s in sb], [s.time_s for s in sa],
                                   rtol=0, atol=TIME_ATOL_S, err_msg=stream)
        for name in fields:
            np.testing.assert_allclose([getattr(s, name) for s in sb],
                                       [getattr(s, name) for s in sa], rtol=0, atol=atol,
                                       err_msg=f"{stream}.{name}")
    for key, value in a.metadata.items():
        assert b.metadata.get(key) == value, key


@pytest.mark.slow
def test_round_trip_of_every_shared_dive(seaglider_data_dir, tmp_path):
    files = sorted(seaglider_data_dir.glob("*/p*.nc"))
    assert len(files) == 13
    for f in files:
        dive = read_seaglider_dive(f)
        bag = tmp_path / f.stem
        write_dive_bag(dive.record, bag, namespace="sg")
        back, rejected = read_dive_bag(bag, namespace="sg")
        assert not rejected, (f.name, rejected)
        assert_records_equal(dive.record, back)
        assert back.post_dive_fix is not None and back.pre_dive_fix is not None


@pytest.mark.slow
def test_convert_cli_combines_consecutive_dives(seaglider_data_dir, tmp_path, capsys):
    files = sorted((seaglider_data_dir / "sg265_downward").glob("p*.nc"))[:2]
    out = tmp_path / "bags"
    assert cli_main(["convert", *map(str, files), "--output", str(out), "--combine"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["p2650001-0002.mcap-bag"]
    record, rejected = read_dive_bag(out / "p2650001-0002.mcap-bag")
    assert not rejected
    dives = [read_seaglider_dive(f) for f in files]
    expect, removed = combine_records([d.record for d in dives])
    # these two dives share no sample (a surface interval with fixes of its own lies
    # between them); the EKAMSAT dives share the fix that ends one and starts the next
    assert not removed
    assert len(record.gps_fixes) == 6
    assert_records_equal(expect, record)
    assert record.metadata["source_file"] == "p2650001.nc,p2650002.nc"
    # the original times: the bag spans the two files
    assert record.depth_time_s[0] == pytest.approx(dives[0].record.depth_time_s[0], abs=1e-6)
    assert record.depth_time_s[-1] == pytest.approx(dives[1].record.depth_time_s[-1], abs=1e-6)
    assert "ADCP down-looking" in capsys.readouterr().out


def test_convert_cli_skips_unreadable_files_and_says_so(seaglider_data_dir, tmp_path, capsys):
    good = sorted((seaglider_data_dir / "sg265_downward").glob("p*.nc"))[0]
    bad = tmp_path / "p2659999.nc"
    bad.write_bytes(b"not a netCDF file" * 10)
    out = tmp_path / "bags"
    assert cli_main(["convert", str(good), str(bad), "--output", str(out)]) == 1
    assert [p.name for p in out.iterdir()] == [good.stem + ".mcap-bag"]
    err = capsys.readouterr().err
    assert "p2659999.nc" in err and "skipped" in err
    # writing again onto an existing bag is refused with one readable line
    assert cli_main(["convert", str(good), "--output", str(out)]) == 2
    assert "already exists" in capsys.readouterr().err


def test_runs_of_consecutive_dives_split_at_gaps(seaglider_data_dir):
    files = sorted((seaglider_data_dir / "sg171_upward").glob("p*.nc"))
    dives = [read_seaglider_dive(f) for f in (files[0], files[1], files[3])]
    runs = runs_of_consecutive_dives(list(reversed(dives)))
    assert [[Path(d.path).name for d in r] for r in runs] == [
        ["p1710001.nc", "p1710002.nc"], ["p1710004.nc"]]


def test_back_to_back_dives_share_their_boundary_fix(seaglider_data_dir):
    files = sorted((seaglider_data_dir / "sg171_ekamsat").glob("p*.nc"))
    records = [read_seaglider_dive(f).record for f in files]
    combined, removed = combine_records(records)
    # each dive's post-dive fix is the next dive's first fix: 2 boundaries, kept once
    assert removed == {"duplicate_gps_fixes": 2}
    assert len(combined.gps_fixes) == 7
    assert len(combined.ensembles) == sum(len(r.ensembles) for r in records)


def test_convert_cli_options_reach_the_reader(seaglider_data_dir, tmp_path, capsys):
    good = sorted((seaglider_data_dir / "sg265_downward").glob("p*.nc"))[0]
    qc = tmp_path / "qc.yaml"
    qc.write_text("qc:\n  max_tilt_deg: 10.0\n")
    out = tmp_path / "bags"
    assert cli_main(["convert", str(good), "--output", str(out), "--qc-config", str(qc),
                     "--magnetic-variation", "0", "--namespace", "sg265"]) == 0
    record, _ = read_dive_bag(out / (good.stem + ".mcap-bag"), namespace="sg265")
    assert record.metadata["magnetic_variation_deg"] == "0"
    assert "max_tilt_deg=10.0" in record.metadata["qc"]
    # a 10 deg tilt limit rejects far more than the default 45 deg
    default = read_seaglider_dive(good)
    assert len(record.ensembles) < len(default.record.ensembles)
    capsys.readouterr()
    assert cli_main(["convert", str(good), "--output", str(tmp_path / "b2"),
                     "--magnetic-variation", "east"]) == 2
    assert "--magnetic-variation" in capsys.readouterr().err
    qc.write_text("qc:\n  max_tilt_deg: 120.0\n")
    assert cli_main(["convert", str(good), "--output", str(tmp_path / "b3"),
                     "--qc-config", str(qc)]) == 2
    assert "max_tilt_deg" in capsys.readouterr().err
