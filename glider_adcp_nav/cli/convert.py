"""`glider-adcp-nav convert p*.nc ... --output DIR [--combine]`: Seaglider dives to bags.

Each basestation file becomes one rosbag2 MCAP bag (a directory named after the file,
``DIR/p1710100.mcap-bag``, the suffix `simulate` uses) with the five input topics of
docs/topics.md, stamped with the original measurement times, so a real dive replays like
a simulated one. With
``--combine`` consecutive dives of one glider (dive numbers n, n+1, ...) go into one bag
per run (``DIR/p1710100-0102.mcap-bag``); samples two files share (the GPS fix ending one dive
and starting the next) are kept once. A file that cannot be read is reported and
skipped; the exit status is then 1 (2: a usage error).
"""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

from ..errors import GliderAdcpNavError
from .reader_options import add_reader_arguments, reader_options

HELP = "convert Seaglider basestation p*.nc dives into rosbag2 MCAP bags"

#: Suffix of the bag directories (the same as `simulate` writes).
BAG_SUFFIX = ".mcap-bag"


def add_arguments(parser) -> None:
    parser.add_argument("files", nargs="+", help="basestation per-dive netCDF files (p*.nc)")
    parser.add_argument("--output", "-o", required=True, help="directory for the bags")
    parser.add_argument("--combine", action="store_true",
                        help="one bag per run of consecutive dives instead of one per dive")
    parser.add_argument("--namespace", default="",
                        help="topic namespace inside the bag (e.g. sg171)")
    add_reader_arguments(parser)


def runs_of_consecutive_dives(dives) -> list[list]:
    """Group SeagliderDive objects (any order) into runs of one glider's consecutive
    dive numbers, each run in dive order."""
    def key(d):
        return (d.metadata.get("glider", ""), int(d.metadata.get("dive", "-1") or -1))

    runs: list[list] = []
    for dive in sorted(dives, key=key):
        glider, number = key(dive)
        if runs:
            last_glider, last_number = key(runs[-1][-1])
            if glider == last_glider and number == last_number + 1 and number >= 0:
                runs[-1].append(dive)
                continue
        runs.append([dive])
    return runs


def combine_records(records):
    """One DiveRecord from several (consecutive) ones; returns (record, removed) with
    removed = Counter of samples present in two records (kept once)."""
    from ..dive import PER_DIVE_METADATA, STREAMS, DiveRecord

    streams = {name: [s for r in records for s in getattr(r, name)] for name in STREAMS}
    metadata = dict(records[0].metadata)
    for key in PER_DIVE_METADATA:
        values = [r.metadata.get(key, "") for r in records]
        metadata[key] = ",".join(values)
    return DiveRecord.from_unsorted(metadata=metadata, **streams)


def _bag_name(run) -> str:
    first = Path(run[0].path).stem
    if len(run) == 1:
        return first + BAG_SUFFIX
    return f"{first}-{int(run[-1].metadata['dive']):04d}{BAG_SUFFIX}"


def run(args) -> int:
    from ..io.bag import write_dive_bag
    from ..io.load import load_dive_inputs
    from .paths import output_directory, refuse_repeated_inputs

    options = reader_options(args)
    out = output_directory(args.output, "--output")
    failures: list = []
    loaded = load_dive_inputs(args.files, options, failures=failures)
    # (a dive file named twice, also as a directory's: it would go into two bags)
    refuse_repeated_inputs(item.path for item in loaded if item.seaglider is not None)
    for _path, exc in failures:
        print(f"glider-adcp-nav convert: skipped: {exc}", file=sys.stderr)
    dives = []
    for item in loaded:
        if item.seaglider is None:
            if not any(path == item.path for path, _ in failures):  # (once per bag)
                print(f"glider-adcp-nav convert: skipped: {item.path}: already a bag",
                      file=sys.stderr)
                failures.append((item.path, None))
            continue
        dive = item.seaglider
        rejected = ", ".join(f"{k} {v}" for k, v in sorted(dive.qc_report.items())) or "none"
        print(f"{item.path.name}: {dive.record.describe()}; ADCP "
              f"{dive.metadata['adcp_orientation']}-looking; removed: {rejected}")
        for item_missing in dive.missing:
            print(f"{item.path.name}: missing: {item_missing}")
        for warning in item.warnings:
            print(f"glider-adcp-nav convert: warning: {item.path.name}: {warning}",
                  file=sys.stderr)
        dives.append(dive)
    runs = runs_of_consecutive_dives(dives) if args.combine else [[d] for d in dives]
    names = [_bag_name(r) for r in runs]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:  # before any is written (one would replace the other or fail half-way)
        raise GliderAdcpNavError(f"two inputs would both write {', '.join(twice)}: give "
                                 "each file once, or convert them into separate "
                                 "--output directories")
    for run_ in runs:
        if len(run_) == 1:
            record, removed = run_[0].record, Counter()
        else:
            record, removed = combine_records([d.record for d in run_])
        path = out / _bag_name(run_)
        write_dive_bag(record, path, namespace=args.namespace)
        shared = f" ({sum(removed.values())} shared samples kept once)" if removed else ""
        print(f"wrote {path} from {len(run_)} dive(s){shared}")
    return 1 if failures else 0
