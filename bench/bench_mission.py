"""Speed of a season: `process` over every shared real dive and over a simulated mission,
against a loop of single `process` calls, in one run.

    .venv/bin/python bench/bench_mission.py                 # 13 real dives + 700 simulated
    .venv/bin/python bench/bench_mission.py --dives 100 --jobs 2 --single 10
    .venv/bin/python bench/bench_mission.py --orientation-cv   # the witness's setting

Every figure is a fresh `glider-adcp-nav process` command (a subprocess: imports and
start-up included), wall time. The simulated mission (`--scenario`, consecutive dives
of `simulation.iter_mission`) is written once as bags into `--cache` and reused. The
"single" figures run `process DIVE --output X.nc` once per dive for the first
`--single` dives; their per-dive cost is set against the batch's wall time x jobs /
dives (what one dive costs a worker, imports and set-up paid once). The machine's load
average is printed before and after: other processes share the cores.
"""

from __future__ import annotations

import argparse
import csv
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("sg171_upward", "sg265_downward", "sg171_ekamsat")


def data_dir() -> Path:
    return Path(os.environ.get("GLIDER_ADCP_NAV_SEAGLIDER_DATA",
                               ROOT.parent / "shared" / "data" / "seaglider"))


#: CPU seconds (user + system) of the finished children, for `cli`.
def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


CPU_SECONDS = []  # CPU s of each `cli` call, in call order (less load-dependent than wall)


def cli(*args) -> float:
    """Wall seconds of one `glider-adcp-nav` command (raises if it fails); its CPU
    seconds (the command and its workers) are appended to CPU_SECONDS."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg")
    cpu0, t0 = _children_cpu_s(), time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "glider_adcp_nav.cli", *map(str, args)],
                          capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    CPU_SECONDS.append(_children_cpu_s() - cpu0)
    if done.returncode not in (0, 1):
        raise SystemExit(f"command failed ({done.returncode}): {args}\n{done.stderr}")
    return wall


def simulated_mission(cache: Path, scenario: str, n_dives: int, seed: int) -> Path:
    """The mission's bags in `cache` (made once; a marker file says it is complete)."""
    from glider_adcp_nav.io.bag import write_dive_bag
    from glider_adcp_nav.simulation import load_scenario
    from glider_adcp_nav.simulation.simulator import iter_mission

    folder = cache / f"{scenario}_seed{seed}_{n_dives}dives"
    marker = folder / ".complete"
    if marker.is_file():
        return folder
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    t0 = time.perf_counter()
    for k, dive in enumerate(iter_mission(load_scenario(scenario), n_dives, seed), 1):
        write_dive_bag(dive.record, folder / f"{scenario}_dive{k:04d}.mcap-bag")
        if k % 50 == 0:
            print(f"  simulated {k}/{n_dives} dives ({time.perf_counter() - t0:.0f} s)",
                  file=sys.stderr)
    marker.write_text("")
    return folder


def batch(inputs, out: Path, jobs: int, method: str):
    """(wall s, rows of the summary CSV) of one mission `process` command."""
    wall = cli("process", *inputs, "--output", out, "--jobs", jobs, "--method", method,
               "-q", "--overwrite")
    batch.cpu_s = CPU_SECONDS[-1]
    with open(out / f"mission_{method}.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    return wall, rows


def singles(paths, out: Path, method: str):
    """(wall s, CPU s) of one single-dive `process` command per path."""
    walls = [cli("process", p, "--output", out / f"single_{k}.nc", "--method", method,
                 "-q", "--overwrite") for k, p in enumerate(paths)]
    return list(zip(walls, CPU_SECONDS[-len(walls):])) if walls else []


def report(label, wall, rows, jobs, single, target_s):
    n = len(rows)
    single_walls = [w for w, _ in single]
    ok = sum(r["status"] == "ok" for r in rows)
    solve = sum(float(r["solve_seconds"] or 0) for r in rows) / max(n, 1)
    per_dive = wall * jobs / max(n, 1)
    print(f"{label}: {n} dives ({ok} ok) in {wall:.1f} s wall with {jobs} job(s) "
          f"(target < {target_s:g} s: {'met' if wall < target_s else 'NOT met'}); "
          f"{per_dive * 1e3:.0f} ms per dive per worker = {per_dive / max(solve, 1e-9):.1f} x "
          f"the solve ({solve * 1e3:.0f} ms)")
    cpu_per_dive = batch.cpu_s / max(n, 1)
    print(f"  CPU: {batch.cpu_s:.1f} s in all, {cpu_per_dive * 1e3:.0f} ms per dive "
          f"(load-independent-ish; on {jobs} idle cores the wall would be about "
          f"{batch.cpu_s / jobs:.1f} s)")
    if single:
        mean = sum(single_walls) / len(single_walls)
        cpu = sum(c for _, c in single) / len(single)
        print(f"  loop of {len(single)} single `process` calls: {sum(single_walls):.1f} s wall, "
              f"{mean * 1e3:.0f} ms wall and {cpu * 1e3:.0f} ms CPU per call (imports and "
              f"set-up each time); batch / single per dive: wall {per_dive / mean:.2f}, "
              f"CPU {cpu_per_dive / cpu:.2f}")
    return per_dive


def orientation_cross_validation(bins_m=(1.0, 2.0, 4.0)) -> None:
    """Leave one mission out: the cell-consistency bin chosen on the other two missions
    (largest smallest log-margin of the residual ratio on the right side of 1), and the
    held-out mission's ratios with it (known: SG171 up, SG265 down)."""
    import math

    import numpy as np

    from glider_adcp_nav.io import orientation
    from glider_adcp_nav.io.seaglider import read_adcp_orientation

    known = {"sg171_upward": "up", "sg171_ekamsat": "up", "sg265_downward": "down"}
    ratios = {}  # (folder, bin) -> [signed log ratio: > 0 right side]
    for bin_m in bins_m:
        orientation.CONSISTENCY_BIN_M = bin_m
        for folder, truth in known.items():
            values = []
            for path in sorted((data_dir() / folder).glob("p*.nc")):
                text = read_adcp_orientation(path).evidence.split("; ")[0]
                if "down/up" not in text:
                    continue
                r = float(text.split("down/up ")[1].split()[0])
                values.append(math.log(r) if truth == "up" else -math.log(r))
            ratios[folder, bin_m] = values
    for held in known:
        train = [f for f in known if f != held]
        best = max(bins_m, key=lambda b: min(v for f in train for v in ratios[f, b]))
        held_ratios = np.exp(np.abs(ratios[held, best])) ** np.sign(ratios[held, best])
        print(f"held out {held}: bin {best:g} m chosen on {', '.join(train)}; held-out "
              f"right-side ratios {np.round(held_ratios, 2).tolist()} (decided if > "
              f"{orientation.CONSISTENCY_RATIO})")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dives", type=int, default=700, help="simulated mission length")
    parser.add_argument("--scenario", default="realtime_subset")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--method", default="inverse2")
    parser.add_argument("--single", type=int, default=13,
                        help="single-dive `process` calls per set (default 13)")
    parser.add_argument("--cache", type=Path,
                        default=Path(tempfile.gettempdir()) / "glider_adcp_nav_bench_mission")
    parser.add_argument("--mission", type=Path, default=None,
                        help="an existing directory of dive bags instead of simulating")
    parser.add_argument("--skip-real", action="store_true")
    parser.add_argument("--orientation-cv", action="store_true",
                        help="only the leave-one-mission-out check of the orientation test")
    args = parser.parse_args(argv)
    if args.orientation_cv:
        orientation_cross_validation()
        return

    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())} "
          f"({os.cpu_count()} cores)")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if not args.skip_real:
            real = [data_dir() / f for f in FOLDERS]
            files = sorted(p for d in real for p in d.glob("p*.nc"))
            wall, rows = batch(real, tmp / "real", args.jobs, args.method)
            loop = singles(files[:args.single], tmp, args.method)
            report("shared real dives", wall, rows, args.jobs, loop, 10.0)
        if args.dives or args.mission:
            mission = args.mission or simulated_mission(args.cache, args.scenario,
                                                        args.dives, args.seed)
            bags = sorted(mission.glob("*.mcap-bag"))
            wall, rows = batch([mission], tmp / "sim", args.jobs, args.method)
            loop = singles(bags[:args.single], tmp, args.method)
            report(f"simulated {args.scenario} mission", wall, rows, args.jobs, loop, 120.0)
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
