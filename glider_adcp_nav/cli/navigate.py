"""`glider-adcp-nav navigate INPUT...`: the onboard sliding-window estimator, offline.

Runs the same `SlidingWindowEstimator` as estimator_node, without ROS, over one or more
consecutive dives (bags or Seaglider p*.nc files), feeding every sample in time order
exactly as the node's reorder buffer does (`DiveRecord.iter_samples` order). Each
dive's post-dive GPS fix is fed only when its time comes, so the estimate taken just
before it is made from the data before it: that estimate, carried to the fix time with
its over-ground velocity, against the fix is the *surfacing error*. After each dive the
post-dive solutions make the next dive's prior, as postdive_node does in the graph.

Summary per dive (JSON): surfacing_error_m, dr_model_only_error_m (flight-model TTW
alone), dr_previous_dac_error_m (TTW plus the previous dive's dive-averaged current;
null for the first dive), ttw_scale (the window's estimate at the end of the dive).
"""

from __future__ import annotations

import heapq
import json
import math
import sys
from pathlib import Path

import numpy as np

from ..errors import GliderAdcpNavError
from ..geodesy import LocalTangentPlane

from .reader_options import add_reader_arguments, reader_options

HELP = "run the onboard sliding-window estimator offline over consecutive dives"


def add_arguments(parser) -> None:
    parser.add_argument("inputs", nargs="+", metavar="INPUT",
                        help="dive bags (directories) or Seaglider p*.nc files, consecutive")
    parser.add_argument("--params", metavar="YAML",
                        help="node parameter file (config/estimator.yaml format); its "
                             "estimator.* keys configure the window")
    parser.add_argument("--prior", choices=("statespace", "inverse2", "none"),
                        default="statespace",
                        help="post-dive solution handed to the next dive as its prior "
                             "(default: statespace, as postdive_node)")
    parser.add_argument("--output", metavar="JSON", help="write the summaries here "
                                                         "(default: stdout)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace an existing --output file instead of refusing")
    add_reader_arguments(parser)


def fix_distance_m(latitude_deg, longitude_deg, fix) -> float:
    """Horizontal distance (m) between a point and a GPS fix (local plane at the fix)."""
    east, north = LocalTangentPlane(fix.latitude_deg, fix.longitude_deg).to_enu(
        latitude_deg, longitude_deg)
    return float(math.hypot(east, north))


def state_position_at(state, time_s: float) -> tuple[float, float]:
    """(lat, lon) of a window state carried to `time_s` with its over-ground velocity."""
    if math.isnan(state.datum_latitude_deg) or not state.position_anchored:
        return math.nan, math.nan
    dt = time_s - state.time_s
    east = state.east_m + state.velocity_east_m_s * dt
    north = state.north_m + state.velocity_north_m_s * dt
    lat, lon = LocalTangentPlane(state.datum_latitude_deg,
                                 state.datum_longitude_deg).to_geodetic(east, north)
    return float(lat), float(lon)


def track_error_at_fix_m(record, track) -> float:
    """Distance between a dead-reckoned track at the post-dive fix time and that fix."""
    pre, post = record.pre_dive_fix, record.post_dive_fix
    east, north = LocalTangentPlane(pre.latitude_deg, pre.longitude_deg).to_enu(
        post.latitude_deg, post.longitude_deg)
    e = np.interp(post.time_s, track.time_s, track.east_m)
    n = np.interp(post.time_s, track.time_s, track.north_m)
    return float(math.hypot(e - east, n - north))


def _baseline_errors(record, previous):
    from ..estimators.baselines import (dead_reckon_model_only, dead_reckon_with_dac,
                                        dive_averaged_current)

    out = {"dr_model_only_error_m": None, "dr_previous_dac_error_m": None}
    if record.pre_dive_fix is None or record.post_dive_fix is None:
        return out
    out["dr_model_only_error_m"] = track_error_at_fix_m(record, dead_reckon_model_only(record))
    if previous is not None:
        try:
            dac = dive_averaged_current(previous)
        except GliderAdcpNavError:
            return out
        out["dr_previous_dac_error_m"] = track_error_at_fix_m(
            record, dead_reckon_with_dac(record, *dac))
    return out


def _feeders(estimator):
    return {"ensembles": estimator.add_ensemble, "attitudes": estimator.add_attitude,
            "depths": estimator.add_depth, "ttw": estimator.add_ttw,
            "gps_fixes": estimator.add_gps_fix}


def _merged_samples(records):
    """(time_s, stream, sample, dive index) of all records in time order (node order)."""
    from ..dive import STREAMS

    rank = {s: r for r, s in enumerate(STREAMS)}

    def keyed(k, record):  # a function, so that each generator keeps its own k
        return ((t, rank[s], k, i, s, x) for i, (t, s, x) in enumerate(record.iter_samples()))

    iterables = [keyed(k, r) for k, r in enumerate(records)]
    for t, _rank, k, _i, s, x in heapq.merge(*iterables):
        yield t, s, x, k


def _estimate_or_none(estimator):
    try:
        return estimator.estimate()
    except GliderAdcpNavError:
        return None


def navigate_records(records, window_config=None, prior_method: str = "statespace",
                     on_surfacing=None):
    """Run the sliding window over consecutive dive records; one summary dict per dive.

    `window_config`: a SlidingWindowConfig (None = defaults). `prior_method`:
    "statespace", "inverse2" or "none" (no prior handed between dives).
    `on_surfacing(dive_index, estimate)`: called with the WindowEstimate taken just
    before each post-dive fix (for tests and plots).
    """
    from ..estimators.sliding_window import SlidingWindowConfig, SlidingWindowEstimator

    estimator = SlidingWindowEstimator(window_config or SlidingWindowConfig())
    feed = _feeders(estimator)
    post_fix_times = {k: (r.post_dive_fix.time_s if r.post_dive_fix is not None else None)
                      for k, r in enumerate(records)}
    summaries = [{"dive": k, "source": r.metadata.get("source_file")
                  or r.metadata.get("source", ""),
                  "surfacing_error_m": None, "surfacing_gap_s": None,
                  "rejected": {}} for k, r in enumerate(records)]
    last_time = {}
    for time_s, stream, sample, k in _merged_samples(records):
        summary = summaries[k]
        if time_s <= last_time.get(stream, -math.inf):
            # The same sample in two consecutive records (a shared surfacing fix).
            summary["rejected"]["duplicate_" + stream] = \
                summary["rejected"].get("duplicate_" + stream, 0) + 1
            continue
        last_time[stream] = time_s
        is_post_fix = stream == "gps_fixes" and time_s == post_fix_times[k]
        if is_post_fix:
            estimate = _estimate_or_none(estimator)
            if on_surfacing is not None:
                on_surfacing(k, estimate)
            if estimate is not None:
                lat, lon = state_position_at(estimate.state, time_s)
                summary["surfacing_error_m"] = (fix_distance_m(lat, lon, sample)
                                                if math.isfinite(lat) else None)
                summary["surfacing_gap_s"] = time_s - estimate.state.time_s
                summary["ttw_scale_at_surfacing"] = float(estimate.ttw_scale)
        outcome = feed[stream](sample)
        if not outcome.accepted:
            key = f"{stream}:{outcome.reason.value}"
            summary["rejected"][key] = summary["rejected"].get(key, 0) + 1
            continue
        if is_post_fix:
            estimate = _estimate_or_none(estimator)
            summary["ttw_scale"] = float(estimate.ttw_scale) if estimate else None
            if prior_method != "none":
                prior = _post_dive_prior(records[k], prior_method, summary)
                if prior is not None:
                    estimator.set_prior_profile(prior)
    for k, record in enumerate(records):
        summaries[k].update(_baseline_errors(record, records[k - 1] if k else None))
        summaries[k]["dive_duration_s"] = float(np.subtract(*record.submerged_interval_s[::-1]))
    return summaries


def _post_dive_prior(record, method, summary):
    from ..estimators.inverse import solve_two_profile_inverse
    from ..estimators.statespace import solve_state_space, truncate_record
    from ..nodes.prior import prior_from_solutions

    # As postdive_node: the dive up to and including its first post-dive fix.
    record = truncate_record(record, record.post_dive_fix.time_s)
    try:
        inverse = solve_two_profile_inverse(record)
        statespace = solve_state_space(record)
    except GliderAdcpNavError as exc:
        summary["prior_error"] = str(exc)
        return None
    return prior_from_solutions(inverse, statespace, method,
                                time_s=record.post_dive_fix.time_s)


def run(args) -> int:
    from ..errors import DataFileError
    from ..io.load import load_dives
    from .paths import output_file

    if args.output:
        output_file(args.output, "--output", args.overwrite)
    options = reader_options(args)
    window_config = None
    if args.params:
        from ..estimators.sliding_window import SlidingWindowConfig
        from ..nodes.params import config_from_params

        window_config = config_from_params(args.params, SlidingWindowConfig, "estimator.")
    records = load_dives([Path(p) for p in args.inputs], options)
    summaries = navigate_records(records, window_config, args.prior)
    text = json.dumps(summaries, indent=2, allow_nan=False, default=float)
    if args.output:
        try:
            Path(args.output).write_text(text + "\n")
        except OSError as exc:
            raise DataFileError(args.output, f"cannot write: {exc}") from exc
    else:
        print(text)
    for s in summaries:
        print(format_summary(s), file=sys.stderr)
    return 0


def _m(value) -> str:
    return "   n/a" if value is None else f"{value:6.0f}"


def format_summary(s) -> str:
    scale = s.get("ttw_scale")
    return (f"dive {s['dive']}: surfacing error {_m(s['surfacing_error_m'])} m | "
            f"dead reckoning: model only {_m(s['dr_model_only_error_m'])} m, previous DAC "
            f"{_m(s['dr_previous_dac_error_m'])} m | TTW scale "
            f"{'n/a' if scale is None else f'{scale:.3f}'}")
