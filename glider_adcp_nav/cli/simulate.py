"""`glider-adcp-nav simulate --scenario NAME --seed N --output DIR`: a simulated dive bag.

Writes ``DIR/<scenario>_seed<N>.mcap-bag`` (rosbag2, MCAP storage, the input topics of
docs/topics.md, header stamps = bag timestamps = measurement time) and the ground truth
``DIR/<scenario>_seed<N>_truth.nc`` (CF-1.8 netCDF) next to it. With ``--dives K`` it
simulates K consecutive dives of one mission, ``..._dive<k>.mcap-bag`` / ``_truth.nc``
each. ``--set FIELD=VALUE`` overrides scenario fields (VALUE parsed as YAML).
"""

from __future__ import annotations

import shutil
from pathlib import Path

HELP = "simulate a Seaglider dive: an MCAP bag of the input topics plus its ground truth"


def add_arguments(parser) -> None:
    from ..simulation import SCENARIO_NAMES

    parser.add_argument("--scenario", default="paper_like",
                        help=f"a scenario name ({', '.join(SCENARIO_NAMES)}) or a scenario "
                             "YAML file (default paper_like)")
    parser.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    parser.add_argument("--output", required=True, metavar="DIR",
                        help="directory for the bag(s) and truth file(s)")
    parser.add_argument("--dives", type=int, default=1, metavar="K",
                        help="consecutive dives of one mission (default 1)")
    parser.add_argument("--namespace", default="", help="topic namespace (e.g. sg171)")
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                        dest="overrides", help="override a scenario field (repeatable)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace existing outputs instead of refusing")


def scenario_from_args(name: str, overrides) -> DiveScenario:  # noqa: F821
    """The scenario `name` with FIELD=VALUE overrides applied (ConfigError if bad)."""
    import yaml

    from ..errors import ConfigError
    from ..simulation import load_scenario

    scenario = load_scenario(name)
    changes = {}
    for item in overrides:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ConfigError("--set", f"{item!r} is not FIELD=VALUE")
        try:
            changes[key.strip()] = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ConfigError(f"--set {key}", f"cannot parse {text!r}: {exc}") from exc
    if not changes:
        return scenario
    values = scenario.to_dict()
    unknown = sorted(set(changes) - set(values))
    if unknown:
        raise ConfigError(f"--set {unknown[0]}", "unknown setting: not a field of the "
                                                 f"scenario (fields: {', '.join(values)})")
    values.update(changes)
    try:
        return type(scenario).from_mapping(values)
    except ConfigError as exc:  # named by the flag, not the class
        raise ConfigError(f"--set {exc.setting}", exc.reason) from exc


def output_stem(scenario_name: str, seed: int, dive_number: int | None = None) -> str:
    """File stem of a simulated dive: ``<scenario>_seed<N>[_dive<k>]``."""
    stem = f"{scenario_name}_seed{seed}"
    return stem if dive_number is None else f"{stem}_dive{dive_number:03d}"


def write_simulated_dive(dive, output_dir, stem: str, *, namespace: str = "",
                         overwrite: bool = False) -> tuple[Path, Path]:
    """Write `dive` (a SimulatedDive) as ``<stem>.mcap-bag`` and ``<stem>_truth.nc``."""
    from ..errors import DataFileError
    from ..io.bag import write_dive_bag
    from ..io.truth import write_truth_netcdf

    output_dir = Path(output_dir)
    bag = output_dir / f"{stem}.mcap-bag"
    truth = output_dir / f"{stem}_truth.nc"
    for path in (bag, truth):
        if path.exists():
            if not overwrite:
                raise DataFileError(path, "already exists (use --overwrite to replace it)")
            shutil.rmtree(path) if path.is_dir() else path.unlink()
    try:
        output_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DataFileError(output_dir, f"cannot create output directory: {exc}") from exc
    write_dive_bag(dive.record, bag, namespace=namespace)
    write_truth_netcdf(dive.truth, truth, scenario=dive.scenario)
    return bag, truth


def run(args) -> int:
    from ..errors import ConfigError
    from ..simulation import iter_mission, simulate_dive

    if args.dives < 1:
        raise ConfigError("--dives", f"{args.dives!r} must be >= 1")
    scenario = scenario_from_args(args.scenario, args.overrides)
    if args.dives == 1:
        dives = [(None, simulate_dive(scenario, args.seed))]
    else:
        dives = ((k + 1, d) for k, d in enumerate(iter_mission(scenario, args.dives,
                                                                args.seed)))
    for number, dive in dives:
        bag, truth = write_simulated_dive(
            dive, args.output, output_stem(scenario.name, args.seed, number),
            namespace=args.namespace, overwrite=args.overwrite)
        size = sum(p.stat().st_size for p in bag.rglob("*") if p.is_file())
        print(f"{bag} ({size / 1e6:.2f} MB): {dive.record.describe()}")
        print(f"{truth}: truth, ttw_scale {dive.truth.ttw_scale:g}")
    return 0
