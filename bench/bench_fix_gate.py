"""The surfacing-fix gate (`input_checks.SurfacingPrediction`) across missions: its bound
chosen by leave-one-mission-out, the held-out false rejections and detection sizes.

    .venv/bin/python bench/bench_fix_gate.py                 # 3 real + 7 simulated missions
    .venv/bin/python bench/bench_fix_gate.py --sim-dives 8 --seeds 1 2 3 --offset-m 3000

Each mission's samples go through an `InputGate` in time order (as in both nodes) with
the surfacing bound open; at every first fix after a dive the misfit |fix - prediction|
and the floor it would need, (misfit - 3 sigma) / duration, are recorded. For each
held-out mission the floor `surfacing_current_change_m_s` is `--margin` x the largest
one the other missions need; on the held-out dives it reports the false rejections
(needed > floor), the fixes it catches when moved by `--offset-m` (in 8 directions), and
the offset from which every direction is caught (misfit + allowed distance). The real
missions are $GLIDER_ADCP_NAV_SEAGLIDER_DATA (default ../shared/data/seaglider).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import heapq
import math
import os
from pathlib import Path

import numpy as np

from glider_adcp_nav.geodesy import LocalTangentPlane
from glider_adcp_nav.input_checks import InputCheckConfig, InputGate
from glider_adcp_nav.io.load import load_dives
from glider_adcp_nav.simulation import load_scenario, simulate_mission

ROOT = Path(__file__).resolve().parents[1]
REAL = ("sg171_upward", "sg265_downward", "sg171_ekamsat")
SIMULATED = ("realtime_subset", "real_like", "tidal", "downlooking_shallow", "strong_shear",
             "turning", "model_slow")
OPEN = InputCheckConfig(surfacing_current_change_m_s=1e6, max_depth_mean_current_m_s=1e6)


def data_dir() -> Path:
    return Path(os.environ.get("GLIDER_ADCP_NAV_SEAGLIDER_DATA",
                               ROOT.parent / "shared" / "data" / "seaglider"))


def missions(sim_dives: int, seeds) -> dict:
    """{mission: [records...] per run}: each real folder one run, each simulated
    scenario one run per seed (a scenario is one mission for the cross-validation)."""
    out = {name: [load_dives(sorted((data_dir() / name).glob("p*.nc")))] for name in REAL}
    for name in SIMULATED:
        out["sim:" + name] = [[d.record for d in simulate_mission(load_scenario(name),
                                                                  sim_dives, seed=seed)]
                              for seed in seeds]
    return out


def _keyed(k, record):  # a function, so that each generator keeps its own k
    return ((t, k, i, s, x) for i, (t, s, x) in enumerate(record.iter_samples()))


def samples(records):
    keyed = [_keyed(k, r) for k, r in enumerate(records)]
    for _t, _k, _i, s, x in heapq.merge(*keyed):
        yield s, x


def surfacings(records, gps_std_m: float) -> list[dict]:
    """Per first fix after a dive: misfit m, duration s, 3 sigma m, previous DAC known,
    the prediction's error vector (m, complex ENU) and the reference fix."""
    gate = InputGate(OPEN, gps_std_m)
    out = []
    for stream, sample in samples(records):
        if stream == "gps_fixes" and gate.last_fix is not None and gate.surfacing.dived \
                and sample.time_s > gate.last_fix.time_s:
            ref = gate.last_fix
            sigma = gate.pair_std_m(ref, sample)
            misfit, _, _ = gate.surfacing.misfit_m(OPEN, ref, sample, sigma)
            out.append({"misfit_m": misfit, "duration_s": sample.time_s - ref.time_s,
                        "three_sigma_m": 3 * sigma,
                        "has_dac": gate.surfacing.dive_current_m_s is not None,
                        "gate": _clone(gate), "fix": sample})
        verdict = gate.check(stream, sample)
        if verdict.reason is None:
            gate.accept(stream, sample, verdict)
    return out


def _clone(gate):
    return copy.deepcopy(gate)


def needed_floor(s) -> float:
    return max(s["misfit_m"] - s["three_sigma_m"], 0.0) / s["duration_s"]


def moved(fix, offset_m: float, angle: float):
    plane = LocalTangentPlane(fix.latitude_deg, fix.longitude_deg)
    lat, lon = plane.to_geodetic(offset_m * math.sin(angle), offset_m * math.cos(angle))
    return dataclasses.replace(fix, latitude_deg=float(lat), longitude_deg=float(lon))


def caught(s, config, offset_m: float) -> int:
    """Directions (of 8) in which the fix moved by `offset_m` is rejected."""
    n = 0
    for k in range(8):
        gate = _clone(s["gate"])
        gate.config = config
        bad = moved(s["fix"], offset_m, k * math.pi / 4)
        n += gate.check("gps_fixes", bad).reason is not None
    return n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sim-dives", type=int, default=6)
    ap.add_argument("--margin", type=float, default=1.5,
                    help="floor = margin x the largest floor the training missions need")
    ap.add_argument("--offset-m", type=float, default=3000.0)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 11],
                    help="simulated missions per scenario (one per seed)")
    ap.add_argument("--gps-std-m", type=float, default=0.0,
                    help="fix std override (0: each fix's own)")
    args = ap.parse_args()
    surf = {name: [s for recs in runs for s in surfacings(recs, args.gps_std_m)]
            for name, runs in missions(args.sim_dives, args.seeds).items()}
    print(f"{'mission':<22}{'dives':>6}{'with DAC':>9}{'max needed m/s':>16}"
          f"{'max misfit m':>14}")
    for name, ss in surf.items():
        later = [s for s in ss if s["has_dac"]]
        print(f"{name:<22}{len(ss):>6}{len(later):>9}"
              f"{max((needed_floor(s) for s in later), default=math.nan):>16.3f}"
              f"{max((s['misfit_m'] for s in ss), default=math.nan):>14.0f}")
    print(f"\nleave-one-mission-out (floor = {args.margin} x training max; first dives use "
          f"max_depth_mean_current_m_s = {InputCheckConfig().max_depth_mean_current_m_s})")
    print(f"{'held out':<22}{'floor m/s':>10}{'false rej':>10}"
          f"{f'caught {args.offset_m:.0f} m':>16}{'caught from m (median/max)':>28}")
    totals = [0, 0, 0, 0]
    for held in surf:
        train = [needed_floor(s) for n, ss in surf.items() if n != held
                 for s in ss if s["has_dac"]]
        floor = args.margin * max(train)
        config = InputCheckConfig(surfacing_current_change_m_s=floor)
        ss = surf[held]
        false = sum(caught(s, config, 0.0) > 0 for s in ss)
        hits = sum(caught(s, config, args.offset_m) for s in ss)
        sizes = [s["misfit_m"] + floor * s["duration_s"] + s["three_sigma_m"]
                 for s in ss if s["has_dac"]]
        totals = [totals[0] + false, totals[1] + len(ss), totals[2] + hits,
                  totals[3] + 8 * len(ss)]
        size = (f"{np.median(sizes):.0f} / {np.max(sizes):.0f}" if sizes else "-")
        print(f"{held:<22}{floor:>10.3f}{f'{false}/{len(ss)}':>10}"
              f"{f'{hits}/{8 * len(ss)}':>16}{size:>28}")
    print(f"{'all held out':<22}{'':>10}{f'{totals[0]}/{totals[1]}':>10}"
          f"{f'{totals[2]}/{totals[3]}':>16}")
    all_needed = [needed_floor(s) for ss in surf.values() for s in ss if s["has_dac"]]
    print(f"\nfloor from all missions: {args.margin} x {max(all_needed):.3f} = "
          f"{args.margin * max(all_needed):.3f} m/s (the default: "
          f"{InputCheckConfig().surfacing_current_change_m_s} m/s)")


if __name__ == "__main__":
    main()
