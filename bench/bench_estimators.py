#!/usr/bin/env python3
"""Post-dive estimators: solve time (against a reference commit), skill and coverage.

    .venv/bin/python bench/bench_estimators.py [--repeats N] [--rounds N]
                                               [--reference REF] [--seeds N]
                                               [--calibration N]

1. Timing, ms per call with OPENBLAS_NUM_THREADS=1 (set it to override): on a
   paper-like dive (750 m, 15 s ensembles, ~940 ensembles) `solve_inverse`
   ("inverse"), `solve_two_profile_inverse` plain (the paper's setting) and with the
   Huber IRLS (the default), `solve_state_space`; the same on a real-time-subset dive
   and on the real EKAMSAT dive 100 (GLIDER_ADCP_NAV_SEAGLIDER_DATA, default
   ../shared/data/seaglider; skipped when absent); and the sliding window's update
   (`add_ensemble` + `estimate()`, p50/p99 over a 3-dive real-time-subset mission). Each
   time includes assembly, the solve and every std. "ms" is the median wall clock of
   N runs (default 5) in each of the rounds, "cpu" the median process CPU time: on a
   busy shared machine the CPU time is the fairer figure.
   With --reference REF (e.g. 5a9a754, the start of the one-solver rewrite) the same
   cases run, in the same process order, on REF's source too: `git archive REF` into a
   temporary folder, imported by a subprocess through PYTHONPATH; the two alternate for
   --rounds rounds (default 2) so load on the machine hits both alike. The table then
   shows both and the ratio (this tree / REF), and the largest difference between the
   two trees' results (profiles, their std, track and position std, TTW scale), relative
   to each field's largest magnitude, over every simulated and real dive.
2. Skill: mean profile/position RMSE and 95 % coverage of each method and the two
   baselines over N seeded dives (default 3) of each scenario; and (--calibration N,
   default 50) the pooled coverage over N real-time-subset dives (as test_calibration).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy loads OpenBLAS

import numpy as np  # noqa: E402

from glider_adcp_nav.estimators import baselines, skill  # noqa: E402
from glider_adcp_nav.estimators.inverse import (  # noqa: E402
    InverseConfig,
    solve_inverse,
    solve_two_profile_inverse,
)
from glider_adcp_nav.estimators.statespace import solve_state_space  # noqa: E402
from glider_adcp_nav.simulation import load_scenario, simulate_dive  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
METHODS = {"inverse": solve_inverse, "inverse2": solve_two_profile_inverse,
           "statespace": solve_state_space}
#: The issue's targets (ms, paper-like dive, one BLAS thread).
TARGET_MS = {"inverse2": 50.0, "statespace": 100.0, "window p99": 5.0}
#: Fields compared between this tree and the reference.
PROFILE_FIELDS = ("velocity_east_m_s", "velocity_north_m_s", "std_east_m_s", "std_north_m_s")
TRACK_FIELDS = ("east_m", "north_m", "east_std_m", "north_std_m", "velocity_otg_east_m_s",
                "velocity_otg_north_m_s")


def seaglider_dir() -> Path:
    return Path(os.environ.get("GLIDER_ADCP_NAV_SEAGLIDER_DATA",
                               ROOT.parent / "shared" / "data" / "seaglider"))


def solution_fields(sol) -> dict:
    """The compared numbers of a DiveSolution, by name."""
    out = {"ttw_scale": np.array([sol.ttw_scale, sol.ttw_heading_offset_rad])}
    for p in sol.profiles:
        for f in PROFILE_FIELDS:
            out[f"{p.label}.{f}"] = np.asarray(getattr(p, f), dtype=float)
    for f in TRACK_FIELDS:
        out[f] = np.asarray(getattr(sol.track, f), dtype=float)
    return out


def cases():
    """(dive name, record) of the timed dives, and of every real dive (compared only)."""
    timed = [("paper_like", simulate_dive(load_scenario("paper_like"), 1).record),
             ("realtime_subset", simulate_dive(load_scenario("realtime_subset"), 1).record)]
    real = []
    folder = seaglider_dir()
    if folder.is_dir():
        from glider_adcp_nav.io.seaglider import read_seaglider_dive
        for path in sorted(folder.glob("*/p*.nc")):
            record = read_seaglider_dive(path).record
            real.append((path.stem, record))
            if path.stem == "p1710100":
                timed.append(("EKAMSAT 100", record))
    return timed, real


def window_update_times(n_dives: int = 3) -> tuple[list[float], list[float]]:
    """(wall, cpu) s of add_ensemble + estimate() per ensemble over a real-time-subset
    mission."""
    from glider_adcp_nav.estimators.sliding_window import (
        SlidingWindowConfig,
        SlidingWindowEstimator,
    )
    from glider_adcp_nav.simulation import iter_mission
    add = {"ensembles": "add_ensemble", "depths": "add_depth", "attitudes": "add_attitude",
           "ttw": "add_ttw", "gps_fixes": "add_gps_fix"}
    est = SlidingWindowEstimator(SlidingWindowConfig())
    wall, cpu = [], []
    for k, dive in enumerate(iter_mission(load_scenario("realtime_subset"), n_dives, seed=1)):
        if k:
            est.reset_dive()
        for _t, stream, sample in dive.record.iter_samples():
            w0, c0 = time.perf_counter(), time.process_time()
            getattr(est, add[stream])(sample)
            if stream == "ensembles":
                est.estimate()
                wall.append(time.perf_counter() - w0)
                cpu.append(time.process_time() - c0)
    return wall, cpu


def worker(out_path: str, repeats: int, compare: bool) -> None:
    """Time every case in this interpreter's glider_adcp_nav (the tree on PYTHONPATH) and
    write {case: [wall s...], case + " cpu": [...]} and, with `compare`, the results."""
    timed, real = cases()
    plain = InverseConfig(robust=False)
    times, results = {}, {}
    for name, rec in timed:
        runs = [("inverse", lambda r=rec: solve_inverse(r)),
                ("inverse2 plain", lambda r=rec: solve_two_profile_inverse(r, plain)),
                ("inverse2", lambda r=rec: solve_two_profile_inverse(r)),
                ("statespace", lambda r=rec: solve_state_space(r))]
        for label, func in runs:
            func()                                            # warm-up
            wall, cpu = [], []
            for _ in range(repeats):
                w0, c0 = time.perf_counter(), time.process_time()
                func()
                wall.append(time.perf_counter() - w0)
                cpu.append(time.process_time() - c0)
            times[f"{name}|{label}"] = wall
            times[f"{name}|{label}|cpu"] = cpu
    for clock, updates in zip(("", "|cpu"), window_update_times()):
        for q in (50, 99):
            times[f"window|p{q}{clock}"] = [float(np.percentile(updates, q))]
    if compare:
        for name, rec in timed[:2] + real:
            for label, solve in METHODS.items():
                try:
                    fields = solution_fields(solve(rec))
                except Exception as exc:   # (a dive one tree cannot solve: reported)
                    fields = {"error": np.array([str(exc)])}
                for key, value in fields.items():
                    results[f"{name}|{label}|{key}"] = value
    np.savez(out_path, times=json.dumps(times), **{k: v for k, v in results.items()})


def run_worker(source: Path, repeats: int, compare: bool) -> dict:
    """`worker` in a subprocess importing glider_adcp_nav from `source`."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.npz"
        env = dict(os.environ, PYTHONPATH=str(source), OPENBLAS_NUM_THREADS=os.environ[
            "OPENBLAS_NUM_THREADS"])
        subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker", str(out),
                        "--repeats", str(repeats)] + (["--compare"] if compare else []),
                       env=env, check=True, cwd=tmp)
        with np.load(out, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}


def reference_source(ref: str, folder: Path) -> Path:
    """REF's tracked files (`git archive`) unpacked into `folder`."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", ref], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    return folder


def solver_lines(source: Path) -> int:
    """Lines of the solver modules of a tree (whichever of them exist)."""
    names = ("chain_solver.py", "linalg.py", "least_squares.py")
    files = [source / "glider_adcp_nav" / "estimators" / n for n in names]
    return sum(len(f.read_text().splitlines()) for f in files if f.exists())


def timing(repeats: int, rounds: int, reference: str | None) -> None:
    print(f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}, {os.cpu_count()} "
          f"CPUs; median over {rounds} round(s) of {repeats} runs")
    with tempfile.TemporaryDirectory() as tmp:
        trees = {"this tree": ROOT}
        if reference:
            trees[reference] = reference_source(reference, Path(tmp))
        runs = {label: [] for label in trees}
        for r in range(rounds):
            for label, source in trees.items():
                runs[label].append(run_worker(source, repeats, compare=r == 0))
        lines = {label: solver_lines(source) for label, source in trees.items()}
    merged = {label: _merge_times(rs) for label, rs in runs.items()}
    print("lines of solver code: " + ", ".join(f"{k} {v}" for k, v in lines.items()))
    cols = list(trees)
    header = f"{'dive':16s} {'method':16s}" + "".join(f" {c[:12]:>12s} {'cpu':>7s}"
                                                     for c in cols)
    print(header + ("   ratio (cpu)" if reference else "") + "  target")
    mine = merged["this tree"]
    for key in mine:
        if key.endswith("|cpu"):
            continue
        dive, method = key.split("|")
        row = f"{dive:16s} {method:16s}"
        for c in cols:
            row += f" {merged[c].get(key, np.nan):12.1f} " \
                   f"{merged[c].get(key + '|cpu', np.nan):7.1f}"
        if reference:
            ref_key = key + "|cpu" if key + "|cpu" in mine else key
            row += f"   {mine[key] / merged[reference][key]:5.2f} " \
                   f"({mine[ref_key] / merged[reference][ref_key]:4.2f})"
        target = TARGET_MS.get(method if dive in ("paper_like", "window") else "")
        if target is not None:
            row += f"  {target:4.0f} {'ok' if mine[key] <= target else '!!'}"
        print(row)
    if reference:
        _print_differences(runs["this tree"][0], runs[reference][0])


def _merge_times(worker_runs) -> dict:
    """{case: median ms} over every run of every round."""
    out = {}
    for res in worker_runs:
        for key, values in json.loads(str(res["times"])).items():
            out.setdefault(key, []).extend(values)
    return {k: statistics.median(v) * 1e3 for k, v in out.items()}


def _print_differences(mine: dict, ref: dict) -> None:
    """Largest |this - reference| / max |reference| per method, over all compared dives
    and fields (NaN bins where both are NaN agree)."""
    worst: dict[str, tuple[float, str]] = {}
    errors = []
    for key, value in ref.items():
        if key == "times":
            continue
        dive, method, field = key.split("|", 2)
        if field == "error" or f"{dive}|{method}|error" in mine:
            errors.append(f"{dive} {method}")
            continue
        other = mine.get(key)
        if other is None or other.shape != value.shape:
            errors.append(f"{dive} {method} {field}: missing or reshaped")
            continue
        if not np.array_equal(np.isnan(other), np.isnan(value)):
            errors.append(f"{dive} {method} {field}: NaN pattern differs")
            continue
        ok = ~np.isnan(value)
        scale = float(np.max(np.abs(value[ok]), initial=0.0)) or 1.0
        diff = float(np.max(np.abs(other[ok] - value[ok]), initial=0.0)) / scale
        if diff >= worst.get(method, (-1.0, ""))[0]:
            worst[method] = (diff, f"{dive} {field}")
    print("largest relative difference this tree vs reference (all dives, all fields):")
    for method, (diff, where) in worst.items():
        print(f"  {method:12s} {diff:9.2e}  ({where})")
    for e in errors:
        print(f"  not compared: {e}")


def skill_table(n_seeds: int):
    scenarios = ("paper_like", "realtime_subset", "downlooking_shallow", "strong_shear",
                 "tidal", "model_slow", "turning")
    print(f"\nskill: mean over {n_seeds} seeded dives per scenario (RMSE of the vector; "
          "coverage of the 95 % intervals)")
    print(f"{'scenario':20s} {'method':13s} {'profile m/s':>11s} {'position m':>10s} "
          f"{'prof cov':>8s} {'pos cov':>8s} {'solve ms':>8s}")
    for scen in scenarios:
        acc: dict[str, list] = {}
        for seed in range(1, n_seeds + 1):
            sim = simulate_dive(load_scenario(scen), seed)
            rec, truth = sim.record, sim.truth
            lat, lon = rec.pre_dive_fix.latitude_deg, rec.pre_dive_fix.longitude_deg
            dac = baselines.dive_averaged_current(rec)
            for label, track in (("model only", baselines.dead_reckon_model_only(rec)),
                                 ("TTW + DAC", baselines.dead_reckon_with_dac(rec, *dac))):
                acc.setdefault(label, []).append(
                    (np.nan, skill.position_rmse(track, truth, lat, lon), np.nan, np.nan,
                     np.nan))
            for label, solver in METHODS.items():
                start = time.perf_counter()
                sol = solver(rec)
                ms = (time.perf_counter() - start) * 1e3
                s = skill.solution_skill(sol, truth)
                acc.setdefault(label, []).append(
                    (s["profile_rmse_m_s"], s["position_rmse_m"], s["profile_coverage_95"],
                     s["position_coverage_95"], ms))
        for label, values in acc.items():
            v = np.nanmean(np.array(values, dtype=float), axis=0) if label in METHODS \
                else np.array(values, dtype=float).mean(axis=0)
            print(f"{scen:20s} {label:13s} {v[0]:11.3f} {v[1]:10.1f} {v[2]:8.3f} {v[3]:8.3f} "
                  f"{v[4]:8.0f}")


def calibration(n: int):
    scen = load_scenario("realtime_subset")
    steady = scen.replace(oscillation_amplitude_m_s=0.0, slow_variation_amplitude_m_s=0.0)
    print(f"\ncalibration over {n} real-time-subset dives (95 % intervals; target 90-99 %)")
    for label, scenario, solver in (("inverse2", scen, solve_two_profile_inverse),
                                    ("inverse, steady current", steady, solve_inverse),
                                    ("statespace, steady current", steady, solve_state_space)):
        zp, zx = [], []
        for seed in range(1000, 1000 + n):
            sim = simulate_dive(scenario, seed)
            sol = solver(sim.record)
            zp.append(skill.profile_z_scores(sol.profiles, sim.truth))
            zx.append(skill.position_z_scores(sol.track, sim.truth, sol.datum_latitude_deg,
                                              sol.datum_longitude_deg))
        print(f"  {label:28s} profile {skill.coverage(np.concatenate(zp)):.3f}  "
              f"position {skill.coverage(np.concatenate(zx)):.3f}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--reference", help="git ref to compare with (e.g. 5a9a754)")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--calibration", type=int, default=50)
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--compare", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args.worker, args.repeats, args.compare)
        return
    timing(args.repeats, args.rounds, args.reference)
    if args.seeds:
        skill_table(args.seeds)
    if args.calibration:
        calibration(args.calibration)


if __name__ == "__main__":
    main()
