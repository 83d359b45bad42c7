"""Validation of the core types: every malformed value raises a ValidationError naming
its field."""

import math

import numpy as np
import pytest

from glider_adcp_nav import (
    AdcpEnsemble,
    Attitude,
    CurrentProfile,
    DepthSample,
    DiveRecord,
    GliderState,
    GpsFix,
    TtwSample,
    ValidationError,
    frames,
    geodesy,
    seawater,
)

T0 = 1.7e9


def ensemble(**kw):
    n = 3
    args = dict(time_s=T0, cell_depth_m=[10, 12, 14], cell_range_m=[2, 4, 6],
                velocity_east_m_s=[0.1, np.nan, 0.2], velocity_north_m_s=[0, 0, 0],
                velocity_up_m_s=[0] * n, quality=[1, 1, np.nan])
    args.update(kw)
    return AdcpEnsemble(**args)


def test_valid_ensemble_is_read_only_and_flags_missing_cells():
    e = ensemble()
    assert e.n_cells == 3
    assert e.valid.tolist() == [True, False, True]
    with pytest.raises(ValueError):
        e.cell_depth_m[0] = 1.0


@pytest.mark.parametrize("kw, field", [
    (dict(time_s=0.0), "AdcpEnsemble.time_s"),
    (dict(time_s=-5.0), "AdcpEnsemble.time_s"),
    (dict(time_s=math.nan), "AdcpEnsemble.time_s"),
    (dict(cell_depth_m=[]), "AdcpEnsemble.cell_depth_m"),
    (dict(cell_depth_m=[10, np.nan, 14]), "AdcpEnsemble.cell_depth_m"),
    (dict(cell_range_m=[2, 4]), "AdcpEnsemble.cell_range_m"),
    (dict(velocity_east_m_s=[10.0, 20.0, 30.0]), "AdcpEnsemble.velocity_east_m_s"),  # cm/s
    (dict(velocity_north_m_s=[0, np.inf, 0]), "AdcpEnsemble.velocity_north_m_s"),
    (dict(quality=[1, 2, 1]), "AdcpEnsemble.quality"),
])
def test_malformed_ensemble_names_the_field(kw, field):
    with pytest.raises(ValidationError, match=field.replace(".", r"\.")) as info:
        ensemble(**kw)
    assert info.value.field == field


def test_scalar_types_reject_bad_values():
    with pytest.raises(ValidationError, match="Attitude.pitch_rad"):
        Attitude(T0, 0.0, 2.0, 0.0)
    with pytest.raises(ValidationError, match="DepthSample.depth_m"):
        DepthSample(T0, 50000.0)  # centimetres, not metres
    with pytest.raises(ValidationError, match="TtwSample.velocity_east_m_s"):
        TtwSample(T0, 25.0, 0.0)  # cm/s
    with pytest.raises(ValidationError, match="GpsFix.latitude_deg"):
        GpsFix(T0, 91.0, 0.0)
    with pytest.raises(ValidationError, match="GpsFix.horizontal_std_m"):
        GpsFix(T0, 10.0, 0.0, 0.0)
    assert Attitude(T0, 7.0, 0.1, 0.0).yaw_rad == pytest.approx(7.0 - 2 * math.pi)


def test_profile_and_state_validation():
    ok = dict(time_s=T0, depth_m=[1, 3], velocity_east_m_s=[0.1, np.nan],
              velocity_north_m_s=[0, np.nan], std_east_m_s=[0.01, np.nan],
              std_north_m_s=[0.01, np.nan], observation_count=[4, 0], label="descent")
    assert CurrentProfile(**ok).n_bins == 2
    with pytest.raises(ValidationError, match="depth_m"):
        CurrentProfile(**{**ok, "depth_m": [3, 1]})
    with pytest.raises(ValidationError, match="observation_count"):
        CurrentProfile(**{**ok, "observation_count": [-1, 0]})
    with pytest.raises(ValidationError, match="label"):
        CurrentProfile(**{**ok, "label": "sideways"})
    cov = np.eye(4)
    s = GliderState(T0, 1.0, 2.0, 50.0, 0.1, 0.2, cov)
    assert s.position_std_m == (1.0, 1.0)
    cov[0, 1] = 0.5
    with pytest.raises(ValidationError, match="symmetric"):
        GliderState(T0, 1.0, 2.0, 50.0, 0.1, 0.2, cov)


def test_dive_record_order_duplicates_and_fixes():
    depths = [DepthSample(T0 + i, d) for i, d in enumerate([0, 5, 20, 40, 20, 5, 0])]
    fixes = [GpsFix(T0 - 10, 10, 20), GpsFix(T0 + 0, 10, 20), GpsFix(T0 + 7, 10.01, 20)]
    with pytest.raises(ValidationError, match="strictly increasing"):
        DiveRecord(ensembles=(), depths=tuple(reversed(depths)))
    rec, removed = DiveRecord.from_unsorted(depths=list(reversed(depths)) + [depths[2]],
                                            gps_fixes=fixes)
    assert removed == {"duplicate_depths": 1}
    assert rec.bottom_time_s == T0 + 3
    assert rec.submerged_interval_s == (T0 + 1, T0 + 5)
    assert rec.pre_dive_fix.time_s == T0 + 0
    assert rec.post_dive_fix.time_s == T0 + 7
    names = [name for _, name, _ in rec.iter_samples()]
    assert names[0] == "gps_fixes" and names.count("depths") == 7


def test_heading_yaw_round_trip_and_quaternion():
    headings = np.array([0.0, 45.0, 90.0, 180.0, 270.0, 359.0])
    yaw = frames.heading_deg_to_yaw_rad(headings)
    np.testing.assert_allclose(frames.yaw_rad_to_heading_deg(yaw), headings, atol=1e-9)
    assert yaw[0] == pytest.approx(math.pi / 2)    # north is +90 deg from east
    assert yaw[2] == pytest.approx(0.0)            # east
    rng = np.random.default_rng(1)
    for _ in range(200):
        y, p, r = rng.uniform(-3, 3), rng.uniform(-1.5, 1.5), rng.uniform(-3, 3)
        q = frames.quaternion_from_attitude(y, p, r)
        back = frames.attitude_from_quaternion(*q)
        again = frames.quaternion_from_attitude(*back)
        np.testing.assert_allclose(again, q if q[3] * again[3] >= 0 else -np.array(q),
                                   atol=1e-9)
    # Nose-up pitch points the body x axis upward in ENU.
    forward = frames.rotation_matrix_from_attitude(0.0, 0.3, 0.0) @ [1, 0, 0]
    assert forward[2] == pytest.approx(math.sin(0.3))
    # Positive roll puts the starboard (-y) wing down.
    starboard = frames.rotation_matrix_from_attitude(0.0, 0.0, 0.2) @ [0, -1, 0]
    assert starboard[2] < 0


def test_geodesy_and_seawater_round_trips():
    ltp = geodesy.LocalTangentPlane(47.6, -122.3)
    e, n = ltp.to_enu(47.61, -122.29)
    assert n == pytest.approx(1112.0, rel=0.01)  # 0.01 deg latitude ~ 1.11 km
    lat, lon = ltp.to_geodetic(e, n)
    assert lat == pytest.approx(47.61, abs=1e-12) and lon == pytest.approx(-122.29, abs=1e-12)
    z = np.array([0.0, 10.0, 500.0, 1000.0])
    p = seawater.pressure_from_depth(z, 30.0)
    np.testing.assert_allclose(seawater.depth_from_pressure(p, 30.0), z, atol=1e-6)
    assert p[3] == pytest.approx(1010.0, rel=0.01)  # ~1 dbar per metre


def test_config_from_yaml_sections(tmp_path):
    """from_yaml reads one section, or the whole file when the section is optional and
    absent; unknown keys and bad files raise errors naming the field or path."""
    from glider_adcp_nav import ConfigError, DataFileError
    from glider_adcp_nav.qc import AdcpQcConfig

    whole = tmp_path / "qc.yaml"
    whole.write_text("max_tilt_deg: 30\n")
    sectioned = tmp_path / "all.yaml"
    sectioned.write_text("qc:\n  max_tilt_deg: 20\nother: {}\n")
    assert AdcpQcConfig.from_yaml(whole, "qc", section_required=False).max_tilt_deg == 30.0
    assert AdcpQcConfig.from_yaml(sectioned, "qc").max_tilt_deg == 20.0
    with pytest.raises(DataFileError, match="no section 'qc'"):
        AdcpQcConfig.from_yaml(whole, "qc")
    bad = tmp_path / "bad.yaml"
    bad.write_text("qc: [1, 2\n")
    with pytest.raises(DataFileError, match="bad.yaml: cannot read"):
        AdcpQcConfig.from_yaml(bad, "qc")
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text("max_tilt: 3\n")
    with pytest.raises(ConfigError, match="AdcpQcConfig.max_tilt"):
        AdcpQcConfig.from_yaml(unknown)


@pytest.mark.parametrize("kind", [Attitude, DepthSample, TtwSample])
def test_samples_from_columns_equal_the_constructor_and_refuse_the_same(kind):
    """The column checks are the constructor's: hostile values (NaN, inf, each bound and
    just beyond it, implausible times) accepted or refused alike, accepted ones equal."""
    from glider_adcp_nav.types import samples_from_columns

    rng = np.random.default_rng(11)
    n = 4000
    specials = np.array([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e3, -1e3, 1e3 + 1e-9,
                         math.pi / 2, -math.pi / 2, math.pi, -math.pi, math.pi + 1e-12,
                         5.0, -5.0, 5.0 + 1e-12, -10.0, -10.0 - 1e-9, 11000.0, 11000.1])
    n_fields = len(kind.__dataclass_fields__) - 1
    columns = [np.where(rng.random(n) < 0.3, rng.choice(specials, n), rng.normal(0, 3, n))
               for _ in range(n_fields)]
    times = np.where(rng.random(n) < 0.1, rng.choice([math.nan, 0.0, 6.3e8, math.inf], n),
                     1.75e9 + np.arange(n))
    got = samples_from_columns(kind, times, *columns)
    for k, sample in enumerate(got):
        try:
            want = kind(times[k], *(float(c[k]) for c in columns))
        except ValidationError:
            want = None
        if want is None or sample is None:
            assert want is sample, (k, times[k], [c[k] for c in columns])
            continue
        assert type(sample) is kind
        for name in kind.__dataclass_fields__:
            a, b = getattr(sample, name), getattr(want, name)
            assert a == b or (math.isnan(a) and math.isnan(b)), (name, a, b)
    assert 0.1 * n < sum(s is None for s in got) < 0.9 * n  # both kinds were exercised
