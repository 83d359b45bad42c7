#!/usr/bin/env python3
"""Post-dive estimators: solve time, dense-numpy ratio, peak memory, skill and coverage.

    .venv/bin/python bench/bench_estimators.py [--repeats N] [--seeds N] [--calibration N]

1. Timing: `solve_inverse` ("inverse"), `solve_two_profile_inverse` ("inverse2") and
   `solve_state_space` ("statespace") with default settings on a paper-like dive (750 m,
   15 s ensembles, ~1000 ensembles) and a real-time-subset dive (60 s ensembles), median
   of N runs (default 7). Each time includes assembly, the robust (Huber IRLS) solve and
   every std (profile nodes, positions). "inverse2 plain" is the paper's setting (no
   robust loss); "16 std" computes the position std exactly at 16 evenly spread nodes
   (plus the refinement around the fixes) instead of the default 64; "all std" at every
   node.
2. Dense ratio: the inverse's assembled normal matrix (`inverse_system`) solved with
   numpy as a dense matrix - Cholesky, the same right-hand sides, and the covariance
   columns of the same unknowns - against the structured sparse solve of the same
   system (banded chain + dense profile block, `ChainLeastSquares`, as the inverse
   uses); the general sparse LU (`SparseLeastSquares`) is printed alongside.
3. Peak memory: tracemalloc peak of Python allocations during one solve of each method
   (numpy buffers are traced; SuperLU's internal buffers are not, they are ~nnz(L)).
   Targets (issue 4): inverse2 <= 20 ms, statespace <= 50 ms, peak memory < 200 MB.
4. Skill: mean profile/position RMSE and 95 % coverage of each method and the two
   baselines over N seeded dives (default 3) of each scenario; and (--calibration N,
   default 50) the pooled coverage over N real-time-subset dives (as test_calibration).

"ms" is the wall-clock median (the target's measure); "cpu ms" the median process CPU
time, which on a busy shared machine is close to what an idle machine's wall clock would
show with single-threaded BLAS (time spent waiting for a core is not counted).

OpenBLAS threads: on a small shared machine threaded BLAS at these sizes mostly waits
for busy cores, so this script defaults OPENBLAS_NUM_THREADS to 1 (set it to override);
the figures print which setting ran.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import tracemalloc

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy loads OpenBLAS

import numpy as np  # noqa: E402
import scipy.linalg  # noqa: E402

from glider_adcp_nav.estimators import baselines, skill  # noqa: E402
from glider_adcp_nav.estimators.inverse import (InverseConfig, inverse_system,  # noqa: E402
                                                solve_inverse, solve_two_profile_inverse)
from glider_adcp_nav.estimators.inverse import chain_layout  # noqa: E402
from glider_adcp_nav.estimators.linalg import ChainLeastSquares, SparseLeastSquares  # noqa: E402
from glider_adcp_nav.estimators.statespace import solve_state_space  # noqa: E402
from glider_adcp_nav.simulation import load_scenario, simulate_dive  # noqa: E402

METHODS = {"inverse": solve_inverse, "inverse2": solve_two_profile_inverse,
           "statespace": solve_state_space}
TARGET_MS = {"inverse2": 20.0, "statespace": 50.0}


def median_seconds(func, repeats: int, clock=time.perf_counter) -> float:
    func()  # warm-up (imports, caches)
    times = []
    for _ in range(repeats):
        start = clock()
        func()
        times.append(clock() - start)
    return statistics.median(times)


def peak_mb(func) -> float:
    tracemalloc.start()
    func()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 2 ** 20


def sparse_vs_dense(record, two_profiles: bool, repeats: int):
    """(structured s, sparse-LU s, dense s, unknowns) for factor + 2q+2 RHS + the
    profile/position std of the inverse's normal matrix: the structured chain + dense
    block solve the inverse uses (`ChainLeastSquares`), the general sparse LU
    (`SparseLeastSquares`, one solve per std) and dense numpy Cholesky."""
    sys_ = inverse_system(record, two_profiles=two_profiles)
    wanted = np.concatenate([np.arange(o, o + sys_.m) for o in sys_.io]
                            + [sys_.ix + np.arange(0, sys_.k, max(1, sys_.k // 64))])
    q2 = 2 * (sys_.coupling.shape[1] if sys_.coupling is not None else 0)
    rhs = np.random.default_rng(0).normal(size=(sys_.n, 2 + q2))
    layout = chain_layout(sys_)

    def structured():
        ls = ChainLeastSquares(layout, sys_.sigma)
        ls.apply_inverse(rhs)
        ls.covariance_diagonal(wanted)

    def sparse():
        ls = SparseLeastSquares(sys_.design, sys_.sigma)
        ls.apply_inverse(rhs)
        ls.covariance_diagonal(wanted)

    def dense():
        a = sys_.design
        normal = (a.T @ a.multiply(1.0 / sys_.sigma[:, None] ** 2)).toarray()
        factor = scipy.linalg.cho_factor(normal, lower=True)
        scipy.linalg.cho_solve(factor, rhs)
        e = np.zeros((sys_.n, wanted.size))
        e[wanted, np.arange(wanted.size)] = 1.0
        cols = scipy.linalg.cho_solve(factor, e)
        return cols[wanted, np.arange(wanted.size)]

    return median_seconds(structured, repeats), median_seconds(sparse, repeats), \
        median_seconds(dense, max(1, repeats // 2)), sys_.n


def timing(repeats: int):
    dives = {"paper_like": simulate_dive(load_scenario("paper_like"), 1).record,
             "realtime_subset": simulate_dive(load_scenario("realtime_subset"), 1).record}
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}, "
          f"{os.cpu_count()} CPUs, median of {repeats} runs")
    print(f"{'dive':16s} {'method':22s} {'ensembles':>9s} {'ms':>9s} {'target':>7s} "
          f"{'peak MB':>8s} {'cpu ms':>7s}")
    plain = InverseConfig(robust=False)
    fast = InverseConfig(robust=False, position_std_max_points=16)
    every = InverseConfig(position_std_max_points=0)
    for name, rec in dives.items():
        runs = [(m, (lambda f=f, r=rec: f(r))) for m, f in METHODS.items()]
        runs += [("inverse2 plain", lambda r=rec: solve_two_profile_inverse(r, plain)),
                 ("inverse2 plain, 16 std", lambda r=rec: solve_two_profile_inverse(r, fast)),
                 ("inverse2 all std", lambda r=rec: solve_two_profile_inverse(r, every))]
        for label, func in runs:
            ms = median_seconds(func, repeats) * 1e3
            target = TARGET_MS.get(label)
            flag = "" if target is None else (f"{target:5.0f}{' ok' if ms <= target else ' !!'}")
            cpu_ms = median_seconds(func, repeats, time.process_time) * 1e3
            print(f"{name:16s} {label:22s} {len(rec.ensembles):9d} {ms:9.1f} {flag:>7s} "
                  f"{peak_mb(func):8.1f} {cpu_ms:7.1f}")
        for two in (False, True):
            tc, ts, td, n = sparse_vs_dense(rec, two, repeats)
            print(f"{name:16s} {'inverse2' if two else 'inverse':9s} system of {n} unknowns: "
                  f"structured sparse {tc * 1e3:.1f} ms (sparse LU {ts * 1e3:.1f} ms), "
                  f"dense numpy {td * 1e3:.1f} ms (dense / sparse = {td / tc:.1f})")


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
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--calibration", type=int, default=50)
    args = parser.parse_args()
    timing(args.repeats)
    if args.seeds:
        skill_table(args.seeds)
    if args.calibration:
        calibration(args.calibration)


if __name__ == "__main__":
    main()
