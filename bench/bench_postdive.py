"""Per-dive trust figures of the post-dive estimators on the shared Seaglider dives
(issue #15; docs/seaglider.md, docs/method.md section 13).

    .venv/bin/python bench/bench_postdive.py [--folds 5]   # the per-dive table
    .venv/bin/python bench/bench_postdive.py --shares      # what the i2-ss gap is made of
    .venv/bin/python bench/bench_postdive.py --lomo        # defaults by leave-one-mission-out CV
    .venv/bin/python bench/bench_postdive.py --lomo-legs   # one profile or descent and ascent
    .venv/bin/python bench/bench_postdive.py --lomo-tune   # the same over --tune's grid
    .venv/bin/python bench/bench_postdive.py --heading     # heading reference by evidence
    .venv/bin/python bench/bench_postdive.py --peer        # ours vs the APL-UW defaults
    .venv/bin/python bench/bench_postdive.py --simulator   # RMSE and coverage, 3 seeds
    .venv/bin/python bench/bench_postdive.py --irls        # the state space's IRLS stop rule
    .venv/bin/python bench/bench_postdive.py --unrecorded  # a dive whose ascent is not recorded

The table: inverse2-vs-statespace profile RMS and DAC difference, each estimator's CV
ADCP RMS (total and within-ensemble part) against the noise floors. --shares switches
the differences between the two estimators one at a time on the EKAMSAT dives. --lomo
chooses state-space settings on two missions and scores them on the third. --heading
compares the three heading references by CV and by the surfacing error of the track
solved without the post-dive fix. --peer compares our profiles with the mimic of the
APL-UW code's current defaults, and that with the products stored in the files.
--irls: the state space's Huber IRLS stopped by statespace.IRLS_WEIGHT_TOL (and by 1e-3,
the earlier rule, and 0.05, the inverse's) against the IRLS run to 1e-9: iterations,
seconds and the largest profile and position change in units of the converged std.
Data: $GLIDER_ADCP_NAV_SEAGLIDER_DATA (default ../shared/data/seaglider).
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from glider_adcp_nav.estimators import cross_validation as cv
from glider_adcp_nav.estimators.consistency import consistency
from glider_adcp_nav.estimators.inverse import (
    InverseConfig,
    solve_inverse,
    solve_two_profile_inverse,
)
from glider_adcp_nav.estimators.statespace import StateSpaceConfig, solve_state_space
from glider_adcp_nav.io.seaglider import read_seaglider_dive

ROOT = Path(__file__).resolve().parents[1]


def data_dir() -> Path:
    return Path(os.environ.get("GLIDER_ADCP_NAV_SEAGLIDER_DATA",
                               ROOT.parent / "shared" / "data" / "seaglider"))


def dives(heading_reference: str = "glider"):
    """(mission folder, file name, record) of every shared dive."""
    for f in sorted(data_dir().glob("*/p*.nc")):
        yield f.parent.name, f.name, read_seaglider_dive(
            f, heading_reference=heading_reference).record


def _print_table(header, rows) -> None:
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        _print_table_row(row)


def trust_table(folds: int):
    header = ["dive", "profile RMS i2-ss", "DAC diff", "CV i2", "CV ss", "CV within i2",
              "CV within ss", "within floor", "noise floor", "2nd-diff floor"]
    rows = []
    for _, name, record in dives():
        c = consistency(solve_two_profile_inverse(record), solve_state_space(record),
                        record.submerged_interval_s)
        i2 = cv.cross_validate("inverse2", record, n_folds=folds)
        ss = cv.cross_validate("statespace", record, n_folds=folds)
        rows.append([name, f"{c['consistency_profile_rms_m_s']:.3f}",
                     f"{c['consistency_dac_difference_m_s']:.3f}",
                     f"{i2.rms_m_s:.4f}", f"{ss.rms_m_s:.4f}",
                     f"{i2.within_ensemble_rms_m_s:.4f}", f"{ss.within_ensemble_rms_m_s:.4f}",
                     f"{cv.within_ensemble_floor(record):.4f}",
                     f"{cv.adcp_noise_floor(record):.4f}",
                     f"{cv.second_difference_noise(record):.4f}"])
        if len(rows) == 1:
            _print_table(header, [])
        _print_table_row(rows[-1])


def _print_table_row(row) -> None:
    print("| " + " | ".join(row) + " |", flush=True)


#: --shares starts from the state space as it was before issue #15's choices (plain
#: least squares, q = 1e-2, ADCP sigma 0.025 m/s) and switches each difference from the
#: inverse alone (state space settings towards the inverse's, or the inverse's towards
#: the state space's).
PREVIOUS_STATESPACE = {"robust": False, "acceleration_psd_m2_s3": 1e-2,
                       "adcp_cell_noise_m_s": 0.025}
SHARES = (
    ("state space before #15", {}, {}),
    ("ss Huber loss (as the inverse)", {"robust": True}, {}),
    ("inverse plain LSQ (as the ss)", {}, {"robust": False}),
    ("ss ADCP sigma 0.02 (inverse's)", {"adcp_cell_noise_m_s": 0.02}, {}),
    ("ss TTW sigma 0.02 (inverse's)", {"ttw_model_error_m_s": 0.02}, {}),
    ("ss without b(t) (as the inverse)", {"current_anomaly_std_m_s": 0.0}, {}),
    ("ss surface drift 0.03 (inverse's)", {"surface_drift_noise_m_s": 0.03}, {}),
    ("ss time step 60 s (~inverse's nodes)", {"time_step_s": 60.0}, {}),
    ("ss acceleration psd 1e-3 (stiffer)", {"acceleration_psd_m2_s3": 1e-3}, {}),
    ("ss profile difference 0.01/bin", {"profile_difference_m_s": 0.01}, {}),
    ("ss descent and ascent profiles", {"descent_ascent_profiles": True}, {}),
    ("inverse ocean smoothness 0.02", {}, {"ocean_smoothness_m_s": 0.02}),
    ("inverse glider smoothness 0.2", {}, {"glider_smoothness_m_s": 0.2}),
    ("inverse descent-ascent prior 0.03", {}, {"profile_difference_m_s": 0.03}),
    ("one profile (inverse, not inverse2)", {}, None),
    ("both: the current defaults", None, {}),
    ("current defaults, one profile", None, None),
)


def shares(folds: int, prefix: str = "p17101") -> None:
    """Profile RMS i2-ss and each estimator's CV with one difference switched."""
    recs = [(n, r) for _, n, r in dives() if n.startswith(prefix)]
    header = ["switched"] + [f"{n} RMS / CV i2 / CV ss" for n, _ in recs]
    _print_table(header, [])
    for label, ss_kw, inv_kw in SHARES:
        cells = [label]
        for _, record in recs:
            ss_cfg = StateSpaceConfig() if ss_kw is None else StateSpaceConfig(
                **{**PREVIOUS_STATESPACE, "descent_ascent_profiles": False, **ss_kw})
            if inv_kw is None:
                inv, method, inv_cfg = solve_inverse(record), "inverse", InverseConfig()
            else:
                inv_cfg = InverseConfig().replace(**inv_kw)
                inv, method = solve_two_profile_inverse(record, inv_cfg), "inverse2"
            c = consistency(inv, solve_state_space(record, ss_cfg),
                            record.submerged_interval_s)
            cells.append(f"{c['consistency_profile_rms_m_s']:.3f} / "
                         f"{cv.cv_adcp_rms(method, record, inv_cfg, folds):.4f} / "
                         f"{cv.cv_adcp_rms('statespace', record, ss_cfg, folds):.4f}")
        _print_table_row(cells)


#: --lomo: the state-space candidates (loss x process noise x ADCP sigma).
LOMO_GRID = {"robust": (False, True), "acceleration_psd_m2_s3": (1e-2, 3e-3, 1e-3, 3e-4),
             "adcp_cell_noise_m_s": (0.025, 0.02)}


def lomo(folds: int, method: str = "statespace", grid=None, previous=None) -> None:
    """Each candidate's CV per dive; per held-out mission the candidate with the lowest
    CV (root sum of squares over the dives) on the other two, and the held-out mission's
    CV with it, with `previous` (default: the settings before #15) and with the current
    defaults. `grid` defaults to LOMO_GRID (state space)."""
    grid = LOMO_GRID if grid is None else grid
    previous = PREVIOUS_STATESPACE if previous is None else previous
    default = StateSpaceConfig() if method == "statespace" else InverseConfig()
    names = list(grid)
    candidates = [dict(zip(names, v)) for v in itertools.product(*grid.values())]
    candidates.append({n: getattr(default, n) for n in names})  # the current defaults
    before = candidates.index(previous)
    sq: dict[str, np.ndarray] = {}
    for mission, name, record in dives():
        values = np.array([cv.cv_adcp_rms(method, record, default.replace(**kw), folds)
                           for kw in candidates])
        sq[mission] = sq.get(mission, 0.0) + values ** 2
        print(f"{name}: " + " ".join(f"{v:.4f}" for v in values), flush=True)
    print("candidates (columns above): " + "; ".join(
        f"{i} {kw}" for i, kw in enumerate(candidates[:-1])) + f"; {len(candidates) - 1} "
        "the current defaults")
    for held in sq:
        rest = sum(sq[m] for m in sq if m != held)[:-1]
        best = int(np.argmin(rest))
        print(f"held out {held}: chosen {candidates[best]}; held-out CV "
              f"{math.sqrt(sq[held][best]):.4f}, {candidates[before]} "
              f"{math.sqrt(sq[held][before]):.4f}, current defaults "
              f"{math.sqrt(sq[held][-1]):.4f}")


def lomo_tune(folds: int) -> None:
    """LOMO over `cross_validation.TUNE_GRID` for inverse2 and the state space: how the
    defaults of the settings --tune adjusts compare with the missions' own choice."""
    for method in ("inverse2", "statespace"):
        print(f"\n{method}")
        grid = cv.TUNE_GRID[method]
        default = StateSpaceConfig() if method == "statespace" else InverseConfig()
        lomo(folds, method, grid, {n: getattr(default, n) for n in grid})


def lomo_legs(folds: int) -> None:
    """LOMO of the state space with one profile against descent and ascent profiles
    (`descent_ascent_profiles`), and each one's per-leg profile RMSE on the simulator."""
    from glider_adcp_nav.estimators import skill
    from glider_adcp_nav.simulation import load_scenario, simulate_dive

    lomo(folds, "statespace", {"descent_ascent_profiles": (False, True)},
         {"descent_ascent_profiles": False})
    print("\nsimulator, per-leg profile RMSE (m/s; one profile scored against each leg's "
          "truth), seeds 1-3:")
    for scenario in ("paper_like", "strong_shear", "turning", "tidal", "realtime_subset",
                     "leg_model_error"):
        sims = [simulate_dive(load_scenario(scenario), seed) for seed in (1, 2, 3)]
        cells = [scenario]
        for name, solve in (("inverse2", solve_two_profile_inverse),
                            ("one", lambda r: solve_state_space(r, StateSpaceConfig(
                                descent_ascent_profiles=False))),
                            ("legs", solve_state_space)):
            rmse = [skill.profile_rmse(_as_legs(solve(sim.record).profiles), sim.truth)
                    for sim in sims]
            cells.append(f"{name} {np.mean(rmse):.4f}")
        print("  ".join(cells), flush=True)


def _as_legs(profiles):
    """A one-profile solution's profile as both legs (scored against each leg's truth)."""
    if len(profiles) == 2:
        return profiles
    p = profiles[0]
    return (replace(p, label="descent"), replace(p, label="ascent"))


def surfacing_error_m(record, solve) -> float:
    """Distance (m) at the post-dive fix between it and the track solved without it
    (nor any later fix): the level then comes from the pre-dive surface drift."""
    from dataclasses import replace

    post = record.post_dive_fix
    if post is None:
        return math.nan
    cut = replace(record, gps_fixes=tuple(f for f in record.gps_fixes
                                          if f.time_s < post.time_s))
    sol = solve(cut)
    tr = sol.track
    from glider_adcp_nav.geodesy import LocalTangentPlane
    plane = LocalTangentPlane(sol.datum_latitude_deg, sol.datum_longitude_deg)
    e, n = plane.to_enu(post.latitude_deg, post.longitude_deg)
    pe = np.interp(post.time_s, tr.time_s, tr.east_m)
    pn = np.interp(post.time_s, tr.time_s, tr.north_m)
    return float(math.hypot(pe - e, pn - n))


def heading(folds: int) -> None:
    refs = ("glider", "adcp", "file")
    per = {r: {n: rec for _, n, rec in dives(r)} for r in refs}
    header = ["dive"] + [f"CV i2 {r}" for r in refs] + [f"surfacing error m {r}"
                                                         for r in refs]
    _print_table(header, [])
    for name in per["glider"]:
        row = [name]
        row += [f"{cv.cv_adcp_rms('inverse2', per[r][name], n_folds=folds):.4f}"
                for r in refs]
        row += [f"{surfacing_error_m(per[r][name], solve_two_profile_inverse):.0f}"
                for r in refs]
        _print_table_row(row)


def _leg_rms(a, b, label) -> str:
    """RMS |a - b| (m/s) of two solutions' `label` profiles on a shared depth grid."""
    pa, pb = a.profile(label), b.profile(label)
    n = min(pa.depth_m.size, pb.depth_m.size)
    d = (pa.velocity_east_m_s[:n] - pb.velocity_east_m_s[:n]) \
        + 1j * (pa.velocity_north_m_s[:n] - pb.velocity_north_m_s[:n])
    d = d[np.isfinite(d)]
    return f"{math.sqrt(np.mean(np.abs(d) ** 2)):.3f}" if d.size else "-"


def peer(_folds: int) -> None:
    """Per dive and leg: our defaults against the mimic of the APL-UW code's current
    defaults (`io.apl_uw`), and the mimic against the products stored in the file."""
    from glider_adcp_nav.io.apl_uw import (
        apl_uw_inverse_config,
        profile_rms_difference,
        read_like_apl_uw,
    )

    header = ["dive", "ours - mimic descent", "ours - mimic ascent",
              "mimic - stored descent", "mimic - stored ascent"]
    _print_table(header, [])
    for f in sorted(data_dir().glob("*/p*.nc")):
        ours = solve_two_profile_inverse(read_seaglider_dive(f).record)
        like = read_like_apl_uw(f)
        mimic = solve_two_profile_inverse(like.record, apl_uw_inverse_config(like.record))
        row = [f.name] + [_leg_rms(ours, mimic, leg) for leg in ("descent", "ascent")]
        for leg in ("descent", "ascent"):
            rms, n = (profile_rms_difference(mimic.profile(leg), like.reference, leg)
                      if like.reference is not None else (math.nan, 0))
            row.append(f"{rms:.3f} ({n})" if n else "-")
        _print_table_row(row)


def simulator(_folds: int) -> None:
    """Profile RMSE and 95 % coverage (profile, position) of inverse2 and the state space
    with their defaults, mean over seeds 1-3 (the issue's targets)."""
    from glider_adcp_nav.estimators import skill
    from glider_adcp_nav.simulation import load_scenario, simulate_dive

    header = ["scenario", "method", "profile RMSE m/s", "profile cov.", "position cov."]
    _print_table(header, [])
    for scenario in ("paper_like", "leg_model_error", "model_slow"):
        sims = [simulate_dive(load_scenario(scenario), seed) for seed in (1, 2, 3)]
        for name, solve in (("inverse2", solve_two_profile_inverse),
                            ("statespace", solve_state_space)):
            s = [skill.solution_skill(solve(sim.record), sim.truth) for sim in sims]
            mean = lambda k: np.mean([x[k] for x in s])  # noqa: E731
            _print_table_row([scenario, name, f"{mean('profile_rmse_m_s'):.4f}",
                              f"{mean('profile_coverage_95'):.3f}",
                              f"{mean('position_coverage_95'):.3f}"])


def irls(_folds: int) -> None:
    """The state space's IRLS stop rules against the converged IRLS, per dive."""
    from glider_adcp_nav.estimators import statespace

    default_tol = statespace.IRLS_WEIGHT_TOL
    rules = ((f"tol {default_tol:g}", default_tol, 10), ("tol 0.001", 1e-3, 10),
             ("tol 0.05", 0.05, 10), ("converged", 1e-9, 1000))
    header = ["dive"] + [f"{label} {what}" for label, _, _ in rules[:-1]
                         for what in ("its", "s", "profile/std", "position/std")] \
        + ["converged its", "converged s"]
    _print_table(header, [])
    try:
        for _, name, record in dives():
            runs = []
            for _, tol, max_its in rules:
                statespace.IRLS_WEIGHT_TOL = tol
                s = solve_state_space(record, StateSpaceConfig(robust_max_iterations=max_its))
                runs.append(s)
            ref = runs[-1]
            p0, t0 = ref.profiles[0], ref.track
            row = [name]
            for s in runs[:-1]:
                p, t = s.profiles[0], s.track
                dp = np.hypot(p.velocity_east_m_s - p0.velocity_east_m_s,
                              p.velocity_north_m_s - p0.velocity_north_m_s) / p0.std_east_m_s
                dx = np.hypot(t.east_m - t0.east_m, t.north_m - t0.north_m) / t0.east_std_m
                row += [f"{s.diagnostics['robust_iterations']:.0f}", f"{s.solve_seconds:.2f}",
                        f"{np.nanmax(dp):.3f}", f"{np.nanmax(dx):.3f}"]
            _print_table_row(row + [f"{ref.diagnostics['robust_iterations']:.0f}",
                                    f"{ref.solve_seconds:.2f}"])
    finally:
        statespace.IRLS_WEIGHT_TOL = default_tol


#: The modes (--name: what it prints); no mode: the per-dive trust table.
def unrecorded(_folds: int) -> None:
    """Simulated dives cut at the bottom (a file that ends there, as p2650001's does; the
    post-dive fix kept): the descent profile's RMSE, 95 % coverage and z RMS with the
    unrecorded ascent modelled (its mean TTW unknown to a glider's speed; docs/method.md
    section 2) and as the estimators took it before (the span's nodes as any other:
    surface drift with the water at the last depth in the inverse, a flight-model gap
    of 0.3 m/s per node in the state space), 3 scenarios x seeds 1-3; and the real one,
    p2650001: inverse2 vs state space and each one's estimated DAC."""
    import dataclasses

    from glider_adcp_nav.dive import DiveRecord
    from glider_adcp_nav.estimators import skill
    from glider_adcp_nav.simulation import load_scenario, simulate_dive

    def cut(record):
        kept = lambda xs: tuple(x for x in xs if x.time_s <= record.bottom_time_s)  # noqa: E731
        return dataclasses.replace(record, depths=kept(record.depths), ttw=kept(record.ttw),
                                   ensembles=kept(record.ensembles),
                                   attitudes=kept(record.attitudes))

    sims = [simulate_dive(load_scenario(name), seed)
            for name in ("realtime_subset", "paper_like", "real_like") for seed in (1, 2, 3)]
    cuts = [cut(sim.record) for sim in sims]
    real = read_seaglider_dive(data_dir() / "sg265_downward" / "p2650001.nc").record
    modelled = DiveRecord.unrecorded_spans
    _print_table(["model of the span", "method", "profile RMSE m/s", "coverage", "z RMS",
                  "p2650001 i2-ss m/s", "p2650001 DAC m/s"], [])
    try:
        for label in ("mean TTW unknown (now)", "as any other node (before)"):
            if label.endswith("(before)"):
                DiveRecord.unrecorded_spans = property(lambda self: ())
            i2, ss = solve_two_profile_inverse(real), solve_state_space(real)
            c = consistency(i2, ss, real.submerged_interval_s)
            for name, solve in (("inverse2", solve_two_profile_inverse),
                                ("statespace", solve_state_space)):
                z, err = [], []
                for sim, record in zip(sims, cuts):
                    profile = solve(record).profiles[0]
                    z.append(skill.profile_z_scores(profile, sim.truth))
                    err.append(skill.profile_errors(profile, sim.truth)[0])
                z, err = np.concatenate(z), np.concatenate(err)
                dac = complex(c[f"estimated_dac_east_m_s_{name}"],
                              c[f"estimated_dac_north_m_s_{name}"])
                _print_table_row([label, name, f"{np.sqrt(np.mean(abs(err) ** 2)):.3f}",
                                  f"{skill.coverage(z):.2f}", f"{np.sqrt(np.mean(z ** 2)):.2f}",
                                  f"{c['consistency_profile_rms_m_s']:.3f}",
                                  f"{dac.real:+.3f} {dac.imag:+.3f}i"])
    finally:
        DiveRecord.unrecorded_spans = modelled


MODES = {"shares": shares, "lomo": lomo, "heading": heading, "peer": peer,
         "simulator": simulator, "lomo-tune": lomo_tune, "irls": irls,
         "lomo-legs": lomo_legs, "unrecorded": unrecorded}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--folds", type=int, default=5)
    mode = parser.add_mutually_exclusive_group()
    for name in MODES:
        mode.add_argument("--" + name, action="store_true")
    args = parser.parse_args()
    chosen = [run for name, run in MODES.items() if getattr(args, name.replace("-", "_"))]
    (chosen[0] if chosen else trust_table)(args.folds)


if __name__ == "__main__":
    main()
