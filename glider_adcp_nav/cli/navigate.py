"""`glider-adcp-nav navigate INPUT...`: the onboard sliding-window estimator, offline.

Runs `estimators.mission.navigate_records` (the same `SlidingWindowEstimator` as
estimator_node, fed in the node's order, with the post-dive hand-over between dives)
over consecutive dives (bags or Seaglider p*.nc files), then prints a per-dive table of
surfacing errors -- the window and every dead-reckoning baseline of docs/method.md §9
-- and a mission summary (median and mean per method over the later dives, the
window's median as a ratio of each baseline's). `--output` writes the same as JSON
({"dives": [...], "summary": {...}}). Exit status: 0 done, 1 an input could not be
read, 2 a usage error (a missing input, dives out of order or of two gliders, bad
parameters).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from ..errors import DataFileError, GliderAdcpNavError
from .reader_options import add_reader_arguments, reader_options, warn_if_ignored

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
    parser.add_argument("--output", "-o", metavar="JSON",
                        help="write the per-dive table and the summary here as JSON")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace an existing --output file instead of refusing")
    add_reader_arguments(parser)


def run(args) -> int:
    from ..estimators.mission import consecutive_problem, mission_summary, navigate_records
    from ..io.load import expand_inputs, load_dive_inputs
    from .paths import output_file

    output = Path(args.output) if args.output else None
    if output is not None:
        output_file(args.output, "--output", args.overwrite)
    options = reader_options(args)
    window_config, node_options = None, {}
    if args.params:
        window_config, node_options = _from_params(args.params)
    inputs = expand_inputs([Path(p) for p in args.inputs])  # missing, unknown: usage (2)
    warn_if_ignored(args, inputs, "navigate")
    try:
        loaded = load_dive_inputs(inputs, options)
    except DataFileError as exc:  # an input that cannot be read: a data error (1)
        print(f"glider-adcp-nav navigate: error: {exc}", file=sys.stderr)
        return 1
    records = [d.record for d in loaded]
    names = [_name(d) for d in loaded]
    problem = consecutive_problem(records, names)
    if problem is not None:
        raise GliderAdcpNavError(problem)
    dives = navigate_records(records, window_config, args.prior, **node_options)
    summary = mission_summary(dives)
    print(format_table(dives, summary))
    if output is not None:
        text = json.dumps({"dives": dives, "summary": summary}, indent=2, allow_nan=False,
                          default=float)
        try:
            output.write_text(text + "\n")
        except OSError as exc:
            raise DataFileError(output, f"cannot write: {exc}") from exc
        print(f"navigate: wrote {output}", file=sys.stderr)
    return 0


def _from_params(path):
    """(window config, navigate_records options) of an estimator_node parameter file:
    its estimator.* section, and the node settings that mean something offline (the
    end-of-dive depth, a fixed datum); the other node's names are warned about."""
    from ..nodes.params import node_configs_from_params

    configs, notes = node_configs_from_params(path, "estimator")
    for note in notes:
        print(f"glider-adcp-nav navigate: warning: {path}: {note}: not used",
              file=sys.stderr)
    node = configs[""]
    options = {"end_of_dive_depth_m": node.end_of_dive_depth_m}
    if math.isfinite(node.datum_latitude_deg):
        options["datum"] = (node.datum_latitude_deg, node.datum_longitude_deg)
    return configs["estimator."], options


def _name(loaded) -> str:
    """The input's file name, with "k/n" for one of several dives of a bag."""
    part = loaded.metadata.get("dive_in_input")
    return loaded.path.name + (f" {part}" if part else "")


_COLUMNS = (("window", "window"), ("model_only", "model"), ("previous_dac", "prev DAC"),
            ("scaled_persistence", "scaled"), ("surface_aware", "surface"))


def _m(value, width=9) -> str:
    return f"{'n/a':>{width}}" if value is None else f"{value:{width}.0f}"


def format_table(dives, summary) -> str:
    """The per-dive surfacing errors (m) and the mission summary, as printed."""
    from ..estimators.mission import ERROR_KEYS

    head = f"{'dive':>4} {'source':<16}" + "".join(f"{t:>9}" for _, t in _COLUMNS) \
        + f"{'TTW scale':>10}"
    lines = ["surfacing error, m (window = onboard estimate; the rest dead reckoning)", head]
    for d in dives:
        scale = d.get("ttw_scale")
        lines.append(f"{d['dive']:>4} {Path(str(d['source'])).name[:16]:<16}"
                     + "".join(_m(d.get(ERROR_KEYS[m])) for m, _ in _COLUMNS)
                     + ("       n/a" if scale is None else f"{scale:10.3f}")
                     + ("  short dive" if d.get("short_dive") else ""))
    lines.append(f"later dives ({summary['n_dives']}, all methods with a figure):")
    for stat in ("median_m", "mean_m"):
        lines.append(f"{'':>4} {stat[:-2]:<16}"
                     + "".join(_m(summary[m][stat]) for m, _ in _COLUMNS))
    ratios = summary["window_median_ratio"]
    lines.append(f"{'':>4} {'window/baseline':<16}{'':>9}" + "".join(
        f"{'n/a':>9}" if ratios[m] is None else f"{ratios[m]:9.2f}" for m, _ in _COLUMNS[1:]))
    interval = summary.get("window_interval")
    if interval and interval["components"]:
        lines.append(f"{'':>4} window's 95 % intervals hold {interval['within_95']} of "
                     f"{interval['components']} errors (east and north, within 1.96 sigma)")
    return "\n".join(lines)
