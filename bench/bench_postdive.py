"""Per-dive trust figures of the post-dive estimators on the shared Seaglider dives
(issue #15; docs/seaglider.md, docs/method.md section 13).

    .venv/bin/python bench/bench_postdive.py [--folds 5]   # the per-dive table
    .venv/bin/python bench/bench_postdive.py --shares      # what the i2-ss gap is made of
    .venv/bin/python bench/bench_postdive.py --lomo        # defaults by leave-one-mission-out CV
    .venv/bin/python bench/bench_postdive.py --heading     # heading reference by evidence

The table: inverse2-vs-statespace profile RMS and DAC difference, each estimator's CV
ADCP RMS (total and within-ensemble part) against the noise floors. --shares switches
the differences between the two estimators one at a time on the EKAMSAT dives. --lomo
chooses state-space settings on two missions and scores them on the third. --heading
compares the three heading references by CV and by the surfacing error of the track
solved without the post-dive fix. Data: $GLIDER_ADCP_NAV_SEAGLIDER_DATA (default
../shared/data/seaglider).
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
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
        print("| " + " | ".join(row) + " |", flush=True)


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
        _print_table(header, rows[-1:]) if len(rows) == 1 else _print_table_row(rows[-1])


def _print_table_row(row) -> None:
    print("| " + " | ".join(row) + " |", flush=True)


#: --shares: each difference of the state space from the inverse, switched alone (state
#: space settings towards the inverse's, or the inverse's towards the state space's).
SHARES = (
    ("state space as default", {}, {}),
    ("ss Huber loss (as the inverse)", {"robust": True}, {}),
    ("inverse plain LSQ (as the ss)", {}, {"robust": False}),
    ("ss ADCP sigma 0.02 (inverse's)", {"adcp_cell_noise_m_s": 0.02}, {}),
    ("ss TTW sigma 0.02 (inverse's)", {"ttw_model_error_m_s": 0.02}, {}),
    ("ss without b(t) (as the inverse)", {"current_anomaly_std_m_s": 0.0}, {}),
    ("ss surface drift 0.03 (inverse's)", {"surface_drift_noise_m_s": 0.03}, {}),
    ("ss time step 60 s (~inverse's nodes)", {"time_step_s": 60.0}, {}),
    ("ss acceleration psd 1e-3 (stiffer)", {"acceleration_psd_m2_s3": 1e-3}, {}),
    ("ss profile difference 0.01/bin", {"profile_difference_m_s": 0.01}, {}),
    ("inverse ocean smoothness 0.02", {}, {"ocean_smoothness_m_s": 0.02}),
    ("inverse glider smoothness 0.2", {}, {"glider_smoothness_m_s": 0.2}),
    ("inverse descent-ascent prior 0.03", {}, {"profile_difference_m_s": 0.03}),
    ("one profile (inverse, not inverse2)", {}, None),
)


def shares(folds: int, prefix: str = "p1710") -> None:
    """Profile RMS i2-ss and each estimator's CV with one difference switched."""
    recs = [(n, r) for _, n, r in dives() if n.startswith(prefix)]
    header = ["switched"] + [f"{n} RMS / CV i2 / CV ss" for n, _ in recs]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for label, ss_kw, inv_kw in SHARES:
        cells = [label]
        for _, record in recs:
            ss_cfg = StateSpaceConfig().replace(**ss_kw)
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


#: --lomo: the state-space candidates (robust loss x process noise).
LOMO_GRID = {"robust": (False, True), "acceleration_psd_m2_s3": (1e-2, 3e-3, 1e-3, 3e-4)}


def lomo(folds: int) -> None:
    """Each candidate's CV per dive; per held-out mission the candidate with the lowest
    total CV on the other two, and its CV on the held-out one against the default's."""
    names = list(LOMO_GRID)
    candidates = [dict(zip(names, v)) for v in itertools.product(*LOMO_GRID.values())]
    scores: dict[str, dict[int, float]] = {}
    for mission, name, record in dives():
        for i, kw in enumerate(candidates):
            base = StateSpaceConfig(robust=False, acceleration_psd_m2_s3=1e-2)
            scores.setdefault(mission, {}).setdefault(i, 0.0)
            value = cv.cv_adcp_rms("statespace", record, base.replace(**kw), folds)
            scores[mission][i] += value ** 2
        print(f"{name}: " + "  ".join(f"{i}:{math.sqrt(scores[mission][i]):.4f}"
                                      for i in range(len(candidates))), flush=True)
    print("candidates: " + "; ".join(f"{i} {kw}" for i, kw in enumerate(candidates)))
    for held in scores:
        rest = [m for m in scores if m != held]
        best = min(range(len(candidates)), key=lambda i: sum(scores[m][i] for m in rest))
        print(f"held out {held}: chosen {candidates[best]}; held-out CV (root sum of "
              f"squares over its dives) {math.sqrt(scores[held][best]):.4f} vs "
              f"{math.sqrt(scores[held][0]):.4f} with {candidates[0]}")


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
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for name in per["glider"]:
        row = [name]
        row += [f"{cv.cv_adcp_rms('inverse2', per[r][name], n_folds=folds):.4f}"
                for r in refs]
        row += [f"{surfacing_error_m(per[r][name], solve_two_profile_inverse):.0f}"
                for r in refs]
        _print_table_row(row)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--folds", type=int, default=5)
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--shares", action="store_true")
    mode.add_argument("--lomo", action="store_true")
    mode.add_argument("--heading", action="store_true")
    args = parser.parse_args()
    if args.shares:
        shares(args.folds)
    elif args.lomo:
        lomo(args.folds)
    elif args.heading:
        heading(args.folds)
    else:
        trust_table(args.folds)


if __name__ == "__main__":
    main()
