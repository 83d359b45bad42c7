"""Mission logic without ROS: consecutive dives, where each ends, how each is judged.

Shared by the offline `navigate` command, the nodes and the demo: `DiveEndDetector` is
the one end-of-dive rule (postdive_node solves a dive when it fires; `navigate_records`
takes its surfacing estimate there); `solve_post_dive` is the post-dive solve and
hand-over both run; `baseline_errors` runs every baseline of `baselines` on a dive;
`navigate_records` runs the sliding window over consecutive dives with the hand-over
between them, re-anchoring the map datum at each post-dive fix. Surfacing errors and
baselines: docs/method.md §9; hand-over: §6.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from ..dive import PER_DIVE_METADATA, STREAMS, DiveRecord
from ..errors import GliderAdcpNavError
from ..geodesy import LocalTangentPlane
from ..types import iso_utc
from . import baselines, forecast
from .prior import Handover, handover_from_solutions

#: A dive ends at the first GPS fix after the glider was deeper than this (m): the
#: default of postdive_node's end_of_dive_depth_m.
END_OF_DIVE_DEPTH_M = 10.0

#: The methods of a navigate summary and the key of each one's surfacing error (m).
ERROR_KEYS = {"window": "surfacing_error_m", "model_only": "dr_model_only_error_m",
              "previous_dac": "dr_previous_dac_error_m",
              "scaled_persistence": "dr_scaled_persistence_error_m",
              "surface_aware": "dr_surface_aware_error_m"}
METHODS = tuple(ERROR_KEYS)


class DiveEndDetector:
    """The end-of-dive rule: `observe` returns True for the GPS fix that ends a dive
    (the first fix after a depth sample deeper than `end_of_dive_depth_m`)."""

    def __init__(self, end_of_dive_depth_m: float = END_OF_DIVE_DEPTH_M):
        self.end_of_dive_depth_m = float(end_of_dive_depth_m)
        self.max_depth_m = -math.inf

    def observe(self, stream: str, sample) -> bool:
        if stream == "depths":
            self.max_depth_m = max(self.max_depth_m, sample.depth_m)
        elif self.ends_dive(stream, sample):
            self.max_depth_m = -math.inf
            return True
        return False

    def ends_dive(self, stream: str, sample) -> bool:
        """Whether `sample` would end the dive (`observe` without the state change: for
        a fix the estimator may still reject, e.g. as far from the predicted surfacing)."""
        return stream == "gps_fixes" and self.max_depth_m > self.end_of_dive_depth_m

    def end_times(self, record: DiveRecord) -> list[float]:
        """Times of the fixes of `record` that end a dive: `observe` over its samples in
        `iter_samples` order (a fix before a depth sample of the same time), fix by fix,
        skipping fixes from under water (`state_space_model.gps_usable`: the input gate
        refuses those, so the nodes and navigate end no dive there)."""
        from .state_space_model import gps_usable

        depth_t, depth = record.depth_time_s, record.depth_m
        ends, since = [], 0  # since: the first depth sample of the dive under way
        for fix in record.gps_fixes:
            before = int(np.searchsorted(depth_t, fix.time_s, side="left"))
            if before == 0 or not gps_usable(depth[before - 1],
                                             fix.time_s - depth_t[before - 1]):
                continue
            if before > since and depth[since:before].max() > self.end_of_dive_depth_m:
                ends.append(fix.time_s)
                since = before
        return ends


def split_dives(record: DiveRecord, end_of_dive_depth_m: float = END_OF_DIVE_DEPTH_M
                ) -> list[DiveRecord]:
    """The dives of a record holding several (a recording or a combined bag).

    A dive ends at the fix `DiveEndDetector.end_times` names (the rule postdive_node and
    navigate cut their input by; a fix from under water ends nothing, so two dives with
    no usable fix between them stay one part). The surface interval that follows
    belongs to both dives it separates, as a dive's own file holds it: to the dive before
    as its surface drift after surfacing (up to and including the next dive's pre-dive
    fix, the last fix before the glider is deeper than `dive.SUBMERGED_DEPTH_M` again),
    and to the dive after as its pre-dive drift (from the end fix on). Samples after the
    last end fix belong to the last dive, unless the glider went deeper than
    `end_of_dive_depth_m` again: a dive still under way at the end, kept as one more (it
    has no post-dive fix). A record of one dive comes back as it is. Each part keeps the
    metadata, with ``dive_in_input`` ("k/n"), and the `dive.PER_DIVE_METADATA` taken from
    a comma-separated list of n (`convert --combine` writes those; a list of another
    length is left out)."""
    from ..dive import SUBMERGED_DEPTH_M

    ends = DiveEndDetector(end_of_dive_depth_m).end_times(record)
    depth_t, depth = record.depth_time_s, record.depth_m
    if ends and not (depth[depth_t > ends[-1]] > end_of_dive_depth_m).any():
        ends.pop()  # the last dive's own end: what follows is its surface wait
    if not ends:
        return [record]
    fix_t = np.array([f.time_s for f in record.gps_fixes])
    bounds = []  # (first, last) time of each part, inclusive
    for k, end in enumerate(ends):
        deep = depth_t[(depth_t > end) & (depth > SUBMERGED_DEPTH_M)]
        submerge = deep[0] if deep.size else math.inf
        before = fix_t[(fix_t >= end) & (fix_t <= submerge)]
        bounds.append((ends[k - 1] if k else -math.inf, before[-1]))
    bounds.append((ends[-1], math.inf))
    n = len(bounds)
    out = []
    for k, (first, last) in enumerate(bounds):
        metadata = dict(record.metadata, dive_in_input=f"{k + 1}/{n}")
        for key in PER_DIVE_METADATA:
            if key not in record.metadata:
                continue
            values = str(record.metadata[key]).split(",")
            if len(values) == n:
                metadata[key] = values[k]
            elif len(values) > 1:  # a list for other dives than these: no one's value
                del metadata[key]
        out.append(DiveRecord(metadata=metadata, **{
            name: tuple(x for x in getattr(record, name) if first <= x.time_s <= last)
            for name in STREAMS}))
    return out


def consecutive_problem(records, names) -> str | None:
    """Why `records` (named `names`, e.g. their files) are not one glider's consecutive
    dives in time order, or None: a dive that submerges before the one given before it
    has surfaced, or two glider ids among the records' metadata."""
    gliders = sorted({str(r.metadata["glider"]) for r in records if r.metadata.get("glider")})
    if len(gliders) > 1:
        return (f"the dives are from gliders {', '.join(gliders)}: navigate runs one "
                "glider's consecutive dives")
    for k in range(1, len(records)):
        try:
            _, end = records[k - 1].submerged_interval_s
            start, _ = records[k].submerged_interval_s
        except GliderAdcpNavError:
            continue  # a dive that never submerged: the window skips it and says so
        if start <= end:
            return (f"{names[k]} submerges at {iso_utc(start)}, before {names[k - 1]} (given "
                    f"before it) surfaced at {iso_utc(end)}: give the dives in time order")
    return None


def fix_distance_m(latitude_deg, longitude_deg, fix) -> float:
    """Horizontal distance (m) between a point and a GPS fix (local plane at the fix)."""
    east, north = LocalTangentPlane(fix.latitude_deg, fix.longitude_deg).to_enu(
        latitude_deg, longitude_deg)
    return float(math.hypot(east, north))


def surfacing_interval(estimate, fix) -> tuple[list[float], list[float]] | None:
    """([east, north] z-scores, [east, north] stds in m) of an estimate's error at `fix`:
    the state carried to the fix time (position + velocity dt, covariance propagated the
    same way) minus the fix, over the std of both (the state's and the fix's own). None
    without an anchored estimate. Within 1.96: inside the 95 % interval."""
    if estimate is None or not estimate.state.position_anchored:
        return None
    state = estimate.state
    dt = fix.time_s - state.time_s
    plane = LocalTangentPlane(state.datum_latitude_deg, state.datum_longitude_deg)
    fix_en = plane.to_enu(fix.latitude_deg, fix.longitude_deg)
    pos = (state.east_m, state.north_m)
    vel = (state.velocity_east_m_s, state.velocity_north_m_s)
    c = state.covariance  # [east, north, v_east, v_north]
    std = [math.sqrt(c[i, i] + 2 * dt * c[i, i + 2] + dt * dt * c[i + 2, i + 2]
                     + fix.horizontal_std_m ** 2) for i in (0, 1)]
    return [float((pos[i] + vel[i] * dt - fix_en[i]) / std[i]) for i in (0, 1)], std


def track_error_at_fix_m(record: DiveRecord, track) -> float:
    """Distance between a dead-reckoned track at the post-dive fix time and that fix."""
    pre, post = record.pre_dive_fix, record.post_dive_fix
    east, north = LocalTangentPlane(pre.latitude_deg, pre.longitude_deg).to_enu(
        post.latitude_deg, post.longitude_deg)
    e = np.interp(post.time_s, track.time_s, track.east_m)
    n = np.interp(post.time_s, track.time_s, track.north_m)
    return float(math.hypot(e - east, n - north))


def baseline_errors(record: DiveRecord, previous: DiveRecord | None) -> dict:
    """{ERROR_KEYS[method]: error or None} of every baseline on `record` (the ones that
    need a previous dive are None without one, or when it has no usable fixes)."""
    key = ERROR_KEYS
    out = {key[m]: None for m in METHODS[1:]}
    if record.pre_dive_fix is None or record.post_dive_fix is None:
        return out
    out[key["model_only"]] = track_error_at_fix_m(
        record, baselines.dead_reckon_model_only(record))
    if previous is None:
        return out
    try:
        dac = baselines.dive_averaged_current(previous)
        out[key["previous_dac"]] = track_error_at_fix_m(
            record, baselines.dead_reckon_with_dac(record, *dac))
        out[key["scaled_persistence"]] = track_error_at_fix_m(
            record, baselines.dead_reckon_scaled_persistence(record, previous))
        out[key["surface_aware"]] = track_error_at_fix_m(
            record, baselines.dead_reckon_surface_aware(record, previous))
    except GliderAdcpNavError:
        pass
    return out


@dataclass(frozen=True, eq=False)
class PostDiveResult:
    """The post-dive solutions of one dive and the hand-over made from them."""

    inverse: object
    statespace: object
    handover: Handover


def solve_post_dive(record: DiveRecord, end_fix, inverse_config=None, statespace_config=None,
                    previous: Handover | None = None, prior_method: str = "statespace",
                    with_inverse: bool = True) -> PostDiveResult:
    """The post-dive solutions of a dive (the record up to and including `end_fix`) and
    the next dive's hand-over; the previous dive's prior profile enters the smoother.
    `with_inverse` False skips the two-profile inverse when nothing needs it (the
    "statespace" hand-over). Raises GliderAdcpNavError when a solver fails."""
    from .inverse import solve_two_profile_inverse
    from .statespace import solve_state_space, truncate_record

    record = truncate_record(record, end_fix.time_s)
    inverse = solve_two_profile_inverse(record, inverse_config) \
        if with_inverse or prior_method == "inverse2" else None
    statespace = solve_state_space(record, statespace_config,
                                   prior=None if previous is None else previous.profile)
    handover = handover_from_solutions(inverse, statespace, prior_method,
                                       time_s=end_fix.time_s, max_depth_m=record.max_depth_m)
    return PostDiveResult(inverse, statespace, handover)


def _merged_samples(records):
    """(time_s, stream, sample, dive index) of all records in time order (node order)."""
    rank = {s: r for r, s in enumerate(STREAMS)}

    def keyed(k, record):  # a function, so that each generator keeps its own k
        return ((t, rank[s], k, i, s, x) for i, (t, s, x) in enumerate(record.iter_samples()))

    for t, _rank, k, _i, s, x in heapq.merge(*(keyed(k, r) for k, r in enumerate(records))):
        yield t, s, x, k


def _feeders(estimator):
    return {"ensembles": estimator.add_ensemble, "attitudes": estimator.add_attitude,
            "depths": estimator.add_depth, "ttw": estimator.add_ttw,
            "gps_fixes": estimator.add_gps_fix}


def _estimate_or_none(estimator, time_s: float | None = None):
    """The window's estimate (carried to `time_s` by its own model: `predict`), or None."""
    try:
        return estimator.estimate() if time_s is None else estimator.predict(time_s)
    except GliderAdcpNavError:
        return None


def _count(summary, key):
    summary["rejected"][key] = summary["rejected"].get(key, 0) + 1


def navigate_records(records, window_config=None, prior_method: str = "statespace",
                     on_surfacing=None, statespace_config=None,
                     end_of_dive_depth_m: float = END_OF_DIVE_DEPTH_M,
                     datum: tuple[float, float] | None = None):
    """Run the sliding window over consecutive dive records; one summary dict per dive.

    Each sample is fed in time order (the node's order); at the fix that ends a dive
    (`DiveEndDetector`) the window's estimate from the data before it, carried to the
    fix by its own model (`SlidingWindowEstimator.predict`: drifting at the surface),
    gives the surfacing error (`surfacing_gap_s`: fix time minus the newest data node;
    `hours_into_mission`: the fix's time after the first sample of the first record;
    `level_walk_m_s_per_sqrt_h`: the level walk its covariance carried,
    `forecast.walk_rate_in_effect`);
    then the post-dive solutions hand the next dive its prior
    (`prior_method` "statespace" / "inverse2", "none" = no hand-over) and the window
    re-anchors its datum there (and at the first fix). `statespace_config`: the post-dive
    smoother's settings
    (default: the window's model with the batch's own priors). `on_surfacing(dive_index,
    estimate)`: called with that WindowEstimate (at the fix time) at each end-of-dive fix.
    `datum`: (latitude_deg, longitude_deg) of a fixed map origin (the node's datum_*_deg:
    fixes too far from it are rejected), instead of one that follows the glider.
    """
    from .sliding_window import SlidingWindowConfig, SlidingWindowEstimator

    window_config = window_config or SlidingWindowConfig()
    if statespace_config is None:
        statespace_config = window_config.post_dive_config()
    estimator = SlidingWindowEstimator(window_config)
    if datum is not None:
        estimator.set_datum(*datum)
    feed = _feeders(estimator)
    detector = DiveEndDetector(end_of_dive_depth_m)
    summaries = [{"dive": k, "source": r.metadata.get("source_file")
                  or r.metadata.get("source", ""), "surfacing_error_m": None,
                  "surfacing_gap_s": None, "rejected": {}} for k, r in enumerate(records)]
    handover = None
    last_time = {}
    start_s = min((getattr(r, s)[0].time_s for r in records for s in STREAMS
                   if getattr(r, s)), default=math.nan)
    for time_s, stream, sample, k in _merged_samples(records):
        summary = summaries[k]
        if time_s <= last_time.get(stream, -math.inf):
            # The same sample in two consecutive records (a shared surfacing fix).
            _count(summary, "duplicate_" + stream)
            continue
        last_time[stream] = time_s
        is_end = detector.ends_dive(stream, sample)
        if stream == "depths":
            detector.observe(stream, sample)
        if is_end:
            newest = estimator.newest_time_s
            estimate = _estimate_or_none(estimator, time_s)
            if on_surfacing is not None:
                on_surfacing(k, estimate)
            if estimate is not None:
                lat, lon = estimate.state.position_at(time_s)
                summary["surfacing_error_m"] = (fix_distance_m(lat, lon, sample)
                                             if math.isfinite(lat) else None)
                summary["surfacing_gap_s"] = time_s - newest
                summary["hours_into_mission"] = (time_s - start_s) / 3600.0
                summary["ttw_scale_at_surfacing"] = float(estimate.ttw_scale)
                # one sigma per axis (east, north: the mean of their variances); the
                # 95 % circle of a circular error is 2.45 of it
                summary["window_std_m"] = float(math.sqrt(0.5 * np.trace(
                    estimate.state.covariance[:2, :2])))
                summary["level_walk_m_s_per_sqrt_h"] = math.sqrt(forecast.walk_rate_in_effect(
                    estimator.levels, estimator.last_forecast, estimator.config))
                interval = surfacing_interval(estimate, sample)
                summary["surfacing_z"], summary["surfacing_std_m"] = \
                    (None, None) if interval is None else interval
        if stream == "gps_fixes" and datum is None and not estimator.position_anchored:
            # The datum follows the glider: the first fix, then each surfacing fix
            # (a given datum stays, as the node's datum_*_deg parameters do).
            estimator.move_datum(sample.latitude_deg, sample.longitude_deg)
        outcome = feed[stream](sample)
        if not outcome.accepted:
            _count(summary, f"{stream}:{outcome.reason.value}")
            if is_end:  # the dive ends at the next accepted fix
                summary.update(surfacing_error_m=None, surfacing_gap_s=None,
                               window_std_m=None, surfacing_z=None, surfacing_std_m=None)
            continue
        if is_end:
            detector.observe(stream, sample)
            estimate = _estimate_or_none(estimator)
            summary["ttw_scale"] = float(estimate.ttw_scale) if estimate else None
            if prior_method != "none":
                try:
                    handover = solve_post_dive(
                        records[k], sample, None, statespace_config, handover, prior_method,
                        with_inverse=False).handover
                except GliderAdcpNavError as exc:
                    summary["prior_error"] = str(exc)
                else:
                    summary["short_dive"] = handover.short_dive
                    estimator.hand_over(handover)
                    f = estimator.last_forecast
                    if f is not None:
                        summary["forecast_level_change_m_s"] = abs(f.level - f.newest_level)
                        summary["forecast_level_std_m_s"] = math.sqrt(f.variance_m2_s2)
        if is_end and datum is None:
            estimator.move_datum(sample.latitude_deg, sample.longitude_deg)
    for k, record in enumerate(records):
        summaries[k].update(baseline_errors(record, records[k - 1] if k else None))
        summaries[k]["dive_duration_s"] = float(np.subtract(*record.submerged_interval_s[::-1]))
    return summaries


def mission_summary(summaries, later_only: bool = True) -> dict:
    """Median and mean error per method over the dives where every method has a
    figure (`later_only`: the dives with a previous dive), and the ratio of the
    window's median to each baseline's."""
    rows = [s for s in summaries if (not later_only or s["dive"] > 0)
            and all(s.get(ERROR_KEYS[m]) is not None for m in METHODS)]
    out = {"n_dives": len(rows)}
    for m in METHODS:
        values = np.array([s[ERROR_KEYS[m]] for s in rows], float)
        out[m] = {"median_m": float(np.median(values)) if rows else None,
                  "mean_m": float(np.mean(values)) if rows else None}
    z = np.array([x for s in rows for x in s.get("surfacing_z") or ()])
    out["window_interval"] = {"components": int(z.size),
                              "within_95": int(np.sum(np.abs(z) <= 1.96))}
    window = out["window"]["median_m"]
    out["window_median_ratio"] = {
        m: (window / out[m]["median_m"] if rows and out[m]["median_m"] else None)
        for m in METHODS[1:]}
    return out
