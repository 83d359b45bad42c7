"""Quality control of ADCP ensembles: which cells to keep, and why the others went.

Inputs are stacked arrays of one dive, ``m`` ensembles by ``c`` cells, already in earth
axes (water velocity relative to the glider, m/s, NaN = missing). Every test has a
threshold in `AdcpQcConfig`; every rejected cell is counted under exactly one reason,
the first that applies in the order of `CELL_REJECTION_REASONS`, so the counts add up
to the number of rejected cells. Ensembles left without a single kept cell are counted
again, once each, under ``"empty_ensemble"`` (the caller drops them).

Tests (cell level unless stated):

- ``missing``: a velocity component is NaN in the input.
- ``tilt`` (ensemble): the instrument axis is more than `max_tilt_deg` from vertical,
  ``acos(|cos(pitch) cos(roll)|)``. Beams then slant far and cell depths smear.
- ``range``: the cell centre is nearer than `min_range_m` or farther than `max_range_m`
  from the transducer.
- ``surface_blanking``: the cell centre is shallower than `surface_blanking_m`.
- ``surface_sidelobe`` (up-looking only): the cell lies within the surface side-lobe
  zone: for a beam at `beam_angle_deg` from the instrument axis the surface echo
  reaches the side lobes at vertical distance ``glider_depth * cos(beam_angle)``, so
  cells farther than that (measured vertically) are contaminated. 0 disables it.
- ``vertical_mismatch``: the ADCP vertical velocity differs from minus the glider's
  vertical velocity by more than `max_vertical_mismatch_m_s` (ocean vertical velocity
  is small; a large mismatch means a bad cell or a bad ensemble).
- ``speed``: the horizontal relative speed exceeds `max_relative_speed_m_s`.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from .config import ConfigBase, setting

#: Cell rejection reasons in the order they are tested (the first applying one counts).
CELL_REJECTION_REASONS = ("missing", "tilt", "range", "surface_blanking",
                          "surface_sidelobe", "vertical_mismatch", "speed")

VERTICAL_REFERENCES = ("depth_rate", "flight_model")


@dataclass(frozen=True)
class AdcpQcConfig(ConfigBase):
    """Thresholds of the ADCP quality control (defaults are the package's choice;
    `apl_uw_qc_config` returns the settings of the APL-UW real-time processing)."""

    max_tilt_deg: float = setting(
        45.0, "reject ensembles whose instrument axis is tilted more than this from "
               "vertical (tilt factor cos(pitch)cos(roll) 0.71)", "deg")
    max_vertical_mismatch_m_s: float = setting(
        0.10, "reject cells whose vertical velocity differs from minus the glider's "
              "vertical velocity by more than this", "m/s")
    vertical_reference: str = setting(
        "depth_rate", "glider vertical velocity for the mismatch test: 'depth_rate' "
                      "(time derivative of the measured depth) or 'flight_model'", "")
    max_relative_speed_m_s: float = setting(
        0.5, "reject cells whose horizontal speed relative to the glider exceeds this",
        "m/s")
    surface_blanking_m: float = setting(
        3.0, "reject cells shallower than this depth", "m")
    beam_angle_deg: float = setting(
        25.0, "beam angle from the instrument axis for the surface side-lobe test of "
              "up-looking instruments (Signature 1000: 25 deg); 0 disables the test", "deg")
    min_range_m: float = setting(0.0, "reject cells nearer than this to the transducer", "m")
    max_range_m: float = setting(40.0, "reject cells farther than this from the transducer",
                                 "m")

    def __post_init__(self):
        self.check_positive("max_vertical_mismatch_m_s", "max_relative_speed_m_s",
                            "max_range_m")
        self.check_positive("surface_blanking_m", "beam_angle_deg", "min_range_m",
                            allow_zero=True)
        self.check("max_tilt_deg", isinstance(self.max_tilt_deg, (int, float))
                   and 0.0 < self.max_tilt_deg <= 90.0, "must be in (0, 90]")
        self.check("beam_angle_deg", self.beam_angle_deg < 90.0, "must be below 90")
        self.check("max_range_m", self.max_range_m > self.min_range_m,
                   "must exceed min_range_m")
        self.check("vertical_reference", self.vertical_reference in VERTICAL_REFERENCES,
                   f"must be one of {VERTICAL_REFERENCES}")


def apl_uw_qc_config() -> AdcpQcConfig:
    """The thresholds of the APL-UW real-time ADCP processing (its `CleanADCP` and
    `Params`): tilt factor cos(pitch)cos(roll) >= 0.7 (`MAX_TILT`; the reference profiles
    in the shared files have descent data at tilts the older 0.8 would reject),
    |W + W_model| < 0.05 m/s against the flight model's vertical speed, relative speed
    < 0.5 m/s, no data above 3 m, all 15 cells, no side-lobe test."""
    return AdcpQcConfig(max_tilt_deg=math.degrees(math.acos(0.7)),
                        max_vertical_mismatch_m_s=0.05, vertical_reference="flight_model",
                        max_relative_speed_m_s=0.5, surface_blanking_m=3.0,
                        beam_angle_deg=0.0, min_range_m=0.0, max_range_m=1000.0)


def tilt_rad(pitch_rad, roll_rad) -> np.ndarray:
    """Angle between the instrument axis and the vertical, rad, from pitch and roll."""
    c = np.abs(np.cos(pitch_rad) * np.cos(roll_rad))
    return np.arccos(np.clip(c, 0.0, 1.0))


def qc_cells(config: AdcpQcConfig, *, cell_depth_m, cell_range_m, velocity_east_m_s,
             velocity_north_m_s, velocity_up_m_s, pitch_rad, roll_rad, glider_depth_m,
             glider_up_velocity_m_s, up_looking: bool) -> tuple[np.ndarray, Counter]:
    """Cells to keep, and a Counter of rejected cells by reason.

    Args (m ensembles, c cells):
        cell_depth_m: (m, c) cell-centre depth, m positive down.
        cell_range_m: (c,) or (m, c) distance from the transducer along its axis, m.
        velocity_east_m_s, velocity_north_m_s, velocity_up_m_s: (m, c) water velocity
            relative to the glider in earth axes, m/s; NaN = missing.
        pitch_rad, roll_rad: (m,) instrument attitude, rad.
        glider_depth_m: (m,) glider depth at the ensemble, m.
        glider_up_velocity_m_s: (m,) glider vertical velocity, up positive, m/s (NaN
            disables the mismatch test for that ensemble).
        up_looking: the instrument looks up (enables the side-lobe test).

    Returns:
        keep: (m, c) bool.
        rejected: Counter of cells by reason (CELL_REJECTION_REASONS), plus
        ``"empty_ensemble"`` for ensembles without a kept cell.
    """
    ue = np.asarray(velocity_east_m_s, dtype=float)
    un = np.asarray(velocity_north_m_s, dtype=float)
    uw = np.asarray(velocity_up_m_s, dtype=float)
    depth = np.asarray(cell_depth_m, dtype=float)
    shape = ue.shape
    if ue.ndim != 2 or un.shape != shape or uw.shape != shape or depth.shape != shape:
        raise ValueError(f"qc_cells: velocity and depth arrays must share one 2-D shape, "
                         f"got {ue.shape}, {un.shape}, {uw.shape}, {depth.shape}")
    rng = np.broadcast_to(np.asarray(cell_range_m, dtype=float), shape)
    col = lambda a: np.asarray(a, dtype=float).reshape(-1, 1)  # noqa: E731
    zg = col(glider_depth_m)
    wg = col(glider_up_velocity_m_s)
    tilt = col(tilt_rad(np.asarray(pitch_rad, float), np.asarray(roll_rad, float)))

    tests = {
        "missing": ~(np.isfinite(ue) & np.isfinite(un) & np.isfinite(uw)),
        "tilt": np.broadcast_to(tilt > math.radians(config.max_tilt_deg), shape),
        "range": (rng < config.min_range_m) | (rng > config.max_range_m),
        "surface_blanking": depth < config.surface_blanking_m,
        "surface_sidelobe": np.zeros(shape, bool),
        "vertical_mismatch": np.abs(uw + wg) > config.max_vertical_mismatch_m_s,
        "speed": np.hypot(ue, un) > config.max_relative_speed_m_s,
    }
    if up_looking and config.beam_angle_deg > 0:
        # vertical distance from the transducer to the cell vs. the clean fraction of
        # the distance to the surface
        clean = zg * math.cos(math.radians(config.beam_angle_deg))
        tests["surface_sidelobe"] = (zg - depth) > clean
    rejected: Counter = Counter()
    keep = np.ones(shape, bool)
    for reason in CELL_REJECTION_REASONS:
        hit = keep & tests[reason]  # NaN comparisons are False: only 'missing' catches NaN
        n = int(hit.sum())
        if n:
            rejected[reason] += n
        keep &= ~hit
    empty = int((~keep.any(axis=1)).sum())
    if empty:
        rejected["empty_ensemble"] += empty
    return keep, rejected
