"""What the post-dive estimators take from a `DiveRecord`, prepared once.

- The estimation span: from the pre-dive GPS fix to the post-dive fix (the interval the
  GPS displacement covers), or the submerged interval where a fix is missing; widened
  to the earlier/later surface fixes when `surface_fix_window_s` > 0 (the fixes taken
  within that time before submerging / after surfacing measure the surface drift).
- The anchor (datum): the pre-dive fix, else the post-dive fix, else none. Positions are
  metres east/north of the anchor fix's reported position in its local tangent plane.
- Fix positions in that plane and their one-sigma errors.
- The flight model's TTW velocity at any time, as a complex number east + i north, with
  a mask of the times it does not cover: outside the submerged interval (the glider drifts
  at the surface; the model velocity is taken as 0) or outside the span of TTW samples.
- The valid ADCP cells flattened: ensemble index, time (of its time node: close stamps
  merged, `grids.merge_close_times`), depth and the relative water velocity as complex
  numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..dive import DiveRecord
from ..geodesy import LocalTangentPlane
from ..types import GpsFix
from . import grids


@dataclass(frozen=True, eq=False)
class DiveInputs:
    """The arrays an estimator needs (see the module docstring).

    Attributes:
        record: the source record.
        start_s, end_s: estimation span, s.
        anchor: "pre", "post" or None (no GPS fix at all).
        anchor_fix, other_fix: the datum fix and the fix at the other end (or None).
        plane: local tangent plane at the anchor fix (None without GPS).
        other_fix_position: complex ENU position of `other_fix` in `plane`, m.
        extra_fixes: further surface fixes within the window (not anchor/other fix).
        extra_fix_positions: (n,) their complex ENU positions in `plane`, m.
        cell_ensemble, cell_time_s, cell_depth_m, cell_velocity: valid cells, the last
            complex (east + i north, water relative to the glider, m/s).
    """

    record: DiveRecord
    start_s: float
    end_s: float
    anchor: str | None
    anchor_fix: GpsFix | None
    other_fix: GpsFix | None
    plane: LocalTangentPlane | None
    other_fix_position: complex
    cell_ensemble: np.ndarray
    cell_time_s: np.ndarray
    cell_depth_m: np.ndarray
    cell_velocity: np.ndarray
    extra_fixes: tuple = ()
    extra_fix_positions: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))

    @property
    def n_ensembles_with_data(self) -> int:
        return int(np.unique(self.cell_ensemble).size)

    def fix_std_m(self, fix: GpsFix, override_m: float) -> float:
        """One-sigma error of each horizontal component of a fix, m: the configured value
        when > 0, else the fix's own `horizontal_std_m`."""
        return override_m if override_m > 0 else fix.horizontal_std_m

    def model_ttw(self, time_s) -> tuple[np.ndarray, np.ndarray]:
        """(complex model TTW velocity m/s, bool "not covered by the model") at `time_s`."""
        t = np.asarray(time_s, dtype=float)
        rec = self.record
        sub0, sub1 = rec.submerged_interval_s
        uncovered = (t < sub0) | (t > sub1)
        if len(rec.ttw) >= 2:
            tt = rec.ttw_time_s
            uncovered |= (t < tt[0]) | (t > tt[-1])
            p = (np.interp(t, tt, rec.ttw_velocity_east_m_s)
                 + 1j * np.interp(t, tt, rec.ttw_velocity_north_m_s))
        else:
            uncovered |= True
            p = np.zeros(t.shape, dtype=complex)
        p = np.where(uncovered, 0.0, p)
        return p, uncovered

    def positions_to_geodetic(self, position) -> tuple[np.ndarray, np.ndarray]:
        """(latitude_deg, longitude_deg) of complex ENU positions; NaN without a datum."""
        pos = np.asarray(position)
        if self.plane is None:
            nan = np.full(pos.shape, math.nan)
            return nan, nan.copy()
        return self.plane.to_geodetic(pos.real, pos.imag)


#: The glider's speed through the water (m/s) over an unrecorded span of a record
#: without TTW samples (`unrecorded_ttw_sigma`): a Seaglider's typical 0.2-0.3 m/s.
UNRECORDED_SPEED_M_S = 0.3


def unrecorded_span_index(record: DiveRecord, time_s) -> np.ndarray:
    """For each time, the index in `record.unrecorded_spans` of the span strictly inside
    which it lies (-1: none). Its fix (the span's surface end) is not inside."""
    t = np.asarray(time_s, dtype=float)
    out = np.full(t.shape, -1, dtype=np.int64)
    for k, span in enumerate(record.unrecorded_spans):
        out[(t > span.start_s) & (t < span.end_s)] = k
    return out


def beyond_unrecorded_fix(record: DiveRecord, time_s) -> np.ndarray:
    """Times at or beyond the fix of an unrecorded span, away from the data (before the
    pre-dive fix of an unrecorded descent, after the post-dive fix of an unrecorded
    ascent): the glider is at the surface there, whatever depth was recorded last."""
    t = np.asarray(time_s, dtype=float)
    out = np.zeros(t.shape, dtype=bool)
    for span in record.unrecorded_spans:
        out |= (t <= span.start_s) if span.leg == "descent" else (t >= span.end_s)
    return out


def glider_depth_m(record: DiveRecord, time_s) -> np.ndarray:
    """Glider depth (m) at `time_s`: the record's, interpolated, and 0 at and beyond the
    fix of an unrecorded span (`beyond_unrecorded_fix`), where the record's last (first)
    depth is still a deep one."""
    t = np.asarray(time_s, dtype=float)
    return np.where(beyond_unrecorded_fix(record, t), 0.0, record.glider_depth_at(t))


def unrecorded_ttw_sigma(record: DiveRecord, span_index: np.ndarray) -> np.ndarray:
    """Per node, the sigma (m/s) of the TTW row of a node inside an unrecorded span
    (`unrecorded_span_index` >= 0; NaN elsewhere): sqrt(n) times the glider's speed, n the
    span's nodes, so that the rows together say only that the span's mean TTW velocity
    is 0 +- that speed per component. Where the glider flew while no depth was recorded
    is unknown, and the GPS displacement across the span holds it; independent rows of
    a glider's speed each would average to a tight mean and make the level look known
    (p2650001: a std of 0.03 m/s for a level that the span's models move by 0.3). The
    speed: the median |model TTW| of the record (UNRECORDED_SPEED_M_S without TTW), a
    bound per component, as the heading over the span is not known either."""
    speed = UNRECORDED_SPEED_M_S
    if len(record.ttw):
        p = np.hypot(record.ttw_velocity_east_m_s, record.ttw_velocity_north_m_s)
        p = p[np.isfinite(p)]
        speed = float(np.median(p)) if p.size else speed
    sigma = np.full(span_index.shape, np.nan)
    for k in np.unique(span_index[span_index >= 0]):
        inside = span_index == k
        sigma[inside] = speed * np.sqrt(inside.sum())
    return sigma


def prepare(record: DiveRecord, surface_fix_window_s: float = 0.0) -> DiveInputs:
    """Extract the estimation span, anchor fix and valid ADCP cells from `record`."""
    sub0, sub1 = record.submerged_interval_s
    pre, post = record.pre_dive_fix, record.post_dive_fix
    start = pre.time_s if pre is not None else sub0
    end = post.time_s if post is not None else sub1
    extra = tuple(f for f in record.gps_fixes if f is not pre and f is not post and (
        sub0 - surface_fix_window_s <= f.time_s < sub0
        or sub1 < f.time_s <= sub1 + surface_fix_window_s)) if surface_fix_window_s > 0 else ()
    if extra:
        start = min(start, extra[0].time_s)
        end = max(end, extra[-1].time_s)
    if pre is not None:
        anchor, anchor_fix, other_fix = "pre", pre, post
    elif post is not None:
        anchor, anchor_fix, other_fix = "post", post, None
    else:
        anchor, anchor_fix, other_fix = None, None, None
    plane = None
    other_pos = complex(math.nan, math.nan)
    extra_pos = np.zeros(0, dtype=complex)
    if anchor_fix is not None:
        plane = LocalTangentPlane(anchor_fix.latitude_deg, anchor_fix.longitude_deg)
        if other_fix is not None:
            e, n = plane.to_enu(other_fix.latitude_deg, other_fix.longitude_deg)
            other_pos = complex(float(e), float(n))
        if extra:
            e, n = plane.to_enu(np.array([f.latitude_deg for f in extra]),
                                np.array([f.longitude_deg for f in extra]))
            extra_pos = np.asarray(e) + 1j * np.asarray(n)
    elif extra:
        extra = ()  # without an anchor there is no frame for them
    if record.ensembles:
        vel = record.cell_velocity_east_m_s + 1j * record.cell_velocity_north_m_s
        depth = record.cell_depth_m
        valid = np.isfinite(vel) & np.isfinite(depth)
        ens, _cell = np.nonzero(valid)
        # Ensembles stamped within grids.CLOSE_STAMP_S of the previous share its time
        # node: their cells carry that node's time (the grid holds no node between).
        cell_time = grids.merge_close_times(record.ensemble_time_s)[ens]
        cell_depth = depth[valid]
        cell_vel = vel[valid]
    else:
        ens = np.zeros(0, dtype=np.int64)
        cell_time = cell_depth = np.zeros(0)
        cell_vel = np.zeros(0, dtype=complex)
    return DiveInputs(record=record, start_s=float(start), end_s=float(end), anchor=anchor,
                      anchor_fix=anchor_fix, other_fix=other_fix, plane=plane,
                      other_fix_position=other_pos, cell_ensemble=ens,
                      cell_time_s=cell_time, cell_depth_m=cell_depth, cell_velocity=cell_vel,
                      extra_fixes=extra, extra_fix_positions=extra_pos)


def estimation_time_grid(inputs: DiveInputs, default_spacing_s: float) -> grids.TimeGrid:
    """The estimator's time nodes: the ensembles with data and the GPS fix times, plus
    gap filling over the span.

    The spacing is the mean spacing of those ensembles, or `default_spacing_s` when
    there are fewer than two.
    """
    t = np.unique(inputs.cell_time_s)
    spacing = grids.mean_ensemble_spacing(t) if t.size >= 2 else default_spacing_s
    fixes = [f.time_s for f in (inputs.anchor_fix, inputs.other_fix, *inputs.extra_fixes)
             if f is not None]
    return grids.time_grid(t, inputs.start_s, inputs.end_s, spacing_s=spacing,
                           extra_times_s=fixes)


def anchor_index(grid_time_s, inputs: DiveInputs) -> int:
    """Index of the anchor fix time in the grid (the first node without GPS)."""
    if inputs.anchor_fix is None:
        return 0
    return int(np.argmin(np.abs(np.asarray(grid_time_s) - inputs.anchor_fix.time_s)))
