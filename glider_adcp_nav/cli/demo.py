"""`glider-adcp-nav demo`: the main job, end to end through the running ROS graph.

Replays a bundled simulated dive (bags/) through estimator_node and postdive_node running
as separate processes, with recorder_node recording their outputs; then prints the
current profile (descent/ascent from the post-dive node, the sliding window's profile on
surfacing, the truth when the bag has one) and the surfacing error of the onboard
estimate against the two dead-reckoning baselines, and writes a plot. Nodes whose
estimator is not available in this checkout are skipped, and the demo says so.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

HELP = "replay a bundled dive through the ROS graph; print the profile and surfacing error"

REPO_ROOT = Path(__file__).resolve().parents[2]
#: The demo dive and the dive before it (bags/README.md): the previous dive gives the
#: "TTW + previous dive's DAC" baseline, as a pilot would dead-reckon.
DEFAULT_BAG = REPO_ROOT / "bags" / "realtime_subset_seed1_dive002.mcap-bag"
DEFAULT_PREVIOUS = REPO_ROOT / "bags" / "realtime_subset_seed1.mcap-bag"


def add_arguments(parser) -> None:
    parser.add_argument("--bag", default=str(DEFAULT_BAG),
                        help="dive bag to replay (default: the bundled real-time-subset dive)")
    parser.add_argument("--rate", type=float, default=200.0,
                        help="replay speed, multiple of real time (default 200)")
    parser.add_argument("--output", default="out/demo",
                        help="folder for the recorded outputs and the plot (default out/demo)")
    parser.add_argument("--previous", default=None, metavar="BAG",
                        help="the previous dive's bag, for the previous-DAC baseline "
                             "(default: the bundled dive before the default --bag; "
                             "'none' for no previous dive)")


def available_nodes() -> tuple[tuple[str, ...], list[str]]:
    """Nodes whose estimators exist in this checkout, and notes on what is missing."""
    need = {"estimator": ["glider_adcp_nav.estimators.sliding_window"],
            "postdive": ["glider_adcp_nav.estimators.inverse",
                         "glider_adcp_nav.estimators.statespace"]}
    nodes, notes = [], []
    for node, modules in need.items():
        missing = [m for m in modules if importlib.util.find_spec(m) is None]
        if missing:
            notes.append(f"{node}_node skipped: {', '.join(missing)} not available yet")
        else:
            nodes.append(node)
    return tuple(nodes), notes


def _truth_for(bag: Path):
    path = bag.parent / (bag.name.replace(".mcap-bag", "") + "_truth.nc")
    if not path.exists():
        return None
    from ..io.truth import read_truth_netcdf

    return read_truth_netcdf(path)


def _fmt(x, width=7, digits=3) -> str:
    return f"{'-':>{width}}" if x is None or not math.isfinite(x) else f"{x:{width}.{digits}f}"


def profile_table(outputs, truth, surfacing_profile, every_m: float = 50.0) -> str:
    """Rows every `every_m` of depth: post-dive descent/ascent, window, truth (m/s)."""
    import numpy as np

    dive = outputs.dive_profiles[-1] if outputs.dive_profiles else ()
    columns = [(p.label, p) for p in dive]
    if surfacing_profile is not None:
        columns.append(("window", surfacing_profile))
    depths = None
    for _label, p in columns:
        depths = p.depth_m if depths is None or p.depth_m.size > depths.size else depths
    if depths is None:
        return "(no profile published)"
    deepest = max((p.depth_m[np.isfinite(p.velocity_east_m_s)].max(initial=0.0)
                   for _label, p in columns), default=0.0)
    depths = depths[depths <= deepest]
    step = max(1, int(round(every_m / max(np.median(np.diff(depths)), 1e-6))))
    head = "depth_m " + " ".join(f"{label + ' u,v':>17}" for label, _ in columns)
    if truth is not None:
        head += f" {'truth descent u,v':>19}"
    lines = [head]
    for z in depths[::step]:
        row = f"{z:7.0f} "
        for _label, p in columns:
            u = np.interp(z, p.depth_m, p.velocity_east_m_s, left=np.nan, right=np.nan)
            v = np.interp(z, p.depth_m, p.velocity_north_m_s, left=np.nan, right=np.nan)
            row += f" {_fmt(u)},{_fmt(v)} "
        if truth is not None:
            tu, tv = truth.profile_at(z, "descent") if hasattr(truth, "profile_at") else \
                (np.interp(z, truth.profile_depth_m, truth.descent_velocity_east_m_s),
                 np.interp(z, truth.profile_depth_m, truth.descent_velocity_north_m_s))
            row += f"  {_fmt(float(tu))},{_fmt(float(tv))}"
        lines.append(row)
    return "\n".join(lines)


def run(args) -> int:
    from ..errors import DataFileError
    from ..estimators.mission import baseline_errors, fix_distance_m
    from ..io.bag import read_dive_bag
    from ..nodes.graph import run_graph
    from ..nodes.recorded import read_graph_outputs, surfacing_estimate

    bag = Path(args.bag)
    if not bag.is_dir():
        raise DataFileError(bag, "no such bag directory")
    out_dir = Path(args.output)
    recorded = out_dir / "recorded"
    if recorded.exists():
        import shutil

        shutil.rmtree(recorded)
    nodes, notes = available_nodes()
    for note in notes:
        print(f"demo: {note}")
    record, _rejected = read_dive_bag(bag)
    print(f"demo: replaying {bag.name} ({record.describe()}) at {args.rate:g}x through "
          f"{', '.join(n + '_node' for n in nodes) or 'no estimator node'} + recorder_node")
    graph = run_graph(bag, out_dir, rate=args.rate, nodes=nodes)
    first = record.gps_fixes[0]
    outputs = read_graph_outputs(graph.recorded_bag, (first.latitude_deg, first.longitude_deg))
    print(f"demo: graph processed {sum(graph.input_counts.values())} input messages in "
          f"{graph.processing_wall_s:.1f} s wall; recorded "
          f"{sum(outputs.counts.values())} output messages to {graph.recorded_bag}")
    for node in nodes:
        values = graph.diagnostics.get(node, {}).get("values", {})
        print(f"demo: {node}_node rejected {values.get('rejected.total', '?')} input messages")

    truth = _truth_for(bag)
    fix = record.post_dive_fix
    surfacing_profile = None
    error = None
    if "estimator" in nodes and fix is not None:
        lat, lon, state = surfacing_estimate(outputs.odometry, fix)
        if state is not None and math.isfinite(lat):
            error = fix_distance_m(lat, lon, fix)
        before = [p for p in outputs.window_profiles if p.time_s < fix.time_s]
        surfacing_profile = before[-1] if before else None
    print("\nocean current profile (m/s, east,north):")
    print(profile_table(outputs, truth, surfacing_profile))

    previous_bag = args.previous
    if previous_bag is None and bag.resolve() == DEFAULT_BAG.resolve():
        previous_bag = DEFAULT_PREVIOUS
    if previous_bag is not None and str(previous_bag).lower() == "none":
        previous_bag = None
    previous = None
    if previous_bag is not None:
        previous, _ = read_dive_bag(Path(previous_bag))
    baselines = baseline_errors(record, previous)
    print("\nsurfacing error (distance from the post-dive GPS fix, m):")
    print(f"  onboard sliding-window estimate      {_fmt(error, 8, 1)}"
          + ("" if "estimator" in nodes else "   (estimator_node not available)"))
    model_only = _fmt(baselines['dr_model_only_error_m'], 8, 1)
    print(f"  dead reckoning, flight model only    {model_only}")
    prev = baselines["dr_previous_dac_error_m"]
    print(f"  dead reckoning + previous dive's DAC {_fmt(prev, 8, 1)}"
          + ("" if previous is not None else "   (no previous dive: pass --previous BAG)"))
    if outputs.paths:
        print(f"  post-dive smoothed path: {outputs.paths[-1][0].size} poses")
    plot = out_dir / "demo.png"
    write_plot(plot, outputs, truth, surfacing_profile, record)
    print(f"\ndemo: plot written to {plot}")
    bad = {n: c for n, c in graph.return_codes.items() if c != 0}
    if bad:
        print(f"demo: processes exited with {bad}", file=sys.stderr)
        return 1
    return 0


def write_plot(path: Path, outputs, truth, surfacing_profile, record) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..estimators.baselines import dead_reckon_model_only
    from ..geodesy import LocalTangentPlane

    fig, (ax_u, ax_v, ax_xy) = plt.subplots(1, 3, figsize=(14, 6))
    profiles = list(outputs.dive_profiles[-1]) if outputs.dive_profiles else []
    if surfacing_profile is not None:
        profiles.append(surfacing_profile)
    for p in profiles:
        ax_u.plot(p.velocity_east_m_s, p.depth_m, label=p.label)
        ax_v.plot(p.velocity_north_m_s, p.depth_m, label=p.label)
    if truth is not None:
        ax_u.plot(truth.descent_velocity_east_m_s, truth.profile_depth_m, "k--", lw=0.8,
                  label="truth descent")
        ax_v.plot(truth.descent_velocity_north_m_s, truth.profile_depth_m, "k--", lw=0.8,
                  label="truth descent")
    for ax, name in ((ax_u, "east"), (ax_v, "north")):
        ax.invert_yaxis()
        ax.set_xlabel(f"{name} velocity (m/s)")
        ax.set_ylabel("depth (m)")
        ax.legend(fontsize=8)
    first = record.gps_fixes[0]
    plane = LocalTangentPlane(first.latitude_deg, first.longitude_deg)
    if outputs.odometry:
        e = [s.east_m for s in outputs.odometry if s.position_anchored]
        n = [s.north_m for s in outputs.odometry if s.position_anchored]
        ax_xy.plot(e, n, ".", ms=2, label="onboard odometry")
    for _t, e, n in outputs.paths[-1:]:
        ax_xy.plot(e, n, label="post-dive smoothed path")
    if record.pre_dive_fix is not None:
        dr = dead_reckon_model_only(record)
        e0, n0 = plane.to_enu(record.pre_dive_fix.latitude_deg, record.pre_dive_fix.longitude_deg)
        ax_xy.plot(dr.east_m + e0, dr.north_m + n0, ":", label="dead reckoning (model only)")
    fe, fn = plane.to_enu([f.latitude_deg for f in record.gps_fixes],
                          [f.longitude_deg for f in record.gps_fixes])
    ax_xy.plot(fe, fn, "k^", label="GPS fixes")
    ax_xy.set_xlabel("east (m)")
    ax_xy.set_ylabel("north (m)")
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
