"""ADCP orientation: the two witnesses on every shared real dive, the cell-consistency
test on dives whose surface echo is removed, and the mission rule (inherit, contradict)."""

import shutil

import netCDF4
import numpy as np
import pytest

from glider_adcp_nav.cli import main
from glider_adcp_nav.errors import DataFileError
from glider_adcp_nav.io.load import load_dive_inputs
from glider_adcp_nav.io.orientation import (
    OrientationDecision,
    cell_consistency_test,
    cell_depths_m,
    mission_orientations,
)
from glider_adcp_nav.io.seaglider import (
    OrientationUndecided,
    cell_ranges_m,
    read_adcp_orientation,
    read_seaglider_dive,
)

KNOWN = {"sg171_upward": "up", "sg171_ekamsat": "up", "sg265_downward": "down"}


def _files(data_dir, folder):
    return sorted((data_dir / folder).glob("p*.nc"))


@pytest.mark.data
@pytest.mark.slow
def test_every_shared_dive_loads_without_a_flag_with_its_known_orientation(
        seaglider_data_dir):
    for folder, orientation in KNOWN.items():
        loaded = load_dive_inputs(seaglider_data_dir / folder)
        assert len(loaded) == (3 if folder == "sg171_ekamsat" else 5)
        for dive in loaded:
            assert dive.metadata["adcp_orientation"] == orientation, dive.path.name
            source = dive.metadata["adcp_orientation_source"]
            assert "cell-consistency test" in source and "surface-echo test" in source


@pytest.mark.data
@pytest.mark.slow
def test_the_cell_consistency_witness_alone_gets_every_dive_right(seaglider_data_dir):
    """Held-out check of the 1 m bin / 1.1 ratio setting: each witness separately."""
    decided = 0
    for folder, orientation in KNOWN.items():
        for path in _files(seaglider_data_dir, folder):
            evidence = read_adcp_orientation(path).evidence
            cells = evidence.split("; ")[0]
            if "undecided" in cells:
                continue  # too few degrees of freedom (p1710001: 10 ensembles)
            ratio = float(cells.split("down/up ")[1].split()[0])
            assert (ratio > 1.1) == (orientation == "up"), (path.name, cells)
            assert (ratio < 1 / 1.1) == (orientation == "down"), (path.name, cells)
            decided += 1
    assert decided >= 12


def _blank_surface_cells(src, dst, up_looking_geometry=True):
    """Copy `src` with every cell that an up-looking instrument would place above
    1 m depth set to NaN: no surface echo is left for the surface-echo test."""
    shutil.copy(src, dst)
    with netCDF4.Dataset(dst, "a") as ds:
        t = np.ma.filled(ds["ad2cp_time"][:].astype(float), np.nan)
        ts = np.ma.filled(ds["time"][:].astype(float), np.nan)
        z = np.ma.filled(ds["depth"][:].astype(float), np.nan)
        ok = np.isfinite(ts) & np.isfinite(z)
        zg = np.interp(t, ts[ok], z[ok])
        vx = ds["ad2cp_velX"][:]
        rng = cell_ranges_m(vx.shape[1], float(ds["ad2cp_cellSize"][:].ravel()[0]),
                            float(ds["ad2cp_blanking"][:].ravel()[0]))
        pitch = np.ma.filled(ds["ad2cp_pitch"][:].astype(float), 0.0)
        roll = np.ma.filled(ds["ad2cp_roll"][:].astype(float), 0.0)
        above = cell_depths_m(zg, rng, pitch, roll, True) < 1.0
        for name in ("ad2cp_velX", "ad2cp_velY", "ad2cp_velZ"):
            values = np.ma.filled(ds[name][:].astype(float), np.nan)
            values[above] = np.nan
            ds[name][:] = values
    return dst


@pytest.mark.data
@pytest.mark.parametrize("folder,name", [("sg171_upward", "p1710003.nc"),
                                         ("sg171_ekamsat", "p1710101.nc"),
                                         ("sg265_downward", "p2650003.nc")])
@pytest.mark.slow
def test_without_surface_echo_the_cells_decide(seaglider_data_dir, tmp_path, folder, name):
    path = _blank_surface_cells(seaglider_data_dir / folder / name, tmp_path / name)
    decision = read_adcp_orientation(path)
    assert "surface-echo test undecided" in decision.evidence
    assert decision.label == KNOWN[folder], decision.evidence
    dive = read_seaglider_dive(path)
    assert dive.metadata["adcp_orientation"] == KNOWN[folder]


def test_cell_consistency_on_synthetic_sheared_water():
    """A strongly sheared ocean seen by a descending glider: the right geometry fits,
    the mirrored one does not; without shear nothing can be told."""
    rng_gen = np.random.default_rng(5)
    m, c = 60, 15
    zg = np.r_[np.linspace(10, 120, m // 2), np.linspace(120, 10, m // 2)]
    ranges = np.arange(1, c + 1) * 2.0 + 0.5
    pitch, roll = np.where(np.arange(m) < m // 2, -20.0, 20.0), np.zeros(m)
    glider_e = 0.2 + 0.02 * rng_gen.normal(size=m)
    for up in (True, False):
        z = cell_depths_m(zg, ranges, pitch, roll, up)
        ocean = 0.3 * np.sin(z / 9.0)
        noise = 0.005 * rng_gen.normal(size=(m, c))
        ve = ocean - glider_e[:, None] + noise
        vn = 0.5 * ocean + noise
        verdict, text = cell_consistency_test(zg, ranges, pitch, roll, ve, vn)
        assert verdict is up, text
    flat = np.zeros((m, c)) + 0.005 * rng_gen.normal(size=(m, c))
    verdict, text = cell_consistency_test(zg, ranges, pitch, roll, flat, flat)
    assert verdict is None and "undecided" in text


def test_mission_rule_inherits_and_names_contradicting_dives():
    up = OrientationDecision(True, "cells say up")
    down = OrientationDecision(False, "cells say down")
    none = OrientationDecision(None, "nothing to tell")
    out = mission_orientations([("a.nc", "171", up), ("b.nc", "171", none),
                                ("c.nc", "265", down)])
    assert out["a.nc"] == ("up", "cells say up")
    assert out["b.nc"][0] == "up" and out["b.nc"][1].startswith("mission: as 1 other")
    assert out["c.nc"][0] == "down"
    with pytest.raises(DataFileError, match=r"up on a\.nc, down on c\.nc.*--adcp-orientation"):
        mission_orientations([("a.nc", "171", up), ("c.nc", "171", down)])
    with pytest.raises(DataFileError, match=r"b\.nc.*--adcp-orientation"):
        mission_orientations([("b.nc", "171", none)])


def _make_undecided(src, dst):
    """Copy `src` keeping only three ensembles: neither witness has enough cells."""
    shutil.copy(src, dst)
    with netCDF4.Dataset(dst, "a") as ds:
        for name in ("ad2cp_velX", "ad2cp_velY", "ad2cp_velZ"):
            values = np.ma.filled(ds[name][:].astype(float), np.nan)
            values[3:] = np.nan
            ds[name][:] = values
    return dst


@pytest.mark.data
@pytest.mark.slow
def test_an_undecided_dive_inherits_its_missions_orientation(seaglider_data_dir, tmp_path,
                                                             capsys):
    mission = tmp_path / "sg265"
    mission.mkdir()
    files = _files(seaglider_data_dir, "sg265_downward")[:3]
    for f in files[:2]:
        shutil.copy(f, mission / f.name)
    weak = _make_undecided(files[2], mission / files[2].name)
    with pytest.raises(OrientationUndecided, match="--adcp-orientation up\\|down"):
        read_seaglider_dive(weak)
    loaded = {d.path.name: d for d in load_dive_inputs(mission)}
    inherited = loaded[weak.name].metadata
    assert inherited["adcp_orientation"] == "down"
    assert inherited["adcp_orientation_source"].startswith("mission: as 2 other dive(s)")
    # alone it is an error a pilot can act on; with its mission the batch goes through
    assert main(["process", str(weak), "-o", str(tmp_path / "alone.nc")]) == 1
    assert "--adcp-orientation" in capsys.readouterr().err
    out = tmp_path / "products"
    # (1: the weak dive keeps 3 ensembles, too few for a profile; its product is written)
    assert main(["process", str(mission), "-o", str(out), "-q"]) == 1
    assert "2 of 3 dives done, 1 without a profile, 0 failed" in capsys.readouterr().out
    with netCDF4.Dataset(out / f"{weak.stem}_inverse2.nc") as ds:
        assert ds.adcp_orientation == "down"
        assert ds.adcp_orientation_source.startswith("mission:")
    # run again: the orientation the mission rule filled in is the settings' "auto", so
    # the dive is done before, not "made with other settings"
    assert main(["process", str(mission), "-o", str(out), "-q"]) == 1
    printed = capsys.readouterr()
    assert "other settings" not in printed.err
    assert "2 of 3 dives done, 1 without a profile, 0 failed" in printed.out


@pytest.mark.data
@pytest.mark.slow
def test_a_contradicting_mission_is_an_error_naming_the_dives(seaglider_data_dir, tmp_path,
                                                              capsys):
    mission = tmp_path / "mixed"
    mission.mkdir()
    shutil.copy(_files(seaglider_data_dir, "sg171_upward")[2], mission / "p1710003.nc")
    # a down-looking dive filed under the same glider
    shutil.copy(_files(seaglider_data_dir, "sg265_downward")[2], mission / "p1710004.nc")
    with pytest.raises(DataFileError, match=r"up on .*p1710003\.nc, down on .*p1710004\.nc"):
        load_dive_inputs(mission)
    out = tmp_path / "products"
    assert main(["process", str(mission), "-o", str(out), "-q"]) == 1
    err = capsys.readouterr().err
    assert "contradicts" in err and "p1710003.nc" in err and "p1710004.nc" in err
    assert not list(out.glob("p*_inverse2.nc"))  # nothing rests on a doubtful geometry
