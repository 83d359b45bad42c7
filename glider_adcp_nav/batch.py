"""Post-dive processing of one dive or a whole mission: read, solve, write the products.

`process_dive` is one input's job (a bag or a ``p*.nc`` file -> a CF product, optionally
a figure; a bag of several dives -> a product per dive, `part_product`) returning its
summary row; a bad dive gives a row with status ``failed`` and the error, never an
exception. `process_mission` runs the jobs (in worker processes with ``jobs > 1``),
skips dives whose product exists, made with the same `processing_settings`, unless
asked to overwrite (a missing figure is then drawn from the product), applies the
ADCP-orientation mission rule (`glider_adcp_nav.io.load.resolve_undecided`) to the
dives that could not decide alone, and returns the rows in input order. The rows are
plain dicts (`SUMMARY_COLUMNS` first), so further statistics are one more key.
"""

from __future__ import annotations

import dataclasses
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from .errors import DataFileError, GliderAdcpNavError
from .types import iso_utc

#: Columns of the mission summary table (CSV and printed), in order.
SUMMARY_COLUMNS = ("input", "status", "glider", "dive", "start_time", "latitude_deg",
                   "longitude_deg", "orientation", "orientation_source", "method",
                   "n_ensembles", "n_observations", "ttw_scale", "adcp_residual_rms_m_s",
                   "dac_east_m_s", "dac_north_m_s", "estimated_dac_east_m_s",
                   "estimated_dac_north_m_s", "basestation_dac_east_m_s",
                   "basestation_dac_north_m_s", "rejected_total", "rejected",
                   "warnings", "solve_seconds", "product", "error")

PRODUCT_SUFFIX = ".nc"


@dataclasses.dataclass(frozen=True)
class DiveJob:
    """One dive to process: input, product (and figure) paths and the settings."""

    input: Path
    product: Path
    method: str
    config: object
    options: object  # io.load.ReaderOptions
    plot: Path | None = None
    orientation_source: str = ""
    history: str = ""
    truth: object = None  # DiveTruth drawn on the figure (simulated dives)
    tune_folds: int = 0   # > 0: settings chosen per dive by this-fold CV (`_tuned`)
    #: also return what the mission file takes from the product (row key ``_mission``),
    #: read back in the worker so the parent does not reopen every product
    mission_arrays: bool = False
    #: an input of several dives (a recording, a combined bag) gives a product per dive
    #: (`part_product`; False: it is refused), each skipped if it exists unless
    #: `overwrite`
    split_dives: bool = False
    overwrite: bool = False
    #: the product exists (done before): only draw the missing figure from it
    figure_only: bool = False


def product_name(input_path, method: str) -> str:
    """Default product file name of a dive input: ``<stem>_<method>.nc``."""
    name = Path(input_path).name
    for suffix in (".mcap-bag", ".mcap", ".nc"):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
            break
    return f"{name}_{method}{PRODUCT_SUFFIX}"


def part_product(product: Path, method: str, k: int, n: int) -> Path:
    """The product of dive k (0-based) of an input of n dives:
    ``<stem>_dive<k+1>_<method>.nc`` beside `product` (``<stem>_<method>.nc``)."""
    tail = f"_{method}{PRODUCT_SUFFIX}"
    stem = product.name[:-len(tail)] if product.name.endswith(tail) else product.stem
    return product.with_name(f"{stem}_dive{k + 1:0{len(str(n))}d}{tail}")


def processing_settings(job: DiveJob) -> dict:
    """What a dive's product is made with (its ``processing_settings`` attribute, JSON):
    the method, the estimator's settings, the reader's options as the user gave them (an
    orientation the mission rule filled in counts as "auto") and the tuning folds. A
    product made otherwise is not "done" for this job (`_row_from_product`)."""
    from .qc import AdcpQcConfig

    options = job.options
    # A bag carries its own samples: the Seaglider reader's options do not apply to it.
    reader = "bag" if not str(job.input).endswith(".nc") else {
        "adcp_orientation": "auto" if job.orientation_source else options.adcp_orientation,
        "heading_reference": options.heading_reference,
        "magnetic_variation_deg": options.magnetic_variation_deg,
        "qc": (options.qc or AdcpQcConfig()).to_dict()}
    settings = {"method": job.method, "estimator": job.config.to_dict(), "reader": reader,
                "tune_folds": job.tune_folds}
    return json.loads(json.dumps(settings))  # the values as the product reads them back


def _default_settings(job: DiveJob) -> dict:
    """`processing_settings` of `job` with every setting at its default."""
    from .io.load import ReaderOptions

    return processing_settings(dataclasses.replace(
        job, config=type(job.config)(), options=ReaderOptions(), orientation_source=""))


def _comparable(job: DiveJob, settings: dict) -> dict:
    """`settings` without what does not apply to the job's input (a bag: the reader's
    options, whatever an older product recorded of them)."""
    if str(job.input).endswith(".nc"):
        return settings
    return {k: v for k, v in settings.items() if k != "reader"}


def _changed_settings(made_with: dict, wanted: dict, default: dict,
                      prefix: str = "") -> list[str]:
    """Dotted names of the settings that differ between two `processing_settings`; a
    setting the product does not record (newer than it) counts as its default."""
    changed = []
    for key in sorted(set(made_with) | set(wanted)):
        b, d = wanted.get(key), default.get(key) if isinstance(default, dict) else None
        a = made_with.get(key, d)
        if isinstance(a, dict) and isinstance(b, dict):
            changed += _changed_settings(a, b, d if isinstance(d, dict) else {},
                                         f"{prefix}{key}.")
        elif a != b:
            changed.append(f"{prefix}{key}")
    return changed


def solve(method: str, record, config):
    """Run the estimator `method` ("inverse", "inverse2", "statespace") on a record."""
    if method == "inverse":
        from .estimators.inverse import solve_inverse
        return solve_inverse(record, config)
    if method == "inverse2":
        from .estimators.inverse import solve_two_profile_inverse
        return solve_two_profile_inverse(record, config)
    from .estimators.statespace import solve_state_space
    return solve_state_space(record, config)


def _tuned(job: DiveJob, record, row: dict):
    """`job.config` with the settings `cross_validation.tune` chooses for `record`; the
    choice (JSON of the changed settings) and its CV ADCP RMS go into `row`."""
    from .estimators.cross_validation import tune

    tuning = tune(job.method, record, job.config, job.tune_folds)
    changed = {k: getattr(tuning.config, k) for k in tuning.candidates[0][0]}
    row["tuned_settings"] = json.dumps(changed, sort_keys=True)
    row["tuned_cv_adcp_rms_m_s"] = tuning.cv_adcp_rms_m_s
    return tuning.config


def _row_from_loaded(row: dict, loaded) -> None:
    meta = loaded.metadata
    row["glider"] = meta.get("glider", "")
    row["dive"] = meta.get("dive", meta.get("dive_number", ""))
    row["orientation"] = meta.get("adcp_orientation", "")
    row["orientation_source"] = meta.get("adcp_orientation_source", "")
    row["rejected_total"] = int(sum(loaded.rejected.values()))
    row["rejected"] = "; ".join(f"{k} {v}" for k, v in sorted(loaded.rejected.items()))
    row["warnings"] = "; ".join(loaded.warnings)
    summary = getattr(loaded.seaglider, "summary", None) or {}
    for axis in ("east", "north"):
        value = summary.get(f"depth_avg_curr_{axis}")
        if value is None:  # a bag of a converted file carries it in its metadata
            try:
                value = float(meta.get(f"basestation_dac_{axis}_m_s", ""))
            except ValueError:
                value = None
        row[f"basestation_dac_{axis}_m_s"] = value


def _row_from_solution(row: dict, solution, record) -> None:
    import math

    from .estimators import baselines
    from .estimators.consistency import dive_averaged_current

    row["status"] = solution.status.value
    row["method"] = solution.method
    row["n_ensembles"] = int(solution.n_ensembles)
    row["n_observations"] = int(solution.n_observations)
    row["ttw_scale"] = float(solution.ttw_scale)
    row["adcp_residual_rms_m_s"] = float(solution.adcp_residual_rms_m_s)
    row["solve_seconds"] = float(solution.solve_seconds)
    row["latitude_deg"] = float(solution.datum_latitude_deg)
    row["longitude_deg"] = float(solution.datum_longitude_deg)
    row["start_time"] = iso_utc(record.depth_time_s[0])
    if record.pre_dive_fix is not None and record.post_dive_fix is not None:
        try:
            dac = baselines.dive_averaged_current(record)
        except GliderAdcpNavError:
            dac = (math.nan, math.nan)
        row["dac_east_m_s"], row["dac_north_m_s"] = float(dac[0]), float(dac[1])
    # The estimator's own: its ocean velocity at the glider (u_g - u_p, with its TTW
    # scale) averaged over the submerged interval. dac_* above is the basestation's
    # (GPS displacement minus the unscaled flight model, fix to fix): on EKAMSAT, with a
    # flight model ~1.5x slow, the two differ by several cm/s.
    try:
        own = dive_averaged_current(solution, record.submerged_interval_s)
    except GliderAdcpNavError:
        own = complex(math.nan, math.nan)
    row["estimated_dac_east_m_s"], row["estimated_dac_north_m_s"] = own.real, own.imag


def process_dive(job: DiveJob) -> dict:
    """Read, solve and write one dive; its summary row (module docstring).

    A dive whose ADCP orientation its own data cannot decide gets status
    ``orientation_undecided`` and its evidence in ``_decision`` (for the mission rule).
    An input of several dives with `job.split_dives` gets status ``split`` and each
    dive's row, in order, in ``_dives``.
    """
    if job.figure_only:
        row = _row_from_product(job)
        _draw_from_product(job, row)
        return row
    return _worked_row({"input": str(job.input), "product": str(job.product)},
                       lambda row: _process_input(job, row))


def _process_input(job: DiveJob, row: dict) -> None:
    """`process_dive`'s work on its row (raises the package's errors)."""
    from .io.load import dives_of, load_dive

    loaded = load_dive(job.input, job.options, orientation_source=job.orientation_source)
    dives = dives_of(loaded)
    if len(dives) == 1:  # (as read, or trimmed of a recording's ADCP-less tail)
        _process_loaded(job, dives[0], row)
    elif job.split_dives:
        row.update(status="split", _dives=[_process_part(job, part, k, len(dives))
                                           for k, part in enumerate(dives)])
    else:
        raise SeveralDives(job.input, f"holds {len(dives)} dives (a recording or a "
                                      "combined bag): process it with --output DIR for "
                                      "a product per dive")


class SeveralDives(DataFileError):
    """An input of several dives given one product file: a usage error (status
    ``several_dives``; `process` exits 2), found only once the input is read."""


def _worked_row(row: dict, work) -> dict:
    """`row` after `work(row)`, with the time it took: status ``failed`` until the work
    says otherwise; the package's errors go into the row (``orientation_undecided`` with
    its evidence in ``_decision``), never out."""
    from .io.seaglider import OrientationUndecided

    row["status"] = "failed"
    start = time.perf_counter()
    try:
        work(row)
    except OrientationUndecided as exc:
        row.update(status="orientation_undecided", error=str(exc), _decision=exc.decision)
    except SeveralDives as exc:
        row.update(status="several_dives", error=str(exc))
    except GliderAdcpNavError as exc:
        row.update(status="failed", error=str(exc))
    row["elapsed_seconds"] = time.perf_counter() - start
    return row


def _process_part(job: DiveJob, loaded, k: int, n: int) -> dict:
    """The row of dive k of an input of n dives (`process_dive`)."""
    product = part_product(job.product, job.method, k, n)
    part = dataclasses.replace(job, product=product, split_dives=False,
                               plot=None if job.plot is None else product.with_suffix(".png"))
    label = f"{job.input} (dive {k + 1} of {n})"
    if product.exists() and not job.overwrite:
        row = dict(_row_from_product(part), input=label)
        if _wants_figure(part, row):
            _draw_from_product(part, row, loaded)
        return row
    return _worked_row({"input": label, "product": str(product)},
                       lambda row: _process_loaded(part, loaded, row))


def _wants_figure(job: DiveJob, row: dict) -> bool:
    """A dive done before, asked for a figure it does not have yet."""
    return job.plot is not None and not job.plot.exists() \
        and str(row.get("status", "")).startswith("done_before:")


def _draw_from_product(job: DiveJob, row: dict, loaded=None) -> None:
    """Draw `job.plot` of a dive done before from its product and its input (read with
    the orientation the product was made with); a failure is a warning in `row`."""
    from .io.load import load_dive
    from .io.products import read_solution_netcdf
    from .plotting import plot_dive

    try:
        if loaded is None:
            options = job.options
            if row.get("orientation") in ("up", "down"):
                options = dataclasses.replace(options, adcp_orientation=row["orientation"])
            loaded = load_dive(job.input, options,
                               orientation_source=str(row.get("orientation_source", "")))
        plot_dive(read_solution_netcdf(job.product), loaded, job.plot)
    except GliderAdcpNavError as exc:
        row["warnings"] = "; ".join(filter(None, (row.get("warnings"), f"no figure: {exc}")))


def _process_loaded(job: DiveJob, loaded, row: dict) -> None:
    """Solve one loaded dive, write its product (and figure); fill `row`."""
    from .io.products import write_solution_netcdf

    _row_from_loaded(row, loaded)
    if job.truth is not None:
        from .estimators.skill import truth_mismatch

        mismatch = truth_mismatch(job.truth, loaded.record)
        if mismatch is not None:
            raise GliderAdcpNavError(f"--truth: {mismatch}")
    config = _tuned(job, loaded.record, row) if job.tune_folds else job.config
    solution = solve(job.method, loaded.record, config)
    _row_from_solution(row, solution, loaded.record)
    extra = {k: row.get(k) for k in ("dac_east_m_s", "dac_north_m_s",
                                     "estimated_dac_east_m_s", "estimated_dac_north_m_s",
                                     "basestation_dac_east_m_s",
                                     "basestation_dac_north_m_s", "tuned_cv_adcp_rms_m_s")}
    write_solution_netcdf(solution, job.product, source=str(job.input),
                          dive_metadata=loaded.metadata, rejected=loaded.rejected,
                          history=job.history, extra_attributes=extra,
                          processing_settings=json.dumps(processing_settings(job),
                                                         sort_keys=True),
                          tuned_settings=row.get("tuned_settings", ""))
    if job.plot is not None:
        from .plotting import plot_dive

        plot_dive(solution, loaded, job.plot, truth=job.truth)
    if job.mission_arrays:
        from .io.products import read_product_arrays

        row["_mission"] = read_product_arrays(job.product)


def _row_from_product(job: DiveJob) -> dict:
    """The summary row of a dive already processed (its product's attributes)."""
    from .io.products import read_product_summary

    row = {"input": str(job.input), "product": str(job.product)}
    try:
        row.update(read_product_summary(job.product))
        made_with = row.pop("processing_settings", None)
        # (a product from before the attribute existed is taken as it is)
        changed = [] if made_with is None else _changed_settings(
            *(_comparable(job, x) for x in (json.loads(str(made_with)),
                                            processing_settings(job), _default_settings(job))))
    except (DataFileError, ValueError) as exc:
        row.update(status="failed", error=f"existing product unreadable ({exc}); use "
                                          "--overwrite")
        return row
    if changed:
        more = f" and {len(changed) - 4} more" if len(changed) > 4 else ""
        row.update(status="failed", error=(
            f"{job.product} exists, made with other settings ({', '.join(changed[:4])}"
            f"{more}); use --overwrite to redo it"))
    else:
        row["status"] = "done_before:" + str(row.get("status", ""))
    return row


def _run(jobs: list[DiveJob], workers: int, progress) -> list[dict]:
    if workers <= 1 or len(jobs) <= 1:
        out = []
        for job in jobs:
            out.append(process_dive(job))
            progress(1)
        return out
    _preload(jobs)
    with ProcessPoolExecutor(max_workers=workers, initializer=_worker_init,
                             mp_context=_fork_context()) as pool:
        out = []
        # chunks keep the per-task overhead small on long missions
        chunk = max(1, min(8, len(jobs) // (4 * workers)))
        for row in pool.map(process_dive, jobs, chunksize=chunk):
            out.append(row)
            progress(1)
        return out


def _preload(jobs: list[DiveJob]) -> None:
    """Import in the parent what the jobs need, so that forked workers inherit it: the
    imports (numpy, scipy, netCDF4, rosbags) cost a worker more than several dives."""
    import importlib

    names = ["glider_adcp_nav.io.load", "glider_adcp_nav.io.products",
             "glider_adcp_nav.estimators.baselines",
             "glider_adcp_nav.estimators.statespace" if any(j.method == "statespace"
                                                           for j in jobs)
             else "glider_adcp_nav.estimators.inverse"]
    if any(str(j.input).endswith(".nc") for j in jobs):
        names += ["glider_adcp_nav.io.seaglider", "netCDF4"]
        try:
            import h5py  # noqa: F401  (the seaglider reader's fast path, when installed)
        except ImportError:
            pass
    if any(not str(j.input).endswith(".nc") for j in jobs):
        names.append("glider_adcp_nav.io.bag")
    if any(j.plot is not None for j in jobs):
        names.append("glider_adcp_nav.plotting")
    if any(j.tune_folds for j in jobs):
        names.append("glider_adcp_nav.estimators.cross_validation")
    for name in names:
        importlib.import_module(name)


def _fork_context():
    """Fork where the platform has it (workers start with the parent's imports; the
    default start method is not fork everywhere, e.g. macOS, Python >= 3.14), else the
    default (each worker imports for itself)."""
    import multiprocessing

    try:
        return multiprocessing.get_context("fork")
    except ValueError:
        return None


def _worker_init() -> None:
    """One BLAS thread per worker process: the workers are the parallelism."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return
    threadpool_limits(1)


def process_mission(jobs: list[DiveJob], *, workers: int = 1, overwrite: bool = False,
                    progress=None) -> list[dict]:
    """Process every job (module docstring); rows in job order.

    `progress(n)`: called after each dive (e.g. a tqdm bar's update).
    """
    from .io.load import glider_of, resolve_undecided
    from .io.orientation import OrientationDecision

    progress = progress or (lambda n: None)
    jobs = list(jobs)  # (a done dive's job becomes figure-only here)
    rows: dict[int, dict] = {}
    todo = []
    for k, job in enumerate(jobs):
        if job.product.exists() and not overwrite:
            rows[k] = _row_from_product(job)
            if _wants_figure(job, rows[k]):  # drawn from the product below
                todo.append(k)
                jobs[k] = dataclasses.replace(job, figure_only=True)
            else:
                progress(1)
        else:
            todo.append(k)
    for k, row in zip(todo, _run([jobs[k] for k in todo], workers, progress)):
        rows[k] = row
    undecided = [k for k, r in rows.items() if r["status"] == "orientation_undecided"]
    if undecided:
        decided = [(jobs[k].input, glider_of(jobs[k].input),
                    OrientationDecision(r["orientation"] == "up", r["orientation_source"]))
                   for k, r in rows.items() if r.get("orientation") in ("up", "down")
                   and str(jobs[k].input).endswith(".nc")]
        pending = [(jobs[k].input, glider_of(jobs[k].input), _Undecided(rows[k]))
                   for k in undecided]
        try:
            resolved = resolve_undecided(decided, pending)
        except DataFileError as exc:
            for k in undecided:
                rows[k].update(status="failed", error=str(exc))
        else:
            retry = []
            for k in undecided:
                orientation, source = resolved[str(jobs[k].input)]
                options = dataclasses.replace(jobs[k].options, adcp_orientation=orientation)
                retry.append(dataclasses.replace(jobs[k], options=options,
                                                 orientation_source=source))
            for k, row in zip(undecided, _run(retry, workers, lambda n: None)):
                rows[k] = row
    _check_mission_orientation(jobs, rows,
                               written={k for k in todo if not jobs[k].figure_only})
    for row in rows.values():
        row.pop("_decision", None)
    return [r for k in range(len(jobs)) for r in rows[k].pop("_dives", None) or [rows[k]]]


class _Undecided:
    """The (exception-like) holder `resolve_undecided` reads the decision from."""

    def __init__(self, row):
        self.decision = row["_decision"]


def _check_mission_orientation(jobs, rows, written) -> None:
    """A glider whose dives decided opposite orientations: every dive of it fails,
    naming the dives, and the products this run wrote for them are removed (they rest
    on a geometry in doubt; a rerun must not skip them as done)."""
    from .io.load import glider_of

    by_glider: dict[str, dict[str, list[int]]] = {}
    for k, row in rows.items():
        if row.get("orientation") in ("up", "down") and str(jobs[k].input).endswith(".nc"):
            by_glider.setdefault(glider_of(jobs[k].input), {}).setdefault(
                row["orientation"], []).append(k)
    for glider, sides in by_glider.items():
        if len(sides) < 2:
            continue
        names = {o: ", ".join(Path(jobs[k].input).name for k in ks) for o, ks in sides.items()}
        message = (f"glider {glider or '?'}: ADCP orientation contradicts itself: up on "
                   f"{names['up']}, down on {names['down']}; pass --adcp-orientation up|down")
        for ks in sides.values():
            for k in ks:
                rows[k].update(status="failed", error=message)
                if k in written:
                    jobs[k].product.unlink(missing_ok=True)
