"""Seaglider figures: time to read and to process one EKAMSAT dive (split into reading
and solving), and the per-dive tables of docs/seaglider.md.

    .venv/bin/python bench/bench_seaglider.py            # timing of one EKAMSAT dive
    .venv/bin/python bench/bench_seaglider.py --tables   # + residual RMS and the
                                                         #   comparison with APL-UW

The data folder is $GLIDER_ADCP_NAV_SEAGLIDER_DATA (default ../shared/data/seaglider).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

from glider_adcp_nav.estimators.inverse import solve_inverse, solve_two_profile_inverse
from glider_adcp_nav.estimators.statespace import solve_state_space
from glider_adcp_nav.io.apl_uw import (
    apl_uw_inverse_config,
    profile_rms_difference,
    read_like_apl_uw,
)
from glider_adcp_nav.io.seaglider import read_seaglider_dive

ROOT = Path(__file__).resolve().parents[1]
METHODS = {"inverse": solve_inverse, "inverse2": solve_two_profile_inverse,
           "statespace": solve_state_space}


def data_dir() -> Path:
    return Path(os.environ.get("GLIDER_ADCP_NAV_SEAGLIDER_DATA",
                               ROOT.parent / "shared" / "data" / "seaglider"))


def timed(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def bench_one(path: Path, repeat: int) -> None:
    t_read, dive = timed(lambda: read_seaglider_dive(path), repeat)
    print(f"{path.name}: {dive.record.describe()}")
    print(f"  read (netCDF -> DiveRecord, QC): {t_read * 1e3:8.1f} ms (median of {repeat})")
    for name, solve in METHODS.items():
        t_solve, sol = timed(lambda: solve(dive.record), repeat)
        print(f"  solve {name:<10}: {t_solve * 1e3:8.1f} ms   "
              f"total {1e3 * (t_read + t_solve):8.1f} ms   "
              f"({sol.n_observations} cells, status {sol.status.value})")


def comparison_rows(path: Path):
    """Per dive: (name, defaults (desc, asc), mimic (desc, asc), depths compared)."""
    dive = read_seaglider_dive(path)
    if dive.reference is None:
        return None
    ours = solve_two_profile_inverse(dive.record)
    like = read_like_apl_uw(path)
    mimic = solve_two_profile_inverse(like.record, apl_uw_inverse_config(like.record))
    row = [path.name]
    for sol, ref in ((ours, dive.reference), (mimic, like.reference)):
        for label in ("descent", "ascent"):
            row.append(profile_rms_difference(sol.profile(label), ref, label))
    return row


def tables(folder: Path) -> None:
    files = sorted(folder.glob("*/p*.nc"))
    print("\nADCP residual RMS (m/s) and TTW scale |a| per method, defaults")
    print("| dive | ensembles | cells kept | inverse | inverse2 | statespace | |a| inverse2 |")
    print("|---|---|---|---|---|---|---|")
    for f in files:
        dive = read_seaglider_dive(f)
        sols = {name: solve(dive.record) for name, solve in METHODS.items()}
        rms = " | ".join(f"{sols[m].adcp_residual_rms_m_s:.4f}" for m in METHODS)
        print(f"| {f.name} | {len(dive.record.ensembles)} | {sols['inverse'].n_observations} "
              f"| {rms} | {sols['inverse2'].ttw_scale:.2f} |")
    print("\nRMS |ours - APL-UW| (m/s) of the descent / ascent profiles on their 5 m grid "
          "(depths compared)")
    print("| dive | defaults descent | defaults ascent | mimic descent | mimic ascent |")
    print("|---|---|---|---|---|")
    for f in files:
        row = comparison_rows(f)
        if row is None:
            continue
        cells = " | ".join(f"{r:.3f} ({n})" if n else "- (0)" for r, n in row[1:])
        print(f"| {row[0]} | {cells} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--tables", action="store_true")
    args = parser.parse_args()
    folder = data_dir()
    bench_one(folder / "sg171_ekamsat" / "p1710100.nc", args.repeat)
    if args.tables:
        tables(folder)


if __name__ == "__main__":
    main()
