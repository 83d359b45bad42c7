"""Seaglider basestation reader and ADCP QC: the 13 shared real dives, and synthetic
files (written into tmp_path) whose right answer is known."""

import math
from collections import Counter
from pathlib import Path

import netCDF4
import numpy as np
import pytest

from glider_adcp_nav.errors import ConfigError, DataFileError
from glider_adcp_nav.frames import heading_deg_to_yaw_rad, rotation_matrix_from_attitude
from glider_adcp_nav.io.seaglider import (
    SeagliderDive,
    cell_depths_m,
    infer_orientation,
    instrument_to_earth,
    read_seaglider_dive,
    rotate_heading,
)
from glider_adcp_nav.qc import CELL_REJECTION_REASONS, AdcpQcConfig, apl_uw_qc_config, qc_cells

FOLDERS = {"sg171_upward": ("up", 5, (25.0, 160.0)),
           "sg265_downward": ("down", 5, (45.0, 160.0)),
           "sg171_ekamsat": ("up", 3, (495.0, 510.0))}


@pytest.fixture(scope="module")
def real_dives(seaglider_data_dir) -> dict[str, list[tuple[Path, SeagliderDive]]]:
    out = {}
    for folder in FOLDERS:
        files = sorted((seaglider_data_dir / folder).glob("p*.nc"))
        out[folder] = [(f, read_seaglider_dive(f)) for f in files]
    return out


# --- real dives -----------------------------------------------------------------------------

@pytest.mark.slow
def test_all_shared_dives_read_with_the_right_orientation(real_dives):
    for folder, (orientation, n, (zmin, zmax)) in FOLDERS.items():
        dives = real_dives[folder]
        assert len(dives) == n, folder
        for path, dive in dives:
            r = dive.record
            assert dive.metadata["adcp_orientation"] == orientation, path.name
            assert "surface-echo test" in dive.metadata["adcp_orientation_source"]
            assert "cell-consistency test" in dive.metadata["adcp_orientation_source"]
            assert zmin <= r.max_depth_m <= zmax, (path.name, r.max_depth_m)
            assert len(r.ensembles) >= 10 and len(r.ttw) > 100 and len(r.attitudes) > 100
            assert dive.missing == [], (path.name, dive.missing)
            assert r.pre_dive_fix is not None and r.post_dive_fix is not None
            # the reference products exist for the SG171 files only
            assert (dive.reference is not None) == folder.startswith("sg171"), path.name


def test_real_dives_are_physically_plausible(real_dives):
    for dives in real_dives.values():
        for path, dive in dives:
            r = dive.record
            t0, t1 = r.submerged_interval_s
            assert 0.1 * 3600 < t1 - t0 < 2 * 3600, path.name
            for stream in ("ensembles", "depths", "attitudes", "ttw", "gps_fixes"):
                times = np.array([s.time_s for s in getattr(r, stream)])
                assert np.all(np.diff(times) > 0), (path.name, stream)
            # ensembles lie inside the dive record
            assert r.ensemble_time_s[0] >= r.depth_time_s[0]
            assert r.ensemble_time_s[-1] <= r.depth_time_s[-1]
            speed = np.hypot(r.cell_velocity_east_m_s, r.cell_velocity_north_m_s)
            assert np.nanmax(speed) < 1.0, path.name
            assert np.nanmax(np.hypot(r.ttw_velocity_east_m_s, r.ttw_velocity_north_m_s)) < 1.0
            depth = r.cell_depth_m[np.isfinite(r.cell_velocity_east_m_s)]
            assert depth.min() >= AdcpQcConfig().surface_blanking_m
            assert depth.max() <= r.max_depth_m + 35.0  # 15 cells of 2 m + blanking
            up = dive.metadata["adcp_orientation"] == "up"
            ens_depth = r.glider_depth_at(r.ensemble_time_s)
            # up-looking cells are above the glider, down-looking below
            diff = r.cell_depth_m - ens_depth[:, None]
            assert np.all((diff[np.isfinite(diff)] < 0) == up), path.name
            for fix in r.gps_fixes:
                assert 2.5 <= fix.horizontal_std_m <= 25.0


@pytest.mark.slow
def test_qc_report_accounts_for_every_cell(real_dives):
    for dives in real_dives.values():
        for path, dive in dives:
            with netCDF4.Dataset(path) as ds:
                n_file = ds.variables["ad2cp_velX"][:].size
                n_cells = ds.dimensions["ad2cp_cell_data_point"].size
            rep = dive.qc_report
            kept = int(np.isfinite(dive.record.cell_velocity_east_m_s).sum())
            rejected = sum(rep[k] for k in CELL_REJECTION_REASONS)
            skipped = rep["ensemble_no_attitude_or_depth"] * n_cells
            assert kept + rejected + skipped == n_file, (path.name, rep)
            assert kept > 0.3 * n_file, (path.name, rep)
            n_ens = n_file // n_cells - rep["ensemble_no_attitude_or_depth"]
            assert len(dive.record.ensembles) + rep["empty_ensemble"] == n_ens


def test_glider_heading_reference_aligns_adcp_with_the_flight_model(real_dives):
    """With the default heading reference the glider motion the ADCP implies points
    where the flight model says the glider heads. The SG265 dives 1-2 carry an ADCP
    compass off by up to ~100 deg: a reader trusting it would be far off there."""
    for dives in real_dives.values():
        for path, dive in dives:
            r = dive.record
            implied = -(np.nanmean(r.cell_velocity_east_m_s, 1)
                        + 1j * np.nanmean(r.cell_velocity_north_m_s, 1))
            model = (np.interp(r.ensemble_time_s, r.ttw_time_s, r.ttw_velocity_east_m_s)
                     + 1j * np.interp(r.ensemble_time_s, r.ttw_time_s,
                                      r.ttw_velocity_north_m_s))
            ok = np.isfinite(implied) & (np.abs(model) > 0.05)
            angle = np.degrees(np.angle(implied[ok] / model[ok]))
            # measured: |median| <= 8.8 deg on the 13 dives (current shear enters the
            # implied motion too); 12 deg leaves room without hiding a declination
            # (15.2 deg in Puget Sound) or compass error.
            assert abs(np.median(angle)) < 12.0, (path.name, np.median(angle))


# --- synthetic files ------------------------------------------------------------------------

T0 = 1.72e9
N_CELLS = 15
OCEAN_EAST, OCEAN_NORTH = 0.10, -0.05      # m/s, uniform: the relative velocity is known
TTW_SPEED = 0.25                            # m/s horizontal
MAG_HEADING, MAGVAR, ADCP_COMPASS_ERROR = 45.0, 10.0, 5.0  # deg
C_INSTRUMENT, C_CTD = 1500.0, 1530.0       # m/s


def _true_relative_velocity(pitch_deg):
    """ENU water velocity relative to the glider: u_o - (u_o + u_p) = -u_p."""
    bearing = math.radians(MAG_HEADING + MAGVAR)
    w_glider = np.where(np.asarray(pitch_deg) < 0, -0.1, 0.1)
    return (-TTW_SPEED * math.sin(bearing), -TTW_SPEED * math.cos(bearing), -w_glider)


def write_synthetic_dive(path, *, coordinate_system=None, orientation="up", post_fix=True,
                         adcp=True, pitch_deg=20.0, roll_deg=5.0, bad_cells=False):
    """A small basestation-like file: 100 m V dive, constant heading, known velocities."""
    t = T0 + np.arange(0.0, 2000.0 + 1, 5.0)
    depth = np.where(t - T0 < 1000, (t - T0) * 0.1, (2000 - (t - T0)) * 0.1)
    pitch = np.where(t - T0 < 1000, -pitch_deg, pitch_deg)
    t_ens = T0 + np.arange(30.0, 1990.0, 60.0)
    m = t_ens.size
    a_pitch = np.where(t_ens - T0 < 1000, -pitch_deg, pitch_deg)
    a_roll = np.full(m, roll_deg)
    a_head = np.full(m, MAG_HEADING + ADCP_COMPASS_ERROR)
    e, n, u = _true_relative_velocity(a_pitch)
    enu = np.stack([np.full(m, e), np.full(m, n), u])  # (3, m)
    scale = C_INSTRUMENT / C_CTD  # what the instrument reports with its wrong sound speed
    if coordinate_system == 1:
        xyz = np.empty_like(enu)
        for i in range(m):
            rot = rotation_matrix_from_attitude(
                float(heading_deg_to_yaw_rad(MAG_HEADING + MAGVAR)),
                math.radians(a_pitch[i]), math.radians(a_roll[i]))
            xyz[:, i] = rot.T @ enu[:, i]
        vel = xyz
    else:
        # the instrument's ENU uses its own compass (magnetic, 5 deg off): every bearing
        # appears rotated by ADCP_COMPASS_ERROR - MAGVAR
        ee, nn = rotate_heading(enu[0][:, None], enu[1][:, None],
                                np.full(m, ADCP_COMPASS_ERROR - MAGVAR))
        vel = np.stack([ee[:, 0], nn[:, 0], enu[2]])
    vel = np.repeat(vel[:, :, None], N_CELLS, axis=2) * scale
    if bad_cells:
        vel[0, 5, 3] = 0.9           # too fast
        vel[:, 6, 7] = np.nan        # missing
        a_pitch[8] = -60.0           # tilted ensemble (all 15 cells)
    with netCDF4.Dataset(path, "w") as ds:
        ds.dive_number = 7
        ds.glider = 999
        ds.createDimension("sg_data_point", t.size)
        ds.createDimension("ctd_data_point", t.size)
        ds.createDimension("gps_info", 3)
        for name, data in (("time", t), ("depth", depth),
                           ("eng_head", np.full(t.size, MAG_HEADING)), ("eng_pitchAng", pitch),
                           ("eng_rollAng", np.full(t.size, roll_deg))):
            ds.createVariable(name, "f8", ("sg_data_point",))[:] = data
        horz = np.full(t.size, TTW_SPEED * 100)
        vert = np.where(t - T0 < 1000, -10.0, 10.0)
        for name, data in (("ctd_time", t), ("ctd_depth", depth), ("horz_speed", horz),
                           ("vert_speed", vert), ("sound_velocity", np.full(t.size, C_CTD))):
            ds.createVariable(name, "f8", ("ctd_data_point",))[:] = data
        ds.createVariable("magnetic_variation", "f8", ())[...] = MAGVAR
        gps_t = np.array([T0 - 900, T0 - 60, T0 + 2060 if post_fix else np.nan])
        ds.createVariable("log_gps_time", "f8", ("gps_info",))[:] = gps_t
        ds.createVariable("log_gps_lat", "f8", ("gps_info",))[:] = [47.70, 47.70, 47.71]
        ds.createVariable("log_gps_lon", "f8", ("gps_info",))[:] = [-122.4, -122.4, -122.39]
        ds.createVariable("log_gps_hdop", "f8", ("gps_info",))[:] = [0.8, 1.0, 2.0]
        if not adcp:
            return path
        ds.createDimension("ad2cp_data_data_point", m)
        ds.createDimension("ad2cp_cell_data_point", N_CELLS)
        dims = ("ad2cp_data_data_point", "ad2cp_cell_data_point")
        for name, k in (("ad2cp_velX", 0), ("ad2cp_velY", 1), ("ad2cp_velZ", 2)):
            ds.createVariable(name, "f8", dims)[:] = vel[k]
        for name, data in (("ad2cp_time", t_ens), ("ad2cp_pitch", a_pitch),
                           ("ad2cp_roll", a_roll), ("ad2cp_heading", a_head),
                           ("ad2cp_pressure", np.interp(t_ens, t, depth) - 4.0)):
            ds.createVariable(name, "f8", ("ad2cp_data_data_point",))[:] = data
        ds.createVariable("ad2cp_cellSize", "f8", ())[...] = 2000.0
        ds.createVariable("ad2cp_blanking", "f8", ())[...] = 10.0
        ds.createVariable("ad2cp_soundspeed", "f8", ())[...] = C_INSTRUMENT * 10  # dm/s
        if coordinate_system is not None:
            ds.createVariable("ad2cp_coordinateSystem", "f8", ())[...] = coordinate_system
    return path


def _expected_relative(record):
    pitch_sign = np.where(record.ensemble_time_s - T0 < 1000, -1.0, 1.0)
    e, n, u = _true_relative_velocity(pitch_sign)
    return e, n, u


@pytest.mark.parametrize("coordinate_system", [None, 0, 1])
def test_synthetic_dive_recovers_the_known_earth_velocity(tmp_path, coordinate_system):
    path = write_synthetic_dive(tmp_path / "p9990007.nc", coordinate_system=coordinate_system)
    # down-looking: no cell near the surface, every cell kept
    dive = read_seaglider_dive(path, adcp_orientation="down")
    r = dive.record
    e, n, u = _expected_relative(r)
    # exact arithmetic up to float rounding: rotations and the sound-speed ratio invert
    # what the writer did
    np.testing.assert_allclose(r.cell_velocity_east_m_s, e, atol=1e-12)
    np.testing.assert_allclose(r.cell_velocity_north_m_s, n, atol=1e-12)
    ups = np.stack([ens.velocity_up_m_s for ens in r.ensembles])
    np.testing.assert_allclose(ups, np.asarray(u)[:, None] * np.ones((1, N_CELLS)), atol=1e-12)
    assert dive.metadata["adcp_coordinate_system"] == ("xyz" if coordinate_system == 1 else "enu")
    # TTW towards the true heading (magnetic + variation)
    bearing = np.degrees(np.arctan2(r.ttw_velocity_east_m_s, r.ttw_velocity_north_m_s))
    np.testing.assert_allclose(bearing, MAG_HEADING + MAGVAR, atol=1e-9)
    np.testing.assert_allclose(np.hypot(r.ttw_velocity_east_m_s, r.ttw_velocity_north_m_s),
                               TTW_SPEED, atol=1e-12)
    yaw = np.array([a.yaw_rad for a in r.attitudes])
    np.testing.assert_allclose(yaw, heading_deg_to_yaw_rad(MAG_HEADING + MAGVAR), atol=1e-12)


def test_heading_reference_options_differ_by_the_known_angles(tmp_path):
    path = write_synthetic_dive(tmp_path / "p9990007.nc")
    ref = read_seaglider_dive(path, adcp_orientation="down").record
    for option, offset in (("adcp", ADCP_COMPASS_ERROR), ("file", ADCP_COMPASS_ERROR - MAGVAR)):
        r = read_seaglider_dive(path, adcp_orientation="down", heading_reference=option).record
        a_ref = np.angle(ref.cell_velocity_north_m_s + 1j * ref.cell_velocity_east_m_s)
        a = np.angle(r.cell_velocity_north_m_s + 1j * r.cell_velocity_east_m_s)
        np.testing.assert_allclose(np.degrees(np.angle(np.exp(1j * (a - a_ref)))), offset,
                                   atol=1e-9)
    r = read_seaglider_dive(path, adcp_orientation="up", magnetic_variation_deg=0.0).record
    bearing = np.degrees(np.arctan2(r.ttw_velocity_east_m_s, r.ttw_velocity_north_m_s))
    np.testing.assert_allclose(bearing, MAG_HEADING, atol=1e-9)


@pytest.mark.parametrize("orientation", ["up", "down"])
def test_cell_depth_geometry(tmp_path, orientation):
    path = write_synthetic_dive(tmp_path / "p9990007.nc", pitch_deg=20.0, roll_deg=5.0)
    r = read_seaglider_dive(path, adcp_orientation=orientation,
                            qc=AdcpQcConfig(surface_blanking_m=0.0)).record
    tilt = math.cos(math.radians(20.0)) * math.cos(math.radians(5.0))
    for ens in r.ensembles:
        zg = float(r.glider_depth_at(ens.time_s))
        rng = np.arange(1, ens.n_cells + 1) * 2.0 + 0.1
        np.testing.assert_allclose(ens.cell_range_m, rng, atol=1e-12)
        sign = 1.0 if orientation == "up" else -1.0
        np.testing.assert_allclose(ens.cell_depth_m, zg - sign * rng * tilt, atol=1e-9)
    assert r.metadata["adcp_orientation"] == orientation


def test_instrument_rotation_matches_nortek_matrix_and_simple_cases():
    rng = np.random.default_rng(5)
    m = 50
    heading = rng.uniform(0, 360, m)
    pitch = rng.uniform(-60, 60, m)
    roll = rng.uniform(-40, 40, m)
    xyz = rng.normal(size=(3, m, 1))
    e, n, u = instrument_to_earth(xyz[0], xyz[1], xyz[2], heading, pitch, roll)
    for i in range(m):
        # Nortek's transform written out independently: xyz2enu = H(heading - 90) P
        hh, pp, rr = np.radians([heading[i] - 90.0, pitch[i], roll[i]])
        H = np.array([[np.cos(hh), np.sin(hh), 0], [-np.sin(hh), np.cos(hh), 0], [0, 0, 1]])
        P = np.array([[np.cos(pp), -np.sin(pp) * np.sin(rr), -np.cos(rr) * np.sin(pp)],
                      [0, np.cos(rr), -np.sin(rr)],
                      [np.sin(pp), np.sin(rr) * np.cos(pp), np.cos(pp) * np.cos(rr)]])
        expect = H @ P @ xyz[:, i, 0]
        np.testing.assert_allclose([e[i, 0], n[i, 0], u[i, 0]], expect, atol=1e-12)
    def rotate(xyz, heading, pitch, roll):
        x, y, z = (np.array([[v]], float) for v in xyz)
        return np.ravel(instrument_to_earth(x, y, z, [heading], [pitch], [roll]))

    # heading north, level: forward is north, port is west
    np.testing.assert_allclose(rotate((1, 0, 0), 0.0, 0.0, 0.0), [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(rotate((0, 1, 0), 0.0, 0.0, 0.0), [-1, 0, 0], atol=1e-12)
    # heading east, nose up 30 deg: forward points east and up
    np.testing.assert_allclose(rotate((1, 0, 0), 90.0, 30.0, 0.0),
                               [math.cos(math.radians(30)), 0, 0.5], atol=1e-12)
    # roll 30 deg starboard down: the port axis rises
    np.testing.assert_allclose(rotate((0, 1, 0), 0.0, 0.0, 30.0),
                               [-math.cos(math.radians(30)), 0, 0.5], atol=1e-12)


def test_orientation_inferred_from_the_surface_echo():
    rng = np.random.default_rng(11)
    m, c = 40, 15
    zg = np.linspace(2.0, 40.0, m)
    ranges = np.arange(1, c + 1) * 2.0 + 0.1
    pitch, roll = np.full(m, -20.0), np.zeros(m)
    smooth = 0.1 + 0.005 * rng.normal(size=(m, c))
    above = cell_depths_m(zg, ranges, pitch, roll, True) < 0
    echo = np.where(above, 0.4 * rng.normal(size=(m, c)), smooth)
    up, text = infer_orientation(zg, ranges, pitch, roll, echo, smooth, smooth)
    assert up is True, text
    up, text = infer_orientation(zg, ranges, pitch, roll, smooth, smooth, smooth)
    assert up is False, text
    deep = zg + 100.0  # no cell could be above the surface: undecided
    up, text = infer_orientation(deep, ranges, pitch, roll, smooth, smooth, smooth)
    assert up is None and "undecided" in text


def test_synthetic_qc_counts(tmp_path):
    path = write_synthetic_dive(tmp_path / "p9990007.nc", bad_cells=True)
    qc = AdcpQcConfig(surface_blanking_m=0.0, beam_angle_deg=0.0, max_tilt_deg=45.0)
    dive = read_seaglider_dive(path, qc=qc, adcp_orientation="down")
    rep = dive.qc_report
    # ensemble 8 tilted by 60 deg: 15 cells; cell (6, 7) NaN; cell (5, 3) 0.9 m/s east
    assert rep["tilt"] == N_CELLS
    assert rep["missing"] == 1
    assert rep["speed"] == 1
    assert rep["empty_ensemble"] == 1
    assert not {"vertical_mismatch", "range", "surface_blanking"} & set(rep)
    assert len(dive.record.ensembles) == 33 - 1


def test_no_post_dive_fix_is_reported_not_raised(tmp_path):
    path = write_synthetic_dive(tmp_path / "p9990007.nc", post_fix=False)
    dive = read_seaglider_dive(path, adcp_orientation="up")
    assert dive.record.post_dive_fix is None and dive.record.pre_dive_fix is not None
    assert any("post-dive GPS fix" in s for s in dive.missing)
    assert dive.qc_report["gps_fix_missing"] == 1
    assert len(dive.record.ensembles) > 20


def test_missing_adcp_variables_raise_naming_the_path(tmp_path):
    path = write_synthetic_dive(tmp_path / "p9990008.nc", adcp=False)
    with pytest.raises(DataFileError, match=r"p9990008\.nc.*no ADCP data.*ad2cp_time"):
        read_seaglider_dive(path)


def test_truncated_and_corrupt_files_raise_naming_the_path(tmp_path):
    good = write_synthetic_dive(tmp_path / "p9990007.nc")
    data = good.read_bytes()
    truncated = tmp_path / "p9990009.nc"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(DataFileError, match=r"p9990009\.nc") as info:
        read_seaglider_dive(truncated)
    assert info.value.__cause__ is not None
    garbage = tmp_path / "p9990010.nc"
    garbage.write_bytes(np.random.default_rng(1).bytes(4096))
    with pytest.raises(DataFileError, match=r"p9990010\.nc.*cannot open"):
        read_seaglider_dive(garbage)
    with pytest.raises(DataFileError, match="no such file"):
        read_seaglider_dive(tmp_path / "absent.nc")


@pytest.mark.parametrize("offset", [800, 8000])
def test_a_file_with_corrupt_hdf5_metadata_raises_naming_the_path(tmp_path, offset):
    # 4 KiB overwritten past the superblock: h5py opens the file, then raises KeyError
    # or RuntimeError ("incorrect metadata checksum") listing its variables, which once
    # escaped the reader and ended a whole mission's `process` with a traceback.
    path = write_synthetic_dive(tmp_path / "p9990011.nc")
    with open(path, "r+b") as stream:
        stream.seek(offset)
        stream.write(b"\x55" * 4096)
    with pytest.raises(DataFileError, match=r"p9990011\.nc.*(corrupt|cannot)"):
        read_seaglider_dive(path)


def test_beam_coordinates_refused(tmp_path):
    path = write_synthetic_dive(tmp_path / "p9990007.nc", coordinate_system=2)
    with pytest.raises(DataFileError, match="coordinateSystem 2"):
        read_seaglider_dive(path, adcp_orientation="up")


def test_bad_reader_options_raise():
    with pytest.raises(ValueError, match="heading_reference"):
        read_seaglider_dive("x.nc", heading_reference="north")
    with pytest.raises(ValueError, match="adcp_orientation"):
        read_seaglider_dive("x.nc", adcp_orientation="sideways")
    with pytest.raises(ValueError, match="magnetic_variation_deg"):
        read_seaglider_dive("x.nc", magnetic_variation_deg=float("nan"))


# --- qc_cells ----------------------------------------------------------------------------

def _qc_inputs(m=4, c=5):
    return dict(cell_depth_m=np.full((m, c), 50.0) - np.arange(c) * 2.0,
                cell_range_m=np.arange(1, c + 1) * 2.0 + 0.1,
                velocity_east_m_s=np.full((m, c), 0.1), velocity_north_m_s=np.full((m, c), 0.1),
                velocity_up_m_s=np.full((m, c), 0.1), pitch_rad=np.full(m, -0.3),
                roll_rad=np.zeros(m), glider_depth_m=np.full(m, 52.0),
                glider_up_velocity_m_s=np.full(m, -0.1), up_looking=True)


def test_qc_each_reason_and_first_reason_wins():
    cfg = AdcpQcConfig(max_range_m=9.0, surface_blanking_m=3.0)
    x = _qc_inputs()
    x["velocity_east_m_s"][0, 0] = np.nan                       # missing
    x["pitch_rad"][1] = math.radians(50)                         # tilt: whole ensemble
    x["velocity_up_m_s"][2, 1] = 0.3                             # vertical mismatch 0.2
    x["velocity_north_m_s"][2, 2] = 0.7                          # speed
    x["velocity_north_m_s"][2, 0] = np.nan                       # missing beats speed too
    x["cell_depth_m"][3, 0] = 1.0                                # surface blanking
    keep, rep = qc_cells(cfg, **x)
    # range: cell 4 (10.1 m) > 9 m in every ensemble not already rejected
    assert rep == Counter({"missing": 2, "tilt": 5, "vertical_mismatch": 1, "speed": 1,
                           "surface_blanking": 1, "range": 3, "empty_ensemble": 1})
    assert keep.sum() == 20 - 13
    assert set(rep) - {"empty_ensemble"} <= set(CELL_REJECTION_REASONS)


def test_qc_sidelobe_only_for_up_looking():
    cfg = AdcpQcConfig(surface_blanking_m=0.0, beam_angle_deg=60.0)
    x = _qc_inputs(m=1, c=15)
    x["glider_depth_m"] = np.array([20.0])
    x["cell_depth_m"] = 20.0 - x["cell_range_m"][None, :]
    x["pitch_rad"] = np.zeros(1)
    keep, rep = qc_cells(cfg, **x)
    # level instrument at 20 m: cells beyond 20 * cos(60 deg) = 10 m are side-lobe
    # contaminated, those above the surface (range > 20 m) go to surface blanking first
    r = x["cell_range_m"]
    assert rep["surface_sidelobe"] == int(np.sum((r > 10.0) & (r <= 20.0))) == 5
    assert rep["surface_blanking"] == int(np.sum(r > 20.0)) == 6
    x["up_looking"] = False
    _, rep = qc_cells(cfg, **x)
    assert rep["surface_sidelobe"] == 0


def test_qc_config_errors_and_apl_uw_settings():
    with pytest.raises(ConfigError, match="max_tilt_deg"):
        AdcpQcConfig(max_tilt_deg=120.0)
    with pytest.raises(ConfigError, match="max_range_m"):
        AdcpQcConfig(min_range_m=10.0, max_range_m=5.0)
    with pytest.raises(ConfigError, match="vertical_reference"):
        AdcpQcConfig(vertical_reference="gps")
    with pytest.raises(ConfigError, match="max_relative_speed_m_s"):
        AdcpQcConfig(max_relative_speed_m_s=-1.0)
    apl = apl_uw_qc_config()
    assert math.isclose(math.cos(math.radians(apl.max_tilt_deg)), 0.7)
    assert apl.vertical_reference == "flight_model"
    assert AdcpQcConfig.from_mapping(apl.to_dict()) == apl
