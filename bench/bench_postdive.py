"""Per-dive trust figures of the post-dive estimators on the shared Seaglider dives
(issue #15; docs/seaglider.md): the inverse2-vs-statespace consistency check, the
k-fold CV ADCP RMS over ensembles against the ADCP noise floor, and the per-leg TTW
scales.

    .venv/bin/python bench/bench_postdive.py [--folds 5] [--robust-statespace]

--robust-statespace also shows the check with the state space's Huber loss on (the
inverse's default is on, the state space's off). The data folder is
$GLIDER_ADCP_NAV_SEAGLIDER_DATA (default ../shared/data/seaglider).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from glider_adcp_nav.estimators.consistency import consistency
from glider_adcp_nav.estimators.cross_validation import adcp_noise_floor, cv_adcp_rms
from glider_adcp_nav.estimators.inverse import InverseConfig, solve_two_profile_inverse
from glider_adcp_nav.estimators.statespace import StateSpaceConfig, solve_state_space
from glider_adcp_nav.io.seaglider import read_seaglider_dive

ROOT = Path(__file__).resolve().parents[1]


def data_dir() -> Path:
    return Path(os.environ.get("GLIDER_ADCP_NAV_SEAGLIDER_DATA",
                               ROOT.parent / "shared" / "data" / "seaglider"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--folds", type=int, default=5)
    parser.add_argument("--robust-statespace", action="store_true")
    args = parser.parse_args()
    header = ("| dive | profile RMS i2-ss | DAC diff | "
              + ("RMS i2-ss robust | " if args.robust_statespace else "")
              + "CV i2 | CV ss | noise floor | a descent/ascent (i2 per leg) |")
    print(header)
    print("|" + "---|" * (header.count("|") - 1))
    for f in sorted(data_dir().glob("*/p*.nc")):
        record = read_seaglider_dive(f).record
        i2 = solve_two_profile_inverse(record)
        ss = solve_state_space(record)
        c = consistency(i2, ss, record.submerged_interval_s)
        row = [f.name, f"{c['consistency_profile_rms_m_s']:.3f}",
               f"{c['consistency_dac_difference_m_s']:.3f}"]
        if args.robust_statespace:
            robust = solve_state_space(record, StateSpaceConfig(robust=True))
            row.append(f"{consistency(i2, robust, record.submerged_interval_s)['consistency_profile_rms_m_s']:.3f}")  # noqa: E501
        leg = solve_two_profile_inverse(record, InverseConfig(ttw_scale_per_leg=True))
        row += [f"{cv_adcp_rms('inverse2', record, n_folds=args.folds):.4f}",
                f"{cv_adcp_rms('statespace', record, n_folds=args.folds):.4f}",
                f"{adcp_noise_floor(record):.4f}",
                f"{leg.diagnostics['ttw_scale_descent']:.2f}/"
                f"{leg.diagnostics['ttw_scale_ascent']:.2f}"]
        print("| " + " | ".join(row) + " |", flush=True)


if __name__ == "__main__":
    main()
