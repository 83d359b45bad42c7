#!/usr/bin/env python3
"""Regenerate the bundled simulated dive bags: the only way they are made.

    .venv/bin/python bags/regenerate.py            # rewrites bags/ in place
    .venv/bin/python bags/regenerate.py --output D # writes them into D instead

Each entry of GOLDEN is (scenario name, seed): the same as
``glider-adcp-nav simulate --scenario NAME --seed N --output bags --overwrite``; both
go through `glider_adcp_nav.cli.simulate.write_simulated_dive`. test/test_bags_golden.py
regenerates them into a temporary directory and checks the decoded messages match.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

#: (scenario, seed, dive) of every bundled bag; see bags/README.md. dive None: a single
#: dive (`simulate --scenario S --seed N`); dive k: the k-th dive of the mission
#: (`simulate --scenario S --seed N --dives k`, whose dive 1 equals the single dive), so
#: realtime_subset dive 2 follows the single realtime_subset dive in time and space.
GOLDEN = (("realtime_subset", 1, None), ("realtime_subset", 1, 2),
          ("downlooking_shallow", 1, None))

HERE = Path(__file__).resolve().parent


def stems() -> list[str]:
    """File stems of the GOLDEN bags, in GOLDEN order."""
    from glider_adcp_nav.cli.simulate import output_stem

    return [output_stem(name, seed, dive) for name, seed, dive in GOLDEN]


def regenerate(output_dir=HERE) -> list[tuple[Path, Path]]:
    """Write every GOLDEN bag and truth file into `output_dir` (replacing them)."""
    from glider_adcp_nav.cli.simulate import write_simulated_dive
    from glider_adcp_nav.simulation import load_scenario, simulate_dive, simulate_mission

    written = []
    for (name, seed, dive_number), stem in zip(GOLDEN, stems()):
        scenario = load_scenario(name)
        dive = (simulate_dive(scenario, seed) if dive_number is None
                else simulate_mission(scenario, dive_number, seed)[dive_number - 1])
        written.append(write_simulated_dive(dive, output_dir, stem, overwrite=True))
    return written


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=HERE, help="directory (default bags/)")
    args = parser.parse_args(argv)
    for bag, truth in regenerate(args.output):
        print(bag)
        print(truth)
    return 0


if __name__ == "__main__":
    sys.exit(main())
