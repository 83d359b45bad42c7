"""`DiveScenario`: every parameter of a simulated Seaglider dive, and the named scenarios.

All defaults sit here, once (the paper-like dive: 750 m, 15 s ensembles, up-looking
ADCP). Named scenarios are YAML files in ``simulation/scenarios/`` that override some
fields; `load_scenario` accepts a name from `SCENARIO_NAMES` or a path to such a file.

Definitions the fields rely on:
- ``ttw_scale`` = true TTW speed / hydrodynamic-model TTW speed. The model reports
  ``true_speed / ttw_scale``: 1.25 means the model is 20 % slow (real gliders show a
  model speed of 0.6-1.2x the real one, i.e. ttw_scale 0.83-1.67).
- ``ttw_heading_offset_deg``: model TTW direction minus the true direction of motion
  (e.g. an uncorrected magnetic declination), compass degrees (clockwise positive).
- Headings are compass degrees (clockwise from true north) in this file only; the
  simulator converts them to ENU yaw with `glider_adcp_nav.frames`.
- ADCP cell n (1..n_cells) is at range ``n * cell_size_m + blanking_m`` along the
  instrument axis (the body z axis): depth = glider depth -/+ range cos(pitch) cos(roll)
  for an up/down-looking instrument (the APL-UW convention).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from ..config import ConfigBase, read_yaml_mapping, setting
from ..errors import ConfigError
from ..types import MIN_PLAUSIBLE_TIME_S

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"

#: The bundled named scenarios (files ``scenarios/<name>.yaml``).
SCENARIO_NAMES = ("paper_like", "realtime_subset", "downlooking_shallow", "strong_shear",
                  "tidal", "model_slow", "turning", "raw_realtime", "declination",
                  "real_like", "leg_model_error")

_ORIENTATIONS = ("up", "down")
_OSCILLATION_MODES = ("barotropic", "mode1")


@dataclasses.dataclass(frozen=True)
class DiveScenario(ConfigBase):
    """Parameters of one simulated dive (and of each dive of a simulated mission)."""

    # --- identity, place and time -------------------------------------------------------
    name: str = setting("custom", "scenario name (recorded in the record metadata)")
    record_start_time_s: float = setting(1717200000.0, "time of the first sample of the "
                                         "record (2024-06-01T00:00Z)", "s since epoch")
    latitude_deg: float = setting(15.0, "true latitude at the pre-dive GPS fix (the datum)",
                                  "deg")
    longitude_deg: float = setting(88.0, "true longitude at the pre-dive GPS fix", "deg")

    # --- dive geometry and flight -------------------------------------------------------
    max_depth_m: float = setting(750.0, "target depth of the bottom turn", "m")
    descent_speed_m_s: float = setting(0.10, "vertical speed on the descent", "m/s")
    ascent_speed_m_s: float = setting(0.10, "vertical speed on the ascent", "m/s")
    horizontal_ttw_speed_m_s: float = setting(0.25, "true horizontal through-water speed "
                                              "at full vertical speed", "m/s")
    flight_ramp_s: float = setting(60.0, "time to reach full speed after leaving the "
                                   "surface", "s")
    bottom_turn_s: float = setting(180.0, "duration of the bottom turn (vertical speed "
                                   "reverses, horizontal speed dips)", "s")
    flight_speed_noise_fraction: float = setting(0.03, "std of the slow relative variation "
                                                 "of the flight speed", "1")
    flight_speed_correlation_s: float = setting(300.0, "correlation time of that variation",
                                                "s")
    heading_deg: float = setting(45.0, "true heading on the descent (compass)", "deg")
    ascent_heading_change_deg: float = setting(0.0, "heading change at the bottom turn",
                                               "deg")
    heading_turn_rate_deg_per_h: float = setting(0.0, "steady turn rate while submerged "
                                                 "(0 = constant heading)", "deg/h")
    heading_wobble_deg: float = setting(3.0, "std of the heading oscillation about the "
                                        "target", "deg")
    heading_wobble_correlation_s: float = setting(120.0, "correlation time of the heading "
                                                  "wobble", "s")
    pitch_deg: float = setting(20.0, "magnitude of the nominal pitch (nose down on the "
                               "descent, up on the ascent)", "deg")
    pitch_noise_deg: float = setting(1.5, "std of the true pitch about nominal", "deg")
    roll_bias_deg: float = setting(0.0, "mean roll (starboard down positive)", "deg")
    roll_noise_deg: float = setting(2.0, "std of the true roll about its mean", "deg")
    attitude_correlation_s: float = setting(60.0, "correlation time of pitch/roll noise", "s")
    surface_depth_m: float = setting(0.3, "depth of the pressure sensor at the surface", "m")

    # --- surface intervals and GPS ------------------------------------------------------
    surface_before_s: float = setting(900.0, "surface time in the record before the dive",
                                      "s")
    surface_after_s: float = setting(900.0, "surface time in the record after the dive", "s")
    gps_fixes_before: int = setting(3, "GPS fixes before the dive (the last is the "
                                    "pre-dive fix)")
    gps_fixes_after: int = setting(3, "GPS fixes after surfacing")
    gps_fix_interval_s: float = setting(240.0, "time between consecutive fixes", "s")
    gps_last_fix_lead_s: float = setting(60.0, "time from the pre-dive fix to leaving the "
                                         "surface", "s")
    gps_first_fix_delay_s: float = setting(120.0, "time from surfacing to the first fix", "s")
    gps_noise_m: float = setting(5.0, "std of each horizontal fix component", "m")
    surface_windage_east_m_s: float = setting(
        0.0, "mean windage/slip at the surface, east: the glider drifts with the surface "
             "current plus this (wind on the hull and antenna, Stokes drift)", "m/s")
    surface_windage_north_m_s: float = setting(0.0, "the same, north", "m/s")
    surface_windage_std_m_s: float = setting(
        0.0, "std per component of the windage's change from one surfacing to the next "
             "(each surfacing draws its own)", "m/s")

    # --- navigation sensors -------------------------------------------------------------
    truth_interval_s: float = setting(1.0, "truth time step; every sensor interval is a "
                                      "multiple of it", "s")
    depth_interval_s: float = setting(5.0, "depth (pressure) sample interval", "s")
    attitude_interval_s: float = setting(5.0, "attitude sample interval", "s")
    ttw_interval_s: float = setting(5.0, "flight-model TTW sample interval", "s")
    ttw_offset_s: float = setting(2.0, "TTW sample times lag the depth sample times by "
                                  "this (they are on another sensor's clock)", "s")
    depth_noise_m: float = setting(0.05, "std of the depth sensor", "m")
    attitude_heading_noise_deg: float = setting(0.5, "std of the compass", "deg")
    attitude_tilt_noise_deg: float = setting(0.2, "std of the pitch/roll sensors", "deg")

    # --- hydrodynamic flight model ------------------------------------------------------
    ttw_scale: float = setting(1.1, "true TTW speed / model TTW speed", "1")
    ascent_ttw_scale: float = setting(0.0, "true TTW speed / model TTW speed after the "
                                      "deepest point (a flight model whose error differs "
                                      "between descent and ascent); 0 = ttw_scale", "1")
    ttw_heading_offset_deg: float = setting(0.0, "model TTW direction minus true "
                                            "direction", "deg")
    ttw_speed_noise_fraction: float = setting(0.03, "relative std of the model speed "
                                              "noise (white)", "1")
    ttw_heading_noise_deg: float = setting(2.0, "std of the model direction noise", "deg")
    ttw_drift_fraction: float = setting(0.03, "std of a slowly varying relative error of "
                                        "the model speed (AR(1); ttw_scale is its mean)",
                                        "1")
    ttw_drift_correlation_s: float = setting(1800.0, "correlation time of that error", "s")

    # --- ADCP ---------------------------------------------------------------------------
    adcp_orientation: str = setting("up", "'up' or 'down' looking ADCP")
    ensemble_interval_s: float = setting(15.0, "time between ADCP ensembles (15 full "
                                         "rate, 60 real-time subset)", "s")
    ensemble_offset_s: float = setting(7.0, "ensemble times lag the depth sample times by "
                                       "this (the ADCP pings on its own schedule)", "s")
    n_cells: int = setting(15, "ADCP cells per ensemble")
    cell_size_m: float = setting(2.0, "ADCP cell size", "m")
    blanking_m: float = setting(0.1, "ADCP blanking distance", "m")
    usable_range_m: float = setting(12.5, "mean usable range (scatterers)", "m")
    usable_range_std_m: float = setting(1.5, "std of the slow usable-range variation", "m")
    usable_range_correlation_s: float = setting(600.0, "correlation time of the usable "
                                                "range", "s")
    beyond_range_noise_m_s: float = setting(0.0, "0: cells beyond the usable range are "
                                            "NaN (a quality-controlled record); > 0: they "
                                            "are kept with this much extra noise and low "
                                            "quality (raw data, for testing QC)", "m/s")
    usable_range_loss_m_per_km: float = setting(2.0, "decrease of the usable range with "
                                                "depth (fewer scatterers)", "m/km")
    cell_noise_m_s: float = setting(0.015, "std of the per-cell noise at the first cell",
                                    "m/s")
    ensemble_noise_m_s: float = setting(0.005, "std of a noise common to all cells of an "
                                        "ensemble (motion, compass)", "m/s")
    cell_noise_range_growth: float = setting(0.5, "relative growth of the noise std from "
                                             "the first to the last cell", "1")
    outlier_probability: float = setting(0.003, "probability that a cell is an outlier", "1")
    outlier_std_m_s: float = setting(0.3, "std of the outlier error", "m/s")
    cell_dropout_probability: float = setting(0.01, "probability that a cell is missing", "1")
    ensemble_dropout_probability: float = setting(0.01, "probability that an ensemble is "
                                                  "missing", "1")
    descent_gap_depth_m: float = setting(60.0, "no usable ensembles on the descent above "
                                         "this depth", "m")
    ascent_gap_depth_m: float = setting(5.0, "no ensembles on the ascent above this depth",
                                        "m")
    bottom_gap_s: float = setting(240.0, "no ensembles in this window centred on the "
                                  "bottom turn", "s")
    sidelobe_fraction: float = setting(0.1, "cells within this fraction of the distance "
                                       "to a boundary (surface/seafloor) are contaminated",
                                       "1")
    seafloor_depth_m: float = setting(0.0, "sea-floor depth seen by a down-looking ADCP "
                                      "(0 = out of range)", "m")
    adcp_heading_offset_deg: float = setting(0.0, "rotation of the ADCP velocities "
                                             "(uncorrected declination)", "deg")

    # --- ocean current field ------------------------------------------------------------
    surface_current_east_m_s: float = setting(0.15, "mean current at the surface, east",
                                              "m/s")
    surface_current_north_m_s: float = setting(0.05, "mean current at the surface, north",
                                               "m/s")
    deep_current_east_m_s: float = setting(0.02, "mean current at depth, east", "m/s")
    deep_current_north_m_s: float = setting(-0.03, "mean current at depth, north", "m/s")
    shear_decay_depth_m: float = setting(150.0, "e-folding depth of the surface-"
                                         "intensified part", "m")
    structure_amplitude_m_s: float = setting(0.05, "amplitude of the sinusoidal vertical "
                                             "structure", "m/s")
    structure_wavelength_m: float = setting(400.0, "its vertical wavelength", "m")
    structure_phase_deg: float = setting(0.0, "its phase at the surface", "deg")
    finestructure_amplitude_m_s: float = setting(0.015, "rms of the seeded random fine "
                                                 "structure", "m/s")
    finestructure_min_wavelength_m: float = setting(20.0, "shortest fine-structure "
                                                    "wavelength", "m")
    finestructure_max_wavelength_m: float = setting(300.0, "longest fine-structure "
                                                    "wavelength", "m")
    finestructure_components: int = setting(12, "number of fine-structure sinusoids")
    oscillation_amplitude_m_s: float = setting(0.06, "major-axis amplitude of the tidal/"
                                               "inertial oscillation", "m/s")
    oscillation_period_s: float = setting(44714.0, "its period (M2 = 44714 s)", "s")
    oscillation_phase_deg: float = setting(0.0, "its phase at t = 0 (epoch)", "deg")
    oscillation_axis_deg: float = setting(30.0, "compass direction of the major axis", "deg")
    oscillation_ellipticity: float = setting(0.5, "minor/major axis ratio (positive = "
                                             "clockwise rotation)", "1")
    oscillation_mode: str = setting("mode1", "'barotropic' (depth-uniform) or 'mode1' "
                                    "(cos(pi z / H), reversing at H/2)")
    oscillation_mode_depth_m: float = setting(1000.0, "H of the mode-1 structure", "m")
    slow_variation_amplitude_m_s: float = setting(0.05, "amplitude of the slowly rotating "
                                                  "surface-intensified current", "m/s")
    slow_variation_period_s: float = setting(864000.0, "its rotation period (10 days)", "s")

    # --- truth products and missions ----------------------------------------------------
    profile_depth_step_m: float = setting(1.0, "depth step of the true descent/ascent "
                                          "profiles", "m")
    mission_gap_s: float = setting(0.0, "extra surface time between the records of "
                                   "consecutive mission dives", "s")
    mission_heading_change_deg: float = setting(0.0, "heading change from one mission dive "
                                                "to the next (180 = back and forth)", "deg")

    def __post_init__(self):
        self.check("name", isinstance(self.name, str) and self.name != "",
                   "must be a non-empty string")
        self.check("record_start_time_s", _is_number(self.record_start_time_s)
                   and self.record_start_time_s >= MIN_PLAUSIBLE_TIME_S,
                   "must be an epoch time after 1990-01-01")
        self.check("latitude_deg", _is_number(self.latitude_deg)
                   and abs(self.latitude_deg) <= 80.0, "must be within 80 deg of the equator")
        self.check("longitude_deg", _is_number(self.longitude_deg)
                   and -180.0 <= self.longitude_deg <= 180.0, "must be in [-180, 180]")
        self.check_positive(
            "max_depth_m", "descent_speed_m_s", "ascent_speed_m_s", "horizontal_ttw_speed_m_s",
            "flight_ramp_s", "bottom_turn_s", "flight_speed_correlation_s",
            "heading_wobble_correlation_s", "pitch_deg", "attitude_correlation_s",
            "surface_before_s", "surface_after_s", "gps_fix_interval_s",
            "gps_last_fix_lead_s", "gps_first_fix_delay_s", "gps_noise_m",
            "truth_interval_s", "depth_interval_s", "attitude_interval_s", "ttw_interval_s",
            "ttw_scale", "ttw_drift_correlation_s", "ensemble_interval_s", "cell_size_m",
            "usable_range_m",
            "usable_range_correlation_s", "cell_noise_m_s", "shear_decay_depth_m",
            "structure_wavelength_m", "finestructure_min_wavelength_m",
            "finestructure_max_wavelength_m", "oscillation_period_s",
            "oscillation_mode_depth_m", "slow_variation_period_s", "profile_depth_step_m")
        self.check_positive(
            "flight_speed_noise_fraction", "heading_wobble_deg", "pitch_noise_deg",
            "roll_noise_deg", "surface_depth_m", "depth_noise_m", "attitude_heading_noise_deg",
            "attitude_tilt_noise_deg", "ttw_speed_noise_fraction", "ttw_heading_noise_deg",
            "ttw_drift_fraction",
            "blanking_m", "usable_range_std_m", "cell_noise_range_growth", "outlier_std_m_s",
            "descent_gap_depth_m", "ascent_gap_depth_m", "bottom_gap_s", "sidelobe_fraction",
            "seafloor_depth_m", "structure_amplitude_m_s", "ttw_offset_s",
            "ensemble_offset_s", "usable_range_loss_m_per_km", "ensemble_noise_m_s",
            "beyond_range_noise_m_s",
            "finestructure_amplitude_m_s",
            "oscillation_amplitude_m_s", "slow_variation_amplitude_m_s", "mission_gap_s",
            "surface_windage_std_m_s", allow_zero=True)
        for name in ("heading_deg", "ascent_heading_change_deg", "heading_turn_rate_deg_per_h",
                     "roll_bias_deg", "ttw_heading_offset_deg", "adcp_heading_offset_deg",
                     "surface_current_east_m_s", "surface_current_north_m_s",
                     "deep_current_east_m_s", "deep_current_north_m_s", "structure_phase_deg",
                     "surface_windage_east_m_s", "surface_windage_north_m_s",
                     "oscillation_phase_deg", "oscillation_axis_deg",
                     "oscillation_ellipticity", "mission_heading_change_deg"):
            self.check(name, _is_number(getattr(self, name)), "must be a finite number")
        self._check_physics()
        self._check_sampling()
        self._check_adcp()

    # --- grouped checks -------------------------------------------------------------------
    def _check_physics(self):
        self.check("max_depth_m", 10.0 <= self.max_depth_m <= 6000.0,
                   "must be in [10, 6000] m (a glider dive)")
        for name in ("descent_speed_m_s", "ascent_speed_m_s"):
            self.check(name, getattr(self, name) <= 0.5, "must be <= 0.5 m/s")
        self.check("horizontal_ttw_speed_m_s", self.horizontal_ttw_speed_m_s <= 1.0,
                   "must be <= 1 m/s")
        self.check("pitch_deg", 5.0 <= self.pitch_deg <= 60.0, "must be in [5, 60] deg")
        self.check("roll_bias_deg", abs(self.roll_bias_deg) <= 30.0,
                   "must be within +-30 deg")
        for name in ("pitch_noise_deg", "roll_noise_deg", "heading_wobble_deg",
                     "ttw_heading_noise_deg"):
            self.check(name, getattr(self, name) <= 15.0, "must be <= 15 deg")
        for name in ("flight_speed_noise_fraction", "ttw_speed_noise_fraction",
                     "ttw_drift_fraction"):
            self.check(name, getattr(self, name) <= 0.3, "must be <= 0.3")
        self.check("surface_depth_m", self.surface_depth_m < 2.0,
                   "must be shallower than 2 m (the submerged threshold)")
        self.check("ttw_scale", 0.3 <= self.ttw_scale <= 3.0, "must be in [0.3, 3]")
        self.check("ascent_ttw_scale", self.ascent_ttw_scale == 0.0
                   or 0.3 <= self.ascent_ttw_scale <= 3.0, "must be 0 or in [0.3, 3]")
        for name in ("surface_current_east_m_s", "surface_current_north_m_s",
                     "deep_current_east_m_s", "deep_current_north_m_s",
                     "structure_amplitude_m_s", "finestructure_amplitude_m_s",
                     "oscillation_amplitude_m_s", "slow_variation_amplitude_m_s",
                     "surface_windage_east_m_s", "surface_windage_north_m_s",
                     "surface_windage_std_m_s"):
            self.check(name, abs(getattr(self, name)) <= 1.5, "must be within +-1.5 m/s")
        self.check("oscillation_ellipticity", abs(self.oscillation_ellipticity) <= 1.0,
                   "must be in [-1, 1]")
        self.check("oscillation_mode", self.oscillation_mode in _OSCILLATION_MODES,
                   f"must be one of {_OSCILLATION_MODES}")
        self.check("finestructure_components", _is_int(self.finestructure_components)
                   and 0 <= self.finestructure_components <= 200, "must be an integer in "
                   "[0, 200]")
        self.check("finestructure_max_wavelength_m", self.finestructure_max_wavelength_m
                   >= self.finestructure_min_wavelength_m,
                   "must be >= finestructure_min_wavelength_m")

    def _check_sampling(self):
        self.check("truth_interval_s", self.truth_interval_s <= 5.0, "must be <= 5 s")
        for name, interval in (("ttw_offset_s", "ttw_interval_s"),
                               ("ensemble_offset_s", "ensemble_interval_s")):
            ratio = getattr(self, name) / self.truth_interval_s
            self.check(name, abs(ratio - round(ratio)) < 1e-9
                       and getattr(self, name) < getattr(self, interval),
                       f"must be a multiple of truth_interval_s below {interval}")
        for name in ("depth_interval_s", "attitude_interval_s", "ttw_interval_s",
                     "ensemble_interval_s", "gps_fix_interval_s", "gps_last_fix_lead_s",
                     "gps_first_fix_delay_s", "surface_before_s", "surface_after_s"):
            ratio = getattr(self, name) / self.truth_interval_s
            self.check(name, abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1,
                       f"must be a positive multiple of truth_interval_s "
                       f"({self.truth_interval_s} s)")
        for name in ("gps_fixes_before", "gps_fixes_after"):
            self.check(name, _is_int(getattr(self, name)) and 0 <= getattr(self, name) <= 20,
                       "must be an integer in [0, 20]")
        self.check("surface_before_s", (self.gps_fixes_before - 1) * self.gps_fix_interval_s
                   + self.gps_last_fix_lead_s < self.surface_before_s,
                   "must hold the pre-dive fixes: (gps_fixes_before - 1) * "
                   "gps_fix_interval_s + gps_last_fix_lead_s < surface_before_s")
        self.check("surface_after_s", self.gps_first_fix_delay_s + (self.gps_fixes_after - 1)
                   * self.gps_fix_interval_s < self.surface_after_s,
                   "must hold the post-dive fixes: gps_first_fix_delay_s + "
                   "(gps_fixes_after - 1) * gps_fix_interval_s < surface_after_s")

    def _check_adcp(self):
        self.check("adcp_orientation", self.adcp_orientation in _ORIENTATIONS,
                   f"must be one of {_ORIENTATIONS}")
        self.check("n_cells", _is_int(self.n_cells) and 1 <= self.n_cells <= 100,
                   "must be an integer in [1, 100]")
        self.check("cell_size_m", self.cell_size_m <= 20.0, "must be <= 20 m")
        self.check("n_cells", self.n_cells * self.cell_size_m + self.blanking_m <= 200.0,
                   "n_cells * cell_size_m + blanking_m (the farthest cell) must be <= 200 m")
        for name in ("outlier_probability", "cell_dropout_probability",
                     "ensemble_dropout_probability"):
            self.check(name, _is_number(getattr(self, name)) and 0.0 <= getattr(self, name)
                       < 1.0, "must be a probability in [0, 1)")
        for name in ("cell_noise_m_s", "ensemble_noise_m_s"):
            self.check(name, getattr(self, name) <= 0.5, "must be <= 0.5 m/s")
        self.check("usable_range_loss_m_per_km", self.usable_range_loss_m_per_km <= 10.0,
                   "must be <= 10 m/km")
        for name in ("outlier_std_m_s", "beyond_range_noise_m_s"):
            self.check(name, getattr(self, name) <= 1.0, "must be <= 1 m/s")
        self.check("sidelobe_fraction", self.sidelobe_fraction < 1.0, "must be < 1")
        self.check("descent_gap_depth_m", self.descent_gap_depth_m < self.max_depth_m,
                   "must be shallower than max_depth_m")
        self.check("ascent_gap_depth_m", self.ascent_gap_depth_m < self.max_depth_m,
                   "must be shallower than max_depth_m")
        self.check("seafloor_depth_m", self.seafloor_depth_m == 0.0
                   or self.seafloor_depth_m > self.max_depth_m + 1.0,
                   "must be 0 (none) or deeper than max_depth_m + 1 m")

    # --- derived geometry --------------------------------------------------------------------
    @property
    def cell_range_m(self):
        """(n_cells,) range of each cell centre along the instrument axis, m."""
        import numpy as np

        return np.arange(1, self.n_cells + 1) * self.cell_size_m + self.blanking_m

    @property
    def looking_sign(self) -> float:
        """-1 for an up-looking ADCP (cells shallower than the glider), +1 down-looking."""
        return -1.0 if self.adcp_orientation == "up" else 1.0


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def load_scenario(name_or_path) -> DiveScenario:
    """A named scenario (one of `SCENARIO_NAMES`) or a YAML file of `DiveScenario` fields.

    A YAML file may name a base scenario with the key ``base`` (a name from
    `SCENARIO_NAMES`); its other keys override that base. Unknown names raise ConfigError,
    unreadable files DataFileError.
    """
    text = str(name_or_path)
    if text in SCENARIO_NAMES:
        return _load_file(SCENARIO_DIR / f"{text}.yaml", default_name=text)
    path = Path(text)
    if path.suffix.lower() not in (".yaml", ".yml"):
        raise ConfigError("DiveScenario.name",
                          f"{text!r} is neither a scenario name ({', '.join(SCENARIO_NAMES)}) "
                          "nor a .yaml file")
    return _load_file(path, default_name=path.stem)


def _load_file(path: Path, *, default_name: str) -> DiveScenario:
    data = read_yaml_mapping(path, "scenario")
    base = data.pop("base", None)
    values = {}
    if base is not None:
        if base not in SCENARIO_NAMES:
            raise ConfigError("DiveScenario.base", f"{base!r} is not one of {SCENARIO_NAMES}")
        values = load_scenario(base).to_dict()
    values.setdefault("name", default_name)
    values.update(data)
    if base is not None and "name" not in data:
        values["name"] = default_name
    return DiveScenario.from_mapping(values)
