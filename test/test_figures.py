"""Figures pilots read: the dive figure's title, APL-UW profiles, DACs and post-dive fix
(from what the reader loaded), and the mission section from a mission file."""

from pathlib import Path

import numpy as np
import pytest

from glider_adcp_nav import plotting
from glider_adcp_nav.batch import solve
from glider_adcp_nav.errors import DataFileError
from glider_adcp_nav.estimators.inverse import InverseConfig
from glider_adcp_nav.io.load import load_dive

BAGS = Path(__file__).resolve().parents[1] / "bags"
PNG = b"\x89PNG\r\n\x1a\n"


def _captured(monkeypatch):
    seen = {}
    real = plotting.plot_solution

    def spy(solution, path, **kwargs):
        seen.update(kwargs)
        real(solution, path, **kwargs)

    monkeypatch.setattr(plotting, "plot_solution", spy)
    return seen


@pytest.mark.slow
@pytest.mark.data
def test_a_real_dive_figure_carries_the_references(seaglider_data_dir, tmp_path,
                                                   monkeypatch):
    loaded = load_dive(seaglider_data_dir / "sg171_ekamsat" / "p1710101.nc")
    solution = solve("inverse2", loaded.record, InverseConfig())
    seen = _captured(monkeypatch)
    plotting.plot_dive(solution, loaded, tmp_path / "d.png")
    assert (tmp_path / "d.png").read_bytes()[:8] == PNG
    assert seen["title"].startswith("glider SG171 dive 101, 2024-05-27")
    assert set(seen["references"]) == {"APL-UW descent", "APL-UW ascent"}
    assert set(seen["dac_m_s"]) == {"DAC (GPS - model TTW)", "basestation DAC",
                                    f"{solution.method} DAC"}
    east, north = seen["post_dive_fix_m"]
    assert 500 < north < 2000  # SG171 surfaced ~1.2 km north of where it dived


def test_a_simulated_dive_has_no_references_but_its_fix(tmp_path, monkeypatch):
    loaded = load_dive(BAGS / "downlooking_shallow_seed1.mcap-bag")
    solution = solve("inverse", loaded.record, InverseConfig())
    seen = _captured(monkeypatch)
    plotting.plot_dive(solution, loaded, tmp_path / "d.png")
    assert seen["references"] == {} and "basestation DAC" not in seen["dac_m_s"]
    assert seen["post_dive_fix_m"] is not None
    assert "UTC" in seen["title"]


@pytest.mark.slow
def test_mission_section_from_the_mission_file(tmp_path):
    from glider_adcp_nav.cli import main

    mission = tmp_path / "m"
    mission.mkdir()
    for stem in ("realtime_subset_seed1", "realtime_subset_seed1_dive002"):
        (mission / f"{stem}.mcap-bag").symlink_to(BAGS / f"{stem}.mcap-bag")
    out = tmp_path / "out"
    assert main(["process", str(mission), "-o", str(out), "--figures", "-q"]) == 0
    for name in ("mission_inverse2.png", "realtime_subset_seed1_inverse2.png"):
        assert (out / name).read_bytes()[:8] == PNG
    with pytest.raises(DataFileError, match="cannot read the mission file"):
        plotting.plot_mission_section(tmp_path / "absent.nc", tmp_path / "x.png")


def test_a_gap_between_missions_stretches_no_profile():
    """Two missions a month apart: each profile's column ("nearest" shading: edges half
    way to its neighbours) stays as wide as the spacing of its own mission."""
    day = 86400.0
    time_s = np.array([0.0, 3600.0, 7200.0, 30 * day, 30 * day + 3600.0, 30 * day + 7200.0])
    u = np.ones((6, 3))
    t, cu, _ = plotting.section_columns(time_s, u, u.copy())
    edges = 0.5 * (t[1:] + t[:-1])
    real = np.flatnonzero(np.isfinite(cu[:, 0]))
    for k in real[1:-1]:  # every inner profile: its column is 3600 s wide
        assert edges[k] - edges[k - 1] == pytest.approx(3600.0)
    assert t.size == 8 and np.isnan(cu[3:5]).all()
    assert edges[real[2]] - t[real[2]] == pytest.approx(1800.0)  # the last before the gap


def test_missions_months_apart_are_drawn_side_by_side(tmp_path):
    """Each segment a day or more from the next gets its own time axis (on one axis
    the shared real missions were hairlines over five months)."""
    day = 86400.0
    t = np.array([0.0, 3600.0, 40 * day, 40 * day + 3600.0, 90 * day])
    assert plotting.mission_segments(t) == [slice(0, 2), slice(2, 4), slice(4, 5)]
    assert plotting.mission_segments(t[:2]) == [slice(0, 2)]


def test_an_empty_leg_does_not_take_its_dives_column():
    # dive 1: a descent and an ascent without data, stamped alike (p2650001's case);
    # dive 2: both legs. Columns: dive 1's descent, dive 2's two legs.
    nan = np.full(4, np.nan)
    time_s = np.array([100.0, 100.0, 400.0, 700.0])
    u = np.array([np.ones(4), nan, 2 * np.ones(4), 3 * np.ones(4)])
    t, cu, cv = plotting.section_columns(time_s, u, u.copy())
    assert t.tolist() == [100.0, 400.0, 700.0]
    assert cu[:, 0].tolist() == [1.0, 2.0, 3.0] and np.array_equal(cu, cv)
    # nothing but empty profiles: shown as they are (a blank section, no error)
    t, cu, _ = plotting.section_columns(time_s, np.full((4, 4), np.nan), np.full((4, 4), np.nan))
    assert t.size == 4 and np.isnan(cu).all()
