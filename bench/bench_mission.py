"""Speed of a season: `process` over every shared real dive and over a simulated mission,
against a loop of single `process` calls, in one run.

    .venv/bin/python bench/bench_mission.py                 # 13 real dives + 700 simulated
    .venv/bin/python bench/bench_mission.py --dives 100 --jobs 2 --single 10
    .venv/bin/python bench/bench_mission.py --orientation-cv   # the witness's setting

Each set is one fresh `glider-adcp-nav process` command (a subprocess: imports and
start-up included): its wall time (the target) and CPU time (its own and its workers':
less dependent on the other processes sharing the cores). The simulated mission
(`--scenario`, consecutive dives of `simulation.iter_mission`) is written once as bags
into `--cache` and reused (its making is not timed). Then, in the same run, a loop of
`--single` single-dive `process DIVE --output X.nc` calls, a process that only does
the imports and set-up of one, and the solve timed alone in this process. The per-dive
target (issue #16: within 1.5x of a single call's solve, imports and set-up paid once)
is stated both ways: the batch's CPU per dive beyond one set of imports against the
single call's solve, and against the single call's CPU minus its imports. The load
average is printed before and after each set: other processes share the cores.
"""

from __future__ import annotations

import argparse
import csv
import math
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
    """(wall s, CPU s, rows of the summary CSV) of one mission `process` command."""
    wall = cli("process", *inputs, "--output", out, "--jobs", jobs, "--method", method,
               "-q", "--overwrite")
    with open(out / f"mission_{method}.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    return wall, CPU_SECONDS[-1], rows


def singles(paths, out: Path, method: str):
    """[(wall s, CPU s, solve s as the product records)] of one single-dive `process`
    command per path."""
    from glider_adcp_nav.io.products import read_product_summary

    out_rows = []
    for k, path in enumerate(paths):
        product = out / f"single_{k}.nc"
        wall = cli("process", path, "--output", product, "--method", method, "-q",
                   "--overwrite")
        solve = float(read_product_summary(product).get("solve_seconds") or "nan")
        out_rows.append((wall, CPU_SECONDS[-1], solve))
    return out_rows


_IMPORTS = """import sys
from pathlib import Path
from glider_adcp_nav.cli import blas_threads, build_parser
from glider_adcp_nav.batch import DiveJob, _preload
build_parser()
with blas_threads(1):
    _preload([DiveJob(Path(p), Path("x.nc"), sys.argv[1], None, None) for p in sys.argv[2:]])
"""


def import_cost(paths, method: str) -> tuple[float, float]:
    """(wall s, CPU s) of a process that only imports and sets up what `process` does
    for these inputs (the parser, numpy/scipy/BLAS limits, readers, estimator)."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    cpu0, t0 = _children_cpu_s(), time.perf_counter()
    subprocess.run([sys.executable, "-c", _IMPORTS, method, *map(str, paths)], check=True,
                   env=env)
    return time.perf_counter() - t0, _children_cpu_s() - cpu0


def solve_cpu_s(paths, method: str) -> float:
    """Mean CPU seconds of the solve alone (read first, not timed), in this process, with
    one BLAS thread, after one untimed solve (the estimator's own lazy imports, which a
    batch pays once, are not a dive's solve)."""
    from threadpoolctl import threadpool_limits

    from glider_adcp_nav.batch import solve
    from glider_adcp_nav.cli.process import load_config
    from glider_adcp_nav.io.load import load_dive

    config, total = load_config(method, None), 0.0
    records = [load_dive(path).record for path in paths]
    # one BLAS thread, as the commands run (process CPU time would count idle spinning
    # threads of a threaded BLAS)
    with threadpool_limits(limits=1, user_api="blas"):
        if records:
            solve(method, records[0], config)
        for record in records:
            cpu0 = time.process_time()
            solve(method, record, config)
            total += time.process_time() - cpu0
    return total / max(len(paths), 1)


def report(label, wall, cpu, rows, jobs, single, imports, solve_cpu, target_s):
    """Print the figures of one set (module docstring)."""
    n = max(len(rows), 1)
    ok = sum(r["status"] == "ok" for r in rows)
    print(f"{label}: {len(rows)} dives ({ok} ok) in {wall:.1f} s wall with {jobs} job(s) "
          f"(target < {target_s:g} s: {'met' if wall < target_s else 'NOT met'}); "
          f"{cpu:.1f} s CPU in all")
    import_wall, import_cpu = imports
    per_dive = cpu / n
    marginal = max(cpu - import_cpu, 0.0) / n
    print(f"  batch CPU per dive: {per_dive * 1e3:.0f} ms all in; {marginal * 1e3:.0f} ms "
          f"beyond one set of imports and set-up ({import_cpu:.2f} s CPU, "
          f"{import_wall:.2f} s wall)")
    solve_wall = sum(float(r["solve_seconds"] or 0) for r in rows) / n
    print(f"  solve per dive: {solve_cpu * 1e3:.0f} ms CPU (timed alone in this process), "
          f"{solve_wall * 1e3:.0f} ms wall as the batch's products record it")
    if not single:
        return
    walls, cpus, solves = zip(*single)
    mean_wall, mean_cpu = sum(walls) / len(walls), sum(cpus) / len(cpus)
    single_solve = sum(solves) / len(solves)
    print(f"  loop of {len(single)} single `process` calls: {sum(walls):.1f} s wall "
          f"(the batch: {wall * len(single) / n:.1f} s for as many dives); per call "
          f"{mean_wall * 1e3:.0f} ms wall, {mean_cpu * 1e3:.0f} ms CPU, of which "
          f"{import_cpu * 1e3:.0f} ms imports and set-up; solve {single_solve * 1e3:.0f} ms "
          f"wall as the product records it")
    beyond = mean_cpu - import_cpu
    for name, base in (("the single call's solve (CPU, timed alone)", solve_cpu),
                       ("the single call's solve (wall, as recorded)", single_solve),
                       ("the single call's cost minus its imports (CPU)", beyond)):
        ratio = marginal / base if base > 0 else math.inf
        print(f"  per-dive target (<= 1.5x): batch {marginal * 1e3:.0f} ms / {name} "
              f"{base * 1e3:.0f} ms = {ratio:.1f}x ({'met' if ratio <= 1.5 else 'NOT met'})")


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
        sets = []
        if not args.skip_real:
            real = [data_dir() / f for f in FOLDERS]
            files = sorted(p for d in real for p in d.glob("p*.nc"))
            sets.append(("shared real dives", real, files, tmp / "real", 10.0))
        if args.dives or args.mission:
            mission = args.mission or simulated_mission(args.cache, args.scenario,
                                                        args.dives, args.seed)
            bags = sorted(mission.glob("*.mcap-bag"))
            sets.append((f"simulated {args.scenario} mission", [mission], bags, tmp / "sim",
                         120.0))
        for label, inputs, dives, out, target_s in sets:
            wall, cpu, rows = batch(inputs, out, args.jobs, args.method)
            loop = singles(dives[:args.single], tmp, args.method)
            imports = import_cost(dives[:1], args.method)
            solve_cpu = solve_cpu_s(dives[:max(args.single, 3)], args.method)
            report(label, wall, cpu, rows, args.jobs, loop, imports, solve_cpu, target_s)
            print(f"  load average now: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
