"""`glider-adcp-nav process INPUT --method M --output OUT.nc`: post-dive estimate products.

INPUT is one dive: a bag written by ``simulate`` / ``convert`` or a Seaglider ``p*.nc``
file (`glider_adcp_nav.io.load.load_dives`). Methods: ``inverse`` (one profile),
``inverse2`` (descent and ascent profiles), ``statespace`` (joint state-space inversion),
``both`` (inverse2 and statespace with the paper's consistency check: their profile RMS
and DAC difference in the summary and the figure; the statespace product goes to
OUT_statespace.nc beside OUT.nc).
``--config YAML`` holds the estimator's settings, either at the top level or under a
section named ``inverse`` (for inverse and inverse2) or ``statespace``.
Writes OUT.nc (CF-1.8, `glider_adcp_nav.io.products`), optionally the summary JSON
(with ``--truth TRUTH.nc`` also the RMSE and coverage against the truth) and a PNG.
"""

from __future__ import annotations

import math
from pathlib import Path

HELP = "estimate the current profile(s) and track of a dive and write CF netCDF products"

METHODS = ("inverse", "inverse2", "statespace", "both")


def add_arguments(parser) -> None:
    parser.add_argument("input", metavar="INPUT",
                        help="a dive bag (directory or .mcap) or a Seaglider p*.nc file")
    parser.add_argument("--method", choices=METHODS, default="inverse2",
                        help="estimator (default inverse2)")
    parser.add_argument("--output", required=True, metavar="OUT.nc",
                        help="CF-1.8 netCDF product to write")
    parser.add_argument("--summary-json", metavar="FILE", help="write a summary JSON")
    parser.add_argument("--plot", metavar="FILE.png", help="write a figure")
    parser.add_argument("--truth", metavar="TRUTH.nc",
                        help="simulator truth file: adds RMSE and coverage to the summary")
    parser.add_argument("--config", metavar="YAML", help="estimator settings (YAML)")
    parser.add_argument("--cv-folds", type=int, default=5, metavar="K",
                        help="K-fold cross validation over ADCP ensembles: the summary's "
                             "cv_adcp_rms_m_s (and adcp_noise_floor_m_s); 0 = skip "
                             "(default 5)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace existing output files instead of refusing")


def load_config(method: str, path):
    """The estimator config for `method` from a YAML file (or the defaults)."""
    if method == "both":
        return load_config("inverse2", path), load_config("statespace", path)
    if method == "statespace":
        from ..estimators.statespace import StateSpaceConfig as cls
        section = "statespace"
    else:
        from ..estimators.inverse import InverseConfig as cls
        section = "inverse"
    if path is None:
        return cls()
    return cls.from_yaml(path, section, section_required=False)


def solve(method: str, record, config):
    """Run the estimator `method` on a DiveRecord."""
    if method == "inverse":
        from ..estimators.inverse import solve_inverse
        return solve_inverse(record, config)
    if method == "inverse2":
        from ..estimators.inverse import solve_two_profile_inverse
        return solve_two_profile_inverse(record, config)
    from ..estimators.statespace import solve_state_space
    return solve_state_space(record, config)


def statespace_output(path) -> Path:
    """Where ``--method both`` writes the statespace product: OUT_statespace.nc."""
    path = Path(path)
    return path.with_name(f"{path.stem}_statespace{path.suffix or '.nc'}")


def run(args) -> int:
    from ..errors import ConfigError, DataFileError
    from ..estimators.cross_validation import adcp_noise_floor, cv_adcp_rms
    from ..estimators import baselines
    from ..io.load import load_dives
    from ..io.products import (_json_float, solution_summary, write_solution_netcdf,
                               write_summary_json)

    outputs = [Path(p) for p in (args.output, args.summary_json, args.plot) if p]
    if args.method == "both":
        outputs.append(statespace_output(args.output))
    for path in outputs:
        if path.exists() and not args.overwrite:
            raise DataFileError(path, "exists (use --overwrite to replace it)")
    if args.cv_folds < 0 or args.cv_folds == 1:
        raise ConfigError("--cv-folds", f"{args.cv_folds} must be 0 (off) or >= 2")
    config = load_config(args.method, args.config)
    records = load_dives(args.input)
    if len(records) != 1:
        raise DataFileError(args.input, f"holds {len(records)} dives; process takes one")
    record = records[0]
    truth = None
    if args.truth:
        from ..io.truth import read_truth_netcdf
        truth = read_truth_netcdf(args.truth)

    compare, note = None, ""
    if args.method == "both":
        from ..estimators.consistency import consistency

        config, compare_config = config
        solution = solve("inverse2", record, config)
        compare = solve("statespace", record, compare_config)
    else:
        solution = solve(args.method, record, config)
    write_solution_netcdf(solution, args.output, source=str(args.input))
    summary = solution_summary(solution, truth)
    summary["adcp_noise_floor_m_s"] = _json_float(adcp_noise_floor(record))
    if args.cv_folds:
        summary["cv_adcp_rms_m_s"] = _json_float(cv_adcp_rms(
            solution.method, record, config, args.cv_folds))
    if compare is not None:
        write_solution_netcdf(compare, statespace_output(args.output), source=str(args.input))
        summary["statespace"] = solution_summary(compare, truth)
        if args.cv_folds:
            summary["statespace"]["cv_adcp_rms_m_s"] = _json_float(cv_adcp_rms(
                "statespace", record, compare_config, args.cv_folds))
        check = consistency(solution, compare, record.submerged_interval_s)
        summary.update({key: _json_float(v) for key, v in check.items()})
        note = (f"inverse2 vs statespace: profile RMS difference "
                f"{check['consistency_profile_rms_m_s']:.3f} m/s, DAC difference "
                f"{check['consistency_dac_difference_m_s']:.3f} m/s")
    if args.summary_json:
        write_summary_json(summary, args.summary_json)
    if args.plot:
        from ..plotting import plot_solution

        tracks = {"dead reckoning (model TTW)": baselines.dead_reckon_model_only(record)}
        if record.pre_dive_fix is not None and record.post_dive_fix is not None:
            dac = baselines.dive_averaged_current(record)
            tracks["dead reckoning + DAC"] = baselines.dead_reckon_with_dac(record, *dac)
        plot_solution(solution, args.plot, baselines=tracks, truth=truth, compare=compare,
                      note=note)
    line = (f"{solution.method}: {solution.status.value}, {solution.n_ensembles} ensembles, "
            f"{solution.n_observations} cells, TTW scale {solution.ttw_scale:.3f}, ADCP "
            f"residual {solution.adcp_residual_rms_m_s:.4f} m/s, "
            f"{solution.solve_seconds * 1e3:.0f} ms")
    if truth is not None:
        line += (f"; profile RMSE {summary['profile_rmse_m_s']:.4f} m/s, position RMSE "
                 f"{summary['position_rmse_m']:.1f} m")
    print(line)
    if args.cv_folds:
        print(f"CV ADCP RMS ({args.cv_folds}-fold over ensembles) "
                f"{summary['cv_adcp_rms_m_s'] or math.nan:.4f} m/s, ADCP noise floor "
                f"{summary['adcp_noise_floor_m_s'] or math.nan:.4f} m/s")
    if note:
        print(note)
    print(f"wrote {args.output}")
    return 0

