#!/usr/bin/env python3
"""Sliding-window estimator latency over a long simulated mission, and the batch
state-space solve time.

    .venv/bin/python bench/bench_sliding_window.py [--dives N] [--scenario NAME]
                                                   [--no-dense] [--calibration N]
                                                   [--skill N] [--surfacing N]
                                                   [--missions N]

1. Window: `iter_mission(load_scenario(NAME), N, seed=1)` (default realtime_subset,
   40 dives of ~2.5 h) replayed sample by sample into one SlidingWindowEstimator
   (defaults: 300 s window, 1000 m grid at 5 m); at each new dive `reset_dive()` turns
   the window's profile into the next dive's prior. The *update* timed is what the node
   does per ADCP ensemble: `add_ensemble` + `estimate()`. Prints p50/p99/max (target
   p99 <= 5 ms), the p50/p99 in the first vs the last 10 % of the mission (flatness),
   the per-sample `add_*` cost, and Python memory held by the estimator code
   (tracemalloc, allocations made in glider_adcp_nav/estimators) after the first dive
   vs at the end (growth should be ~0).
2. Batch: `solve_state_space` on a paper-like dive (750 m, 931 ensembles) and on the
   real-time-subset dive, median of 5 runs, peak Python memory; and (unless --no-dense)
   the same real-time-subset system solved densely with numpy (normal matrix Cholesky)
   for the ratio.

3. With --calibration N: the coverage of the batch solution's 95 % intervals (profile
   bins and track positions, both components) over N seeded dives of each of
   paper_like, realtime_subset and tidal, each as it is (its time-varying current) and
   with a current constant in time, with the default current anomaly (sigma_b) and
   with it off. The issue asks for 90-99 %.

4. With --skill N: per scenario (its own currents, time-varying where it says so), the
   mean profile and position RMSE of solve_state_space and the position RMSE of the two
   dead-reckoning baselines (model TTW only; TTW + dive-averaged current) over N dives.

5. With --surfacing N: the window over an N-dive mission of --scenario (navigate_records,
   the statespace prior handed between dives), with the default current anomaly and
   with it off: the fraction of surfacing errors (the newest state carried to the
   post-dive fix, minus the fix; east and north) within 1.96 sigma (state covariance
   carried to the fix time plus the fix's own variance). The window is skipped.

6. With --missions N [--jobs J] [--seeds S...] [--cache DIR]: navigate_records over N-dive
   missions (seeds 1 and 2) of six scenarios and real_like, and over the shared real
   Seaglider missions (when present: GLIDER_ADCP_NAV_SEAGLIDER_DATA or
   ../shared/data/seaglider), for each of the CANDIDATES window settings: per candidate
   the later-dive medians of the window and the four baselines, the ratios, the worst dive
   against the previous-DAC baseline and the coverage of the 95 % surfacing intervals (as
   in 5); the default's per-dive table (as `navigate` prints it); then
   leave-one-mission-out cross validation: each mission judged with the candidate that
   scores best (median window / previous-DAC over later dives) on all the other missions
   -- the held-out figures. The window is skipped.

7. With --statistics N [--seeds S...]: per mission (real and simulated) the medians of
   the ADCP near-cell TTW ratio, the dive-to-dive change of the submerged current and
   the surface drift against the dive's submerged current (the real_like scenario is
   set to match the real missions on these; docs/method.md §12).

8. With --intervals N [--jobs J] [--seeds S...] [--cache DIR]: the missions of 6 with
   the level's change in the reported covariance at each rate of LEVEL_CHANGE_GRID
   (`level_change_prior_m_s_per_sqrt_h`; the estimate does not depend on it): the
   coverage and mean log score of the later dives' 95 % surfacing intervals, and the
   leave-one-mission-out choice of the rate by that log score with its held-out figures.

9. With --oracle N [--jobs J] [--seeds S...]: N-dive simulated missions of
   MISSION_SCENARIOS navigated with the hand-over's profile as made, and replaced by the
   true profile of the dive just finished or of the dive to come: how much of the
   window's later-dive error is the current's change between dives (docs/method.md §12).

OpenBLAS threads: on a small shared machine, OPENBLAS_NUM_THREADS=1 is usually faster
for these sizes (thread wake-ups dominate); the figures print which setting ran.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time
import tracemalloc
from pathlib import Path

import numpy as np

from glider_adcp_nav.estimators import baselines, skill
from glider_adcp_nav.estimators.mission import navigate_records
from glider_adcp_nav.estimators.sliding_window import SlidingWindowConfig, SlidingWindowEstimator
from glider_adcp_nav.estimators.statespace import (
    StateSpaceConfig,
    solve_state_space,
    state_space_system,
)
from glider_adcp_nav.simulation import SCENARIO_NAMES, iter_mission, load_scenario, simulate_dive

ADD = {"ensembles": "add_ensemble", "depths": "add_depth", "attitudes": "add_attitude",
       "ttw": "add_ttw", "gps_fixes": "add_gps_fix"}


def pct(values, q):
    return float(np.percentile(np.asarray(values) * 1e3, q))


def estimator_memory(snapshot) -> int:
    stats = snapshot.filter_traces([tracemalloc.Filter(True, "*glider_adcp_nav/estimators/*")])
    return sum(s.size for s in stats.statistics("filename"))


def run_window(scenario_name: str, n_dives: int, trace: bool):
    scenario = load_scenario(scenario_name)
    if trace:
        tracemalloc.start()
    est = SlidingWindowEstimator(SlidingWindowConfig())
    updates, adds, rejected = [], [], 0
    mem_after_first = None
    for k, dive in enumerate(iter_mission(scenario, n_dives, seed=1)):
        if k:
            est.reset_dive()
        for _t, stream, sample in dive.record.iter_samples():
            method = getattr(est, ADD[stream])
            start = time.perf_counter()
            ok = method(sample)
            if stream == "ensembles":
                est.estimate()
                updates.append(time.perf_counter() - start)
            else:
                adds.append(time.perf_counter() - start)
            rejected += not ok
        if trace and k == 0:
            mem_after_first = estimator_memory(tracemalloc.take_snapshot())
    mem_end = None
    if trace:
        mem_end = estimator_memory(tracemalloc.take_snapshot())
        tracemalloc.stop()
    return est, updates, adds, rejected, mem_after_first, mem_end


def median_time(func, repeat=5):
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def dense_solve(record):
    system = state_space_system(record)
    a = system.design
    normal = (a.conj().T @ a).toarray()
    rhs = a.conj().T @ system.data
    start = time.perf_counter()
    low = np.linalg.cholesky(normal)
    y = np.linalg.solve(low, rhs)
    np.linalg.solve(low.conj().T, y)
    return time.perf_counter() - start, normal.shape[0]


def coverage(scenario_name: str, n: int, steady: bool, anomaly: bool):
    """Coverage of the 95 % intervals (estimators.skill: the submerged track in the
    solution's datum, the profile against the mean of the true descent/ascent currents).
    `steady`: the scenario's current made constant in time; `anomaly`: the default
    current anomaly (else sigma_b = 0, the model without it)."""
    scenario = load_scenario(scenario_name)
    if steady:
        scenario = scenario.replace(oscillation_amplitude_m_s=0.0,
                                    slow_variation_amplitude_m_s=0.0)
    config = StateSpaceConfig() if anomaly else StateSpaceConfig(current_anomaly_std_m_s=0.0)
    prof_z, pos_z, prof_rmse, pos_rmse = [], [], [], []
    for seed in range(n):
        sim = simulate_dive(scenario, seed=1000 + seed)
        sol = solve_state_space(sim.record, config)
        lat, lon = sol.datum_latitude_deg, sol.datum_longitude_deg
        prof_z.append(skill.profile_z_scores(sol.profiles, sim.truth))
        pos_z.append(skill.position_z_scores(sol.track, sim.truth, lat, lon))
        prof_rmse.append(skill.profile_rmse(sol.profiles, sim.truth))
        pos_rmse.append(skill.position_rmse(sol.track, sim.truth, lat, lon))
    print(f"{scenario_name:16s} {'steady' if steady else 'as is':7s} "
          f"{config.current_anomaly_std_m_s:5.3f} {n:5d} "
          f"{skill.coverage(np.concatenate(prof_z)):8.1%} "
          f"{skill.coverage(np.concatenate(pos_z)):8.1%} {np.mean(prof_rmse):9.4f} "
          f"{np.mean(pos_rmse):8.1f}")


def surfacing_z_scores(records, config: SlidingWindowConfig) -> np.ndarray:
    """East and north z-scores of the window's surfacing error at each post-dive fix
    (`mission.surfacing_z`)."""
    return np.array([x for d in navigate_records(records, config)
                     for x in d.get("surfacing_z") or ()])


def surfacing_table(scenario_name: str, n: int):
    records = [d.record for d in iter_mission(load_scenario(scenario_name), n, seed=1)]
    for config in (SlidingWindowConfig(), SlidingWindowConfig(current_anomaly_std_m_s=0.0)):
        z = surfacing_z_scores(records, config)
        print(f"window surfacing, {scenario_name} mission of {n} dives, sigma_b "
              f"{config.current_anomaly_std_m_s:.3f} m/s: error within 1.96 sigma "
              f"{skill.coverage(z):.1%} ({z.size} components), rms z "
              f"{float(np.sqrt(np.mean(z ** 2))):.2f}")


MISSION_SCENARIOS = ("paper_like", "realtime_subset", "strong_shear", "turning", "model_slow",
                     "tidal", "real_like")
REAL_MISSIONS = ("sg171_ekamsat", "sg265_downward", "sg171_upward")

#: The window settings the missions compare (and the cross validation chooses among):
#: the surface layer w off / on, and the forecast of the level across dives
#: (estimators/forecast.py): persistence and the damped trend (smoothing did worst on
#: the real missions in a first run, 211 m; tidal is the trend on missions shorter than
#: tidal_min_span_h, as all of these are). Each candidate costs 10 navigate runs of a
#: mission (~4 min on one core); add candidates here.
CANDIDATES = {
    "no surface layer": {"surface_layer_std_m_s": 0.0, "forecast_model": "none"},
    "surface layer, no forecast": {"forecast_model": "none"},
    "forecast persistence": {"forecast_model": "persistence"},
    "forecast trend 0.5": {"forecast_model": "trend", "forecast_trend_damping": 0.5},
    "forecast trend 1.0": {"forecast_model": "trend", "forecast_trend_damping": 1.0},
    # the profile as solved until the history spans a day: on 3-dive missions, "no forecast"
    "forecast tidal": {"forecast_model": "tidal"},
}


def mission_records(n_dives: int, seeds=(1, 2)) -> dict:
    """{name: records}: N-dive simulated missions (`seeds`) of MISSION_SCENARIOS and the
    shared real missions (GLIDER_ADCP_NAV_SEAGLIDER_DATA or ../shared/data/seaglider)."""
    from glider_adcp_nav.io.load import load_dives
    from glider_adcp_nav.simulation import simulate_mission

    missions = {f"{name}/{seed}": [d.record for d in simulate_mission(load_scenario(name),
                                                                      n_dives, seed)]
                for name in MISSION_SCENARIOS for seed in seeds}
    root = Path(os.environ.get("GLIDER_ADCP_NAV_SEAGLIDER_DATA",
                               Path(__file__).resolve().parents[1] / "../shared/data/seaglider"))
    for folder in REAL_MISSIONS:
        files = sorted((root / folder).glob("p*.nc"))
        if files:
            missions[folder] = load_dives(files)
    return missions


def navigate_mission(args):
    """navigate_records of one (mission, candidate) (each dive's summary has its
    surfacing z-scores, module docstring 5); kept in `cache` (a directory or
    None) under the mission, candidate and dive count, so an interrupted run resumes."""
    import json

    records, changes, cache, key = args
    path = None if cache is None else Path(cache) / f"{key}.json"
    if path is not None and path.exists():
        return json.loads(path.read_text())
    out = navigate_records(records, SlidingWindowConfig(**changes))
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(out, default=float))
    return out


def _later(dives):
    return [d for d in dives if d["dive"] > 0 and d["surfacing_error_m"] is not None
            and d["dr_previous_dac_error_m"] is not None]


def _score(dives) -> float:
    """The cross-validation criterion: median of window / previous-DAC error over the
    later dives (scale-free, so that no mission's size dominates)."""
    later = _later(dives)
    return float(np.median([d["surfacing_error_m"] / d["dr_previous_dac_error_m"]
                            for d in later])) if later else math.nan


#: Hours into a mission after which --missions also reports the later dives alone.
AFTER_A_DAY_H = 26.0


def _report(label: str, dives) -> None:
    from glider_adcp_nav.estimators.mission import ERROR_KEYS, METHODS, mission_summary

    summary = mission_summary(dives)
    later = _later(dives)
    best = min((summary[m]["median_m"] for m in METHODS[1:]
                if summary[m]["median_m"] is not None), default=math.nan)
    zs = np.array([x for d in later for x in d.get("surfacing_z") or ()])
    worst = max((d["surfacing_error_m"] / d["dr_previous_dac_error_m"] for d in later),
                default=math.nan)
    print(f"  {label}: {summary['n_dives']} later dives, median (m) " + ", ".join(
        f"{m} {summary[m]['median_m']:.0f}" for m in METHODS) +
        f"; window / best baseline {summary['window']['median_m'] / best:.2f}, "
        f"window / previous DAC {_score(dives):.2f} (median of ratios), worst dive "
        f"{worst:.2f}x previous DAC; 95 % interval coverage "
        f"{skill.coverage(zs) if zs.size else math.nan:.0%} ({zs.size} components)")
    # where a tidal forecast has a day of history to work from
    after = [d for d in later if d.get("hours_into_mission", 0.0) > AFTER_A_DAY_H]
    if after:
        print(f"    after the first {AFTER_A_DAY_H:g} h of their missions: {len(after)} later "
              f"dives, window / previous DAC {_score(after):.2f} (median of ratios), "
              "median (m) " + ", ".join(
                  f"{m} {np.median([d[ERROR_KEYS[m]] for d in after]):.0f}"
                  for m in ("window", "previous_dac")))


def mission_statistics(n_dives: int, seeds=(1, 2)) -> None:
    """Per mission (real and simulated): the ADCP near-cell TTW ratio, the dive-to-dive
    change of the submerged current and the surface drift against the dive's submerged
    current (baselines.dive_currents with the dive's own ratio), medians over dives."""
    print("mission             near-cell ratio  submerged-current change  drift - submerged"
          "  (medians)")
    for name, records in mission_records(n_dives, seeds).items():
        ratios, currents = [], []
        for r in records:
            ratios.append(baselines.near_cell_ttw_ratio(r))
            try:
                currents.append(baselines.dive_currents(r, ratios[-1]))
            except Exception:  # noqa: BLE001  (a dive without both fixes: skipped)
                continue
        sub = np.array([c.submerged_current for c in currents])
        drift = np.array([c.surface_drift for c in currents])
        change = np.abs(np.diff(sub[np.isfinite(sub)]))
        gap = np.abs(drift - sub)
        gap = gap[np.isfinite(gap)]
        print(f"{name:18s} {np.median(ratios):10.2f} ({min(ratios):.2f}-{max(ratios):.2f})"
              f" {np.median(change) if change.size else math.nan:14.3f} m/s"
              f" {np.median(gap) if gap.size else math.nan:17.3f} m/s")


def missions_table(n_dives: int, jobs: int = 1, seeds=(1, 2), cache=None, candidates=None):
    """Every candidate (of `candidates`, default all) on every mission, the per-dive tables
    of the default window, and the leave-one-mission-out choice among the candidates with
    its held-out figures."""
    from concurrent.futures import ProcessPoolExecutor

    from glider_adcp_nav.cli.navigate import format_table
    from glider_adcp_nav.estimators.mission import mission_summary

    missions = mission_records(n_dives, seeds)
    chosen = {c: CANDIDATES[c] for c in (candidates or CANDIDATES)}
    tasks = [(m, c) for c in chosen for m in missions]
    key = lambda m, c: f"{m.replace('/', '_')}-{c.replace(' ', '_').replace(',', '')}-{n_dives}"  # noqa: E731
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        outs = pool.map(navigate_mission, [(missions[m], CANDIDATES[c], cache, key(m, c))
                                           for m, c in tasks])
        results = {}
        for (m, c), out in zip(tasks, outs):
            results.setdefault(c, {})[m] = out
    default = SlidingWindowConfig()
    default_label = next((c for c, ch in chosen.items()
                          if SlidingWindowConfig(**ch) == default), None)
    for c, per_mission in results.items():
        print(f"candidate '{c}'{' (the default)' if c == default_label else ''}:")
        for kind, names in (("real", [n for n in per_mission if "/" not in n]),
                            ("simulated", [n for n in per_mission if "/" in n])):
            _report(kind, [d for n in names for d in per_mission[n]])
    if default_label is not None:
        print(f"per-dive surfacing errors of the default window ('{default_label}'):")
        for m, dives in results[default_label].items():
            print(f"== {m}")
            print(format_table(dives, mission_summary(dives)))
    print("leave-one-mission-out: for each mission, the candidate with the best "
          "criterion on all the others, judged on the held-out mission")
    held_out = {}
    for m in missions:
        pick = min(chosen, key=lambda c: _score(
            [d for n, dives in results[c].items() if n != m for d in dives]))
        held_out[m] = (pick, results[pick][m])
        print(f"  {m:18s} chose '{pick}'")
    for kind, names in (("real", [n for n in held_out if "/" not in n]),
                        ("simulated", [n for n in held_out if "/" in n])):
        _report(f"held out, {kind}", [d for n in names for d in held_out[n][1]])


#: The rates of the level's change the reported covariance is tried with (--intervals).
LEVEL_CHANGE_GRID = (0.0, 0.02, 0.03, 0.035, 0.04, 0.05, 0.06)


def _log_score(dives) -> list[float]:
    """Gaussian log density of each later dive's east and north surfacing errors under
    the window's reported std (a proper score: it rewards calibrated and tight)."""
    return [-math.log(sd) - 0.5 * z * z - 0.5 * math.log(2 * math.pi)
            for d in _later(dives) if d.get("surfacing_z")
            for z, sd in zip(d["surfacing_z"], d["surfacing_std_m"])]


def intervals_table(n_dives: int, jobs: int = 1, seeds=(1, 2), cache=None):
    """The level change in the reported covariance (`level_change_prior_m_s_per_sqrt_h`
    over LEVEL_CHANGE_GRID; the estimate does not depend on it): per rate the coverage
    and mean log score of the later dives' surfacing intervals, real and simulated;
    then leave one mission out: each mission judged with the rate of the best mean
    log score over all the other missions' dives."""
    from concurrent.futures import ProcessPoolExecutor

    missions = mission_records(n_dives, seeds)
    tasks = [(m, r) for r in LEVEL_CHANGE_GRID for m in missions]
    key = lambda m, r: f"{m.replace('/', '_')}-level{r:g}-{n_dives}"  # noqa: E731
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        outs = pool.map(navigate_mission, [
            (missions[m], {"level_change_prior_m_s_per_sqrt_h": r}, cache, key(m, r))
            for m, r in tasks])
        results = {}
        for (m, r), out in zip(tasks, outs):
            results.setdefault(r, {})[m] = out

    def figures(per_mission: dict) -> str:
        parts = []
        for kind, real in (("real", True), ("simulated", False)):
            dives = [d for n, ds in per_mission.items() if ("/" not in n) == real for d in ds]
            zs = np.array([z for d in _later(dives) for z in d.get("surfacing_z") or ()])
            parts.append(f"{kind} {skill.coverage(zs):.0%} of {zs.size}, log score "
                         f"{np.mean(_log_score(dives)):.2f}")
        return "; ".join(parts)

    print("level change rate (m/s/sqrt(h)): 95 % interval coverage and mean log score "
          "of the later dives")
    for r in LEVEL_CHANGE_GRID:
        print(f"  {r:5.3f}: {figures(results[r])}")
    held_out = {}
    for m in missions:
        chosen = max(LEVEL_CHANGE_GRID, key=lambda r: np.mean(
            [x for n, dives in results[r].items() if n != m for x in _log_score(dives)]))
        held_out[m] = results[chosen][m]
        print(f"  {m:18s} chose {chosen:g}")
    print(f"  held out: {figures(held_out)}")


def _oracle_navigate(args):
    """navigate_records of one simulated mission with the hand-over's profile as made
    ("as made"), or replaced by the true profile (mean of descent and ascent, on the
    handed-over bins) of the dive just finished ("previous truth") or of the dive to
    come ("next truth"); each later dive's surfacing error and previous-DAC error (m)."""
    import dataclasses

    from glider_adcp_nav.estimators import mission
    from glider_adcp_nav.simulation import simulate_mission
    from glider_adcp_nav.types import CurrentProfile

    name, seed, n_dives, which = args
    dives = simulate_mission(load_scenario(name), n_dives, seed)
    records = [d.record for d in dives]
    made = mission.solve_post_dive

    def solve(record, end_fix, *rest, **options):
        result = made(record, end_fix, *rest, **options)
        k = next(i for i, r in enumerate(records) if r.post_dive_fix is not None
                 and r.post_dive_fix.time_s == end_fix.time_s)
        k += 0 if which == "previous truth" else 1
        if which == "as made" or k >= len(dives):
            return result
        prior = result.handover.profile
        east, north = skill.true_profile(dives[k].truth, "combined", prior.depth_m)
        ok = np.isfinite(prior.velocity_east_m_s) & np.isfinite(east)
        std = np.where(ok, 0.003, np.nan)
        true = CurrentProfile(prior.time_s, prior.depth_m, np.where(ok, east, np.nan),
                              np.where(ok, north, np.nan), std, std,
                              prior.observation_count, label="prior")
        return dataclasses.replace(result, handover=dataclasses.replace(
            result.handover, profile=true))

    mission.solve_post_dive = solve
    try:
        out = navigate_records(records, SlidingWindowConfig())
    finally:
        mission.solve_post_dive = made
    return [(d["surfacing_error_m"], d["dr_previous_dac_error_m"]) for d in out[1:]]


def oracle_table(n_dives: int, jobs: int = 1, seeds=(1,)):
    """How much of the window's later-dive error is the current's change between dives:
    the hand-over's profile as made, against the true profile of the dive just finished
    (a perfect post-dive estimate, persisted) and of the dive to come (the change known)."""
    from concurrent.futures import ProcessPoolExecutor

    kinds = ("as made", "previous truth", "next truth")
    tasks = [(name, seed, n_dives, which) for name in MISSION_SCENARIOS for seed in seeds
             for which in kinds]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        results = dict(zip(tasks, pool.map(_oracle_navigate, tasks)))
    print("later-dive window surfacing error, median (m) / median of window / previous DAC")
    print(f"{'scenario':18s}" + "".join(f"{k:>22s}" for k in kinds))
    pooled = {k: [] for k in kinds}
    for name in MISSION_SCENARIOS:
        cells = []
        for which in kinds:
            rows = [r for seed in seeds for r in results[(name, seed, n_dives, which)]]
            pooled[which] += rows
            cells.append(f"{np.median([w for w, _ in rows]):9.0f} m / "
                         f"{np.median([w / b for w, b in rows]):5.2f}")
        print(f"{name:18s}" + "".join(f"{c:>22s}" for c in cells))
    print(f"{'all':18s}" + "".join(
        f"{np.median([w for w, _ in pooled[k]]):9.0f} m / "
        f"{np.median([w / b for w, b in pooled[k]]):5.2f}".rjust(22) for k in kinds))


def skill_table(n: int):
    """Per scenario (default currents, time-varying where the scenario says so): mean
    profile/position RMSE of the state-space solution and of the two dead-reckoning
    baselines over n seeded dives."""
    print("scenario           profile RMSE  position RMSE  DR model-only  DR + DAC   scale")
    for name in SCENARIO_NAMES:
        rows = []
        for seed in range(n):
            sim = simulate_dive(load_scenario(name), seed=2000 + seed)
            sol = solve_state_space(sim.record)
            lat, lon = sol.datum_latitude_deg, sol.datum_longitude_deg
            dac = baselines.dive_averaged_current(sim.record)
            rows.append((skill.profile_rmse(sol.profiles, sim.truth),
                         skill.position_rmse(sol.track, sim.truth, lat, lon),
                         skill.position_rmse(baselines.dead_reckon_model_only(sim.record),
                                             sim.truth, lat, lon),
                         skill.position_rmse(baselines.dead_reckon_with_dac(sim.record, *dac),
                                             sim.truth, lat, lon),
                         sol.ttw_scale / sim.truth.ttw_scale))
        m = np.mean(rows, axis=0)
        print(f"{name:18s} {m[0]:8.3f} m/s {m[1]:10.0f} m {m[2]:12.0f} m {m[3]:9.0f} m "
              f"{m[4]:7.3f} (est/true)")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dives", type=int, default=40)
    parser.add_argument("--scenario", default="realtime_subset")
    parser.add_argument("--no-dense", action="store_true")
    parser.add_argument("--calibration", type=int, default=0, metavar="N")
    parser.add_argument("--skill", type=int, default=0, metavar="N")
    parser.add_argument("--surfacing", type=int, default=0, metavar="N")
    parser.add_argument("--missions", type=int, default=0, metavar="N")
    parser.add_argument("--jobs", type=int, default=1,
                        help="processes for --missions (default 1)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2],
                        help="simulation seeds of --missions (default 1 2)")
    parser.add_argument("--statistics", type=int, default=0, metavar="N",
                        help="mission statistics (real vs simulated) over N-dive missions")
    parser.add_argument("--intervals", type=int, default=0, metavar="N",
                        help="the level change in the reported covariance over N-dive "
                             "missions, chosen by leave-one-mission-out log score")
    parser.add_argument("--oracle", type=int, default=0, metavar="N",
                        help="N-dive simulated missions with the hand-over's profile as "
                             "made and replaced by the truth of the previous / next dive")
    parser.add_argument("--candidates", nargs="+", choices=sorted(CANDIDATES),
                        metavar="NAME", help="only these CANDIDATES in --missions")
    parser.add_argument("--cache", metavar="DIR",
                        help="keep --missions results here (a rerun reuses them)")
    args = parser.parse_args()
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")

    if args.calibration:
        print("batch 95 % coverage     sigma_b dives  profile position  prof RMSE  pos RMSE")
        print("scenario         current  (m/s)          bins     nodes      (m/s)       (m)")
    for name in ("paper_like", "realtime_subset", "tidal") if args.calibration else ():
        for steady in (False, True):
            for anomaly in (True, False):
                coverage(name, args.calibration, steady, anomaly)
    if args.skill:
        skill_table(args.skill)
    if args.surfacing:
        surfacing_table(args.scenario, args.surfacing)
        return
    if args.statistics:
        mission_statistics(args.statistics, tuple(args.seeds))
        return
    if args.oracle:
        oracle_table(args.oracle, args.jobs, tuple(args.seeds))
        return
    if args.intervals:
        intervals_table(args.intervals, args.jobs, tuple(args.seeds), args.cache)
        return
    if args.missions:
        missions_table(args.missions, args.jobs, tuple(args.seeds), args.cache,
                       args.candidates)
        return

    est, updates, adds, rejected, _, _ = run_window(args.scenario, args.dives, trace=False)
    n = len(updates)
    tenth = max(n // 10, 1)
    e = est.estimate()
    print(f"window: {args.dives} dives of {args.scenario}, {n} ensemble updates, "
          f"{len(adds)} other samples, {rejected} rejected; window {e.n_states} states, "
          f"{est.depth_nodes.size} depth nodes")
    print(f"  update (add_ensemble + estimate) p50 {pct(updates, 50):.2f} ms  "
          f"p99 {pct(updates, 99):.2f} ms  max {pct(updates, 100):.2f} ms  (target p99 <= 5)")
    print(f"  flatness: first 10 % p50 {pct(updates[:tenth], 50):.2f} / p99 "
          f"{pct(updates[:tenth], 99):.2f} ms, last 10 % p50 {pct(updates[-tenth:], 50):.2f}"
          f" / p99 {pct(updates[-tenth:], 99):.2f} ms")
    print(f"  other add_* (depth, attitude, TTW, GPS; a TTW sample makes a time node and "
          f"marginalises the oldest) p50 {pct(adds, 50) * 1e3:.0f} us  "
          f"p99 {pct(adds, 99) * 1e3:.0f} us")
    trace_dives = min(args.dives, 10)
    _, _, _, _, mem_first, mem_end = run_window(args.scenario, trace_dives, trace=True)
    print(f"  Python memory held by the estimator code (tracemalloc, {trace_dives} dives): "
          f"{mem_first / 1e6:.2f} MB after dive 1, {mem_end / 1e6:.2f} MB at the end "
          f"(growth {(mem_end - mem_first) / 1e3:+.1f} kB)")

    for name in ("paper_like", args.scenario):
        record = simulate_dive(load_scenario(name), seed=2).record
        sol = solve_state_space(record)
        t = median_time(lambda: solve_state_space(record))
        tracemalloc.start()
        solve_state_space(record)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        print(f"batch solve_state_space {name}: {len(record.ensembles)} ensembles, "
              f"{int(sol.diagnostics['n_time_nodes'])} time nodes, "
              f"{int(sol.diagnostics['n_depth_nodes'])} depth nodes: median {t * 1e3:.1f} ms "
              f"(target <= 50 ms), peak Python memory {peak / 1e6:.0f} MB")
        if name == args.scenario and not args.no_dense:
            td, size = dense_solve(record)
            print(f"  dense numpy Cholesky of the same {size}-unknown normal matrix "
                  f"(mean only, no variances): {td * 1e3:.0f} ms = {td / t:.0f}x the "
                  f"structured solve with variances")


if __name__ == "__main__":
    main()
