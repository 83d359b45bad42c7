"""`glider-adcp-nav process INPUT... --output OUT`: post-dive products of a dive or mission.

One dive (a bag, an ``.mcap`` or a Seaglider ``p*.nc``) with ``--output OUT.nc`` writes
that product (optionally ``--summary-json``, ``--plot`` and, with ``--truth``, the RMSE
against the simulator's truth). Several inputs or a mission directory (its ``p*.nc``
files, or its bags) with ``--output DIR`` write per-dive products ``DIR/<stem>_<method>.nc``,
the mission file ``DIR/mission_<method>.nc``, the summary table (printed and
``DIR/mission_<method>.csv``) and with ``--figures`` a PNG per dive and the mission
section (`glider_adcp_nav.batch`). Exit status: 0 every dive done, 1 some dives
failed or have no profile (too few ADCP ensembles: the product holds the dead-reckoned
track and an all-NaN profile; listed), 2 a usage error. ``--config YAML``: the
estimator's settings, at the top level or under ``inverse`` (inverse, inverse2) or
``statespace``.
One dive, ``--consistency`` (method inverse2): also solves the state space and adds the
paper's check to the summary and the figure (inverse2 vs statespace profile RMS and DAC
difference, `estimators.consistency`); ``--cv-folds K``: the K-fold CV ADCP RMS over
ensembles, its ensemble-mean and within-ensemble parts and the ADCP noise floors
(`estimators.cross_validation`). ``--tune`` (one dive or a mission): each dive's
regularisation and TTW sigma chosen by CV (`cross_validation.tune`, ``--cv-folds`` folds
or 5) among `cross_validation.TUNE_GRID`; the choice is in the summary and the product's
settings.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from .reader_options import add_reader_arguments, reader_options, warn_if_ignored

HELP = "estimate current profiles and tracks of a dive or a mission; write CF products"

METHODS = ("inverse", "inverse2", "statespace")
#: Row statuses of a dive that was not processed (no product written by this run).
FAILED = ("failed", "orientation_undecided", "several_dives")


def _has_no_profile(row) -> bool:
    """The dive's product exists but holds no profile (status too_few_ensembles, also
    when it was done before)."""
    return row["status"].rsplit(":", 1)[-1] == "too_few_ensembles"


def _no_profile_note(row) -> str:
    return (f"no profile: {row['input']}: too few ADCP ensembles with data "
            f"({row.get('n_ensembles', '?')}); the product holds the dead-reckoned track")

#: Columns of the printed mission table: (summary key, header, format).
_TABLE = (("input", "dive input", "{}"), ("status", "status", "{}"),
          ("orientation", "ADCP", "{}"), ("n_ensembles", "ens", "{}"),
          ("ttw_scale", "TTW scale", "{:.3f}"), ("adcp_residual_rms_m_s", "resid m/s", "{:.4f}"),
          ("dac_east_m_s", "DAC E m/s", "{:+.3f}"), ("dac_north_m_s", "DAC N m/s", "{:+.3f}"),
          ("rejected_total", "rejected", "{}"))


def add_arguments(parser) -> None:
    parser.add_argument("inputs", nargs="+", metavar="INPUT",
                        help="dive bags (directory or .mcap), Seaglider p*.nc files or a "
                             "mission directory of either")
    parser.add_argument("--method", choices=METHODS, default="inverse2",
                        help="estimator (default inverse2)")
    parser.add_argument("--output", "-o", required=True, metavar="OUT.nc|DIR",
                        help="the product of one dive, or the directory of a mission's")
    parser.add_argument("--summary-json", metavar="FILE", help="one dive: a summary JSON")
    parser.add_argument("--plot", metavar="FILE.png", help="one dive: a figure")
    parser.add_argument("--truth", metavar="TRUTH.nc",
                        help="one dive: simulator truth file, adds RMSE and coverage")
    parser.add_argument("--figures", action="store_true",
                        help="a PNG per dive (one dive: beside its product) and, for a "
                             "mission, the section plot; done dives get theirs from "
                             "their product")
    parser.add_argument("--config", metavar="YAML", help="estimator settings (YAML)")
    parser.add_argument("--consistency", action="store_true",
                        help="one dive, inverse2: also solve the state space; the summary "
                             "and the figure give their profile RMS and DAC difference")
    parser.add_argument("--cv-folds", type=int, default=0, metavar="K",
                        help="one dive: K-fold cross validation over ADCP ensembles "
                             "(cv_adcp_rms_m_s and adcp_noise_floor_m_s in the summary; "
                             "0 = off, the default)")
    parser.add_argument("--tune", action="store_true",
                        help="choose each dive's regularisation and TTW sigma by CV over "
                             "ensembles (--cv-folds K folds, default 5) instead of the "
                             "defaults or --config (docs/method.md section 13)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace existing outputs (mission: redo dives already done)")
    parser.add_argument("--jobs", "-j", type=int, default=1, metavar="N",
                        help="worker processes for a mission (default 1)")
    verbosity = parser.add_mutually_exclusive_group()
    verbosity.add_argument("-v", "--verbose", action="store_true",
                           help="also print each dive's orientation evidence and rejections")
    verbosity.add_argument("-q", "--quiet", action="store_true",
                           help="print only warnings, failures and the output paths")
    add_reader_arguments(parser)


def load_config(method: str, path, shared_only: bool = False):
    """The estimator config for `method` from a --config YAML file (or the defaults):
    its section (``inverse:``, ``statespace:``), else the whole file; `shared_only`:
    without its section, only the top-level keys it has too (the state space of
    --consistency, whose file's top-level keys are inverse2's). Errors name --config,
    the file and the key."""
    from ..config import read_yaml_mapping
    from ..errors import ConfigError, DataFileError

    if method == "statespace":
        from ..estimators.statespace import StateSpaceConfig as cls
        section = "statespace"
    else:
        from ..estimators.inverse import InverseConfig as cls
        section = "inverse"
    if path is None:
        return cls()
    try:
        data = read_yaml_mapping(path)
        if shared_only and section not in data:
            names = cls.names()
            return cls.from_mapping({k: v for k, v in data.items() if k in names})
        return cls.from_yaml(path, section, section_required=False)
    except ConfigError as exc:  # named by the file's key, not the class
        raise DataFileError(path, f"--config: {section} setting {exc.setting!r}: "
                                  f"{exc.reason}") from exc


def _is_single_dive(args) -> bool:
    if len(args.inputs) != 1:
        return False
    from ..io.load import is_bag_dir

    given = Path(args.inputs[0])
    is_mission_dir = given.is_dir() and not is_bag_dir(given)
    return not is_mission_dir and not Path(args.output).is_dir() \
        and args.output.endswith(".nc")


def run(args) -> int:
    from ..errors import ConfigError

    if args.jobs < 1:
        raise ConfigError("--jobs", f"{args.jobs} must be at least 1")
    if args.cv_folds < 0 or args.cv_folds == 1:
        raise ConfigError("--cv-folds", f"{args.cv_folds} must be 0 (off) or >= 2")
    if args.consistency and args.method != "inverse2":
        raise ConfigError("--consistency", "compares inverse2 with statespace: use "
                                           "--method inverse2")
    options = reader_options(args)
    config = load_config(args.method, args.config)
    # (read now: a bad setting is a usage error before anything is written)
    compare = load_config("statespace", args.config, shared_only=True) \
        if args.consistency else None
    history = getattr(args, "command_line", "glider-adcp-nav process")
    if _is_single_dive(args):
        return _run_single(args, options, config, history, compare)
    if args.output.endswith(".nc") and not Path(args.output).is_dir():
        raise ConfigError("--output", f"{args.output} names a file; several dives or a "
                                      "mission directory write into a directory")
    for flag in ("summary_json", "plot", "truth", "consistency", "cv_folds"):
        if getattr(args, flag) and not (flag == "cv_folds" and args.tune):  # tune's folds
            raise ConfigError("--" + flag.replace("_", "-"),
                              "applies to one dive; a mission writes its summary CSV "
                              "(and --figures)")
    return _run_mission(args, options, config, history)


def _run_single(args, options, config, history, compare_config) -> int:
    from ..batch import DiveJob, process_dive
    from ..io.load import dive_kind
    from ..io.products import read_solution_netcdf, solution_summary, write_summary_json
    from .paths import output_file

    dive_kind(args.inputs[0])  # a missing or unknown input is a usage error
    warn_if_ignored(args, args.inputs, "process")
    product = output_file(args.output, "--output", args.overwrite)
    if args.figures and not args.plot:  # one dive: its figure beside its product
        args.plot = str(product.with_suffix(".png"))
    for flag, path in (("--summary-json", args.summary_json), ("--plot", args.plot)):
        if path:
            output_file(path, flag, args.overwrite)
    truth = None
    if args.truth:
        from ..io.truth import read_truth_netcdf
        truth = read_truth_netcdf(args.truth)
    job = DiveJob(Path(args.inputs[0]), product, args.method, config, options,
                  plot=Path(args.plot) if args.plot else None, history=history, truth=truth,
                  tune_folds=_tune_folds(args))
    row = process_dive(job)
    _print_dive(row, args)
    if row["status"] in FAILED:
        print(f"glider-adcp-nav process: error: {row['error']}", file=sys.stderr)
        return 2 if row["status"] == "several_dives" else 1
    summary = solution_summary(read_solution_netcdf(product), truth)
    summary.update({k: row.get(k) for k in ("orientation", "orientation_source",
                                            "rejected_total", "warnings", "tuned_settings")
                     if k in row})
    if "tuned_settings" in row:
        import json

        from ..io.products import _json_float

        summary["tuned_cv_adcp_rms_m_s"] = _json_float(row["tuned_cv_adcp_rms_m_s"])
        config = config.replace(**json.loads(row["tuned_settings"]))
    lines = _skill_checks(args, options, summary, config, truth, compare_config)
    if args.summary_json:
        write_summary_json(summary, args.summary_json)
    if not args.quiet:
        line = (f"{row['method']}: {row['status']}, {row['n_ensembles']} ensembles, "
                f"{row['n_observations']} cells, TTW scale {row['ttw_scale']:.3f}, ADCP "
                f"residual {row['adcp_residual_rms_m_s']:.4f} m/s, "
                f"{row['solve_seconds'] * 1e3:.0f} ms")
        if truth is not None:
            line += (f"; profile RMSE {summary['profile_rmse_m_s']:.4f} m/s, position "
                     f"RMSE {summary['position_rmse_m']:.1f} m")
        print(line)
        if "tuned_settings" in row:
            print(f"tuned by {_tune_folds(args)}-fold CV: {row['tuned_settings']} (CV ADCP "
                  f"RMS {row['tuned_cv_adcp_rms_m_s']:.4f} m/s)")
        for line in lines:
            print(line)
    print(f"wrote {product}")
    if _has_no_profile(row):
        print(f"glider-adcp-nav process: {_no_profile_note(row)}", file=sys.stderr)
        return 1
    return 0


def _tune_folds(args) -> int:
    """Folds of --tune's CV (0 without --tune)."""
    return (args.cv_folds or 5) if args.tune else 0


def _skill_checks(args, options, summary, config, truth, ss_config) -> list[str]:
    """Add the --consistency (against the state space with `ss_config`) and --cv-folds
    keys to `summary` (redrawing the figure with the state space); the lines to print."""
    if not (args.consistency or args.cv_folds):
        return []
    from ..errors import EstimationError
    from ..estimators import cross_validation as cv
    from ..estimators.consistency import consistency
    from ..io.load import dives_of, load_dive
    from ..io.products import _json_float, read_solution_netcdf

    (loaded,) = dives_of(load_dive(args.inputs[0], options))  # the dive as processed
    record, lines = loaded.record, []
    if args.cv_folds:
        try:
            result = cv.cross_validate(args.method, record, config, args.cv_folds)
        except EstimationError as exc:  # too few ensembles to fit: the status says so
            result = cv.CrossValidation(math.nan, math.nan, math.nan, 0)
            lines.append(f"CV ADCP RMS not computed: {exc}")
        summary.update({
            "cv_adcp_rms_m_s": _json_float(result.rms_m_s),
            "cv_adcp_ensemble_mean_rms_m_s": _json_float(result.ensemble_mean_rms_m_s),
            "cv_adcp_within_ensemble_rms_m_s": _json_float(result.within_ensemble_rms_m_s),
            "adcp_noise_floor_m_s": _json_float(cv.adcp_noise_floor(record)),
            "cv_within_ensemble_floor_m_s": _json_float(cv.within_ensemble_floor(record))})
        lines.append(f"CV ADCP RMS ({args.cv_folds}-fold over ensembles) "
                     f"{result.rms_m_s:.4f} m/s (ensemble means "
                     f"{result.ensemble_mean_rms_m_s:.4f}, within ensembles "
                     f"{result.within_ensemble_rms_m_s:.4f}); ADCP noise floor "
                     f"{summary['adcp_noise_floor_m_s'] or math.nan:.4f} m/s, within-"
                     f"ensemble floor {summary['cv_within_ensemble_floor_m_s'] or math.nan:.4f}"
                     " m/s")
    if args.consistency:
        from ..estimators.statespace import solve_state_space

        solution = read_solution_netcdf(args.output)
        compare = solve_state_space(record, ss_config)
        check = consistency(solution, compare, record.submerged_interval_s)
        summary.update({k: _json_float(v) for k, v in check.items()})
        summary["statespace_ttw_scale"] = _json_float(compare.ttw_scale)
        if args.cv_folds:
            summary["statespace_cv_adcp_rms_m_s"] = _json_float(
                cv.cv_adcp_rms("statespace", record, ss_config, args.cv_folds))
        note = (f"inverse2 vs statespace: profile RMS difference "
                f"{check['consistency_profile_rms_m_s']:.3f} m/s, DAC difference "
                f"{check['consistency_dac_difference_m_s']:.3f} m/s")
        lines.append(note)
        if args.plot:
            from ..plotting import plot_dive

            plot_dive(solution, loaded, args.plot, truth=truth, compare=compare, note=note)
    return lines


def _print_dive(row, args) -> None:
    name = Path(row["input"]).name
    for warning in filter(None, str(row.get("warnings") or "").split("; ")):
        print(f"glider-adcp-nav process: warning: {name}: {warning}", file=sys.stderr)
    if args.verbose:
        print(f"{name}: ADCP {row.get('orientation', '?')}-looking: "
              f"{row.get('orientation_source', '')}")
        print(f"{name}: rejected {row.get('rejected') or 'nothing'}")


def _run_mission(args, options, config, history) -> int:
    from ..batch import DiveJob
    from ..io.load import expand_inputs
    from .paths import output_directory

    inputs = expand_inputs(args.inputs)
    warn_if_ignored(args, inputs, "process")
    products = _products(inputs, Path(args.output), args.method)  # before any is made
    out = output_directory(args.output, "--output")
    jobs = []
    for path, product in products.items():
        plot = product.with_suffix(".png") if args.figures else None
        jobs.append(DiveJob(path, product, args.method, config, options, plot=plot,
                            history=history, tune_folds=_tune_folds(args),
                            mission_arrays=True, split_dives=True,
                            overwrite=args.overwrite))
    rows = _process_with_progress(jobs, args)
    arrays = {id(r): r.pop("_mission", None) for r in rows}
    for row in rows:
        _print_dive(row, args)
    failed = [r for r in rows if r["status"] in FAILED]
    done = [r for r in rows if r not in failed]   # in the mission file
    no_profile = [r for r in done if _has_no_profile(r)]
    mission, csv_path = out / f"mission_{args.method}.nc", out / f"mission_{args.method}.csv"
    # With no dive done an earlier run's mission file and summary stay together (a
    # summary of this run's failures beside it would contradict it); the failures are
    # reported below either way.
    keep_earlier = not done and mission.exists()
    if not keep_earlier:
        _write_csv(rows, csv_path)
    if done:
        from ..io.products import write_mission_netcdf

        write_mission_netcdf([arrays[id(r)] or r["product"] for r in done], mission,
                             history=history)
        if args.figures:
            from ..plotting import plot_mission_section

            plot_mission_section(mission, out / f"mission_{args.method}.png")
    elif keep_earlier:  # not this run's: say so rather than leave it unexplained
        print(f"glider-adcp-nav process: warning: no dive done: {mission} and {csv_path} "
              "are left as an earlier run wrote them", file=sys.stderr)
    if not args.quiet:
        print(format_table(rows))
    for row in failed:
        print(f"glider-adcp-nav process: failed: {row['error']}", file=sys.stderr)
    for row in no_profile:
        print(f"glider-adcp-nav process: {_no_profile_note(row)}", file=sys.stderr)
    without = f", {len(no_profile)} without a profile" if no_profile else ""
    wrote = ([] if keep_earlier else [str(csv_path)]) + ([str(mission)] if done else [])
    print(f"{len(done) - len(no_profile)} of {len(rows)} dives done{without}, "
          f"{len(failed)} failed" + (f"; wrote {' and '.join(wrote)}" if wrote else ""))
    return 1 if failed or no_profile else 0


def _products(inputs, out: Path, method: str) -> dict[Path, Path]:
    """{input: its product under `out`}; raises GliderAdcpNavError (a usage error) for an
    input given twice and for two inputs whose products would have the same name (one
    would replace the other: Seaglider names repeat across deployments)."""
    from ..batch import product_name
    from ..errors import GliderAdcpNavError
    from .paths import refuse_repeated_inputs

    refuse_repeated_inputs(inputs)
    products, writer = {}, {}  # (input: product, product: input)
    for path in inputs:
        product = out / product_name(path, method)
        if product in writer:
            raise GliderAdcpNavError(
                f"{writer[product]} and {path} would both write {product}: process them "
                "into separate --output directories")
        products[path], writer[product] = product, path
    return products


def _process_with_progress(jobs, args):
    from ..batch import process_mission

    try:
        from tqdm import tqdm
    except ImportError:  # progress is a convenience, not a requirement
        return process_mission(jobs, workers=args.jobs, overwrite=args.overwrite)
    # shown only on a terminal and only when the work takes longer than 2 s
    with tqdm(total=len(jobs), unit="dive", delay=2.0, file=sys.stderr,
              disable=True if args.quiet else None) as bar:
        return process_mission(jobs, workers=args.jobs, overwrite=args.overwrite,
                               progress=bar.update)


def _cell(row, key, fmt) -> str:
    value = row.get(key)
    if value is None or value == "":
        return "-"
    if key == "input":
        return Path(str(value)).name
    try:
        return fmt.format(value)
    except (ValueError, TypeError):
        return str(value)


def format_table(rows) -> str:
    """The printed mission summary: one line per dive, columns of `_TABLE`."""
    cells = [[header for _k, header, _f in _TABLE]]
    cells += [[_cell(r, key, fmt) for key, _h, fmt in _TABLE] for r in rows]
    widths = [max(len(c[i]) for c in cells) for i in range(len(_TABLE))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(line, widths)).rstrip()
                     for line in cells)


def _write_csv(rows, path) -> None:
    import csv

    from ..batch import SUMMARY_COLUMNS
    from ..errors import DataFileError

    extra = sorted({k for r in rows for k in r} - set(SUMMARY_COLUMNS))
    try:
        with open(path, "w", newline="") as stream:
            writer = csv.DictWriter(stream, fieldnames=list(SUMMARY_COLUMNS) + extra)
            writer.writeheader()
            for row in rows:
                writer.writerow({k: ("" if v is None else v) for k, v in row.items()})
    except OSError as exc:
        raise DataFileError(path, f"cannot write the mission summary: {exc}") from exc
