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

#: (scenario, seed) of every bundled bag; see bags/README.md
GOLDEN = (("realtime_subset", 1), ("downlooking_shallow", 1))

HERE = Path(__file__).resolve().parent


def regenerate(output_dir=HERE) -> list[tuple[Path, Path]]:
    """Write every GOLDEN bag and truth file into `output_dir` (replacing them)."""
    from glider_adcp_nav.cli.simulate import output_stem, write_simulated_dive
    from glider_adcp_nav.simulation import load_scenario, simulate_dive

    written = []
    for name, seed in GOLDEN:
        dive = simulate_dive(load_scenario(name), seed)
        written.append(write_simulated_dive(dive, output_dir, output_stem(name, seed),
                                            overwrite=True))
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
