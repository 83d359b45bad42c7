"""Read dives from bags and Seaglider files, by what the path is, with what was rejected.

- a rosbag2 directory (holding ``metadata.yaml``, e.g. ``*.mcap-bag`` from ``simulate``,
  or only one ``.mcap`` file: a recording cut short) or a single ``.mcap`` file ->
  `glider_adcp_nav.io.bag.read_dive_bag` (a truncated bag: its complete messages, with a
  `TruncatedBagWarning`);
- a Seaglider basestation file ``p*.nc`` -> `glider_adcp_nav.io.seaglider.read_seaglider_dive`;
- a mission directory of ``p*.nc`` files or bags -> each of them, in name order.

`load_dive_inputs` keeps, per dive, the rejection counts of its reader (corrupt
messages of a bag, QC removals of a Seaglider file, also when a bag converted from the
file carries them: `removed_before`), splits a bag of several dives into them
(`dives_of`) and applies the mission rule of the
ADCP orientation (`glider_adcp_nav.io.orientation.mission_orientations`): an undecided
Seaglider dive inherits its glider's orientation from the other dives read with it.
"""

from __future__ import annotations

import dataclasses
import re
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from ..dive import DiveRecord
from ..errors import DataFileError, GliderAdcpNavError

#: Warn when more than this fraction of a bag's input messages were rejected (corrupt,
#: wrong type, duplicate, reordered)...
MAX_REJECTED_MESSAGE_FRACTION = 0.01
#: ... or of a dive's ADCP cells removed by the Seaglider reader's QC (a file, or a bag
#: converted from one: `removed_before`).
MAX_REMOVED_CELL_FRACTION = 0.5


@dataclass(frozen=True)
class ReaderOptions:
    """How Seaglider files are read (bags carry their own choices). The CLI flags
    ``--adcp-orientation``, ``--heading-reference``, ``--magnetic-variation`` and
    ``--qc-config`` build it (`glider_adcp_nav.cli.reader_options`)."""

    adcp_orientation: str = "auto"
    heading_reference: str = "glider"
    magnetic_variation_deg: float | str = "auto"
    qc: object = None  # AdcpQcConfig; None = its defaults

    def seaglider_kwargs(self) -> dict:
        return dict(qc=self.qc, magnetic_variation_deg=self.magnetic_variation_deg,
                    heading_reference=self.heading_reference,
                    adcp_orientation=self.adcp_orientation)


@dataclass(frozen=True, eq=False)
class LoadedDive:
    """One dive input read.

    Attributes:
        path: the input (bag or p*.nc).
        record: the measurements.
        rejected: Counter of what the reader removed, by reason (bag: ``"<stream>/
            <reason>"``; Seaglider: `SeagliderDive.qc_report`).
        warnings: sentences for rejections above the thresholds of this module.
        seaglider: the SeagliderDive (reference products, basestation summary) or None.
    """

    path: Path
    record: DiveRecord
    rejected: Counter = field(default_factory=Counter)
    warnings: tuple[str, ...] = ()
    seaglider: object = None

    @property
    def metadata(self) -> Mapping[str, str]:
        return self.record.metadata


def is_bag_dir(path) -> bool:
    """A rosbag2 directory: metadata.yaml, or (a recorder killed before writing it) one
    .mcap file, which `io.bag` recovers."""
    path = Path(path)
    return path.is_dir() and ((path / "metadata.yaml").is_file()
                              or len(list(path.glob("*.mcap"))) == 1)


#: A basestation's per-dive file: p, the glider's three digits, the dive's four.
SEAGLIDER_NAME = re.compile(r"p\d{7}\.nc")


def dive_kind(path) -> str:
    """"bag" or "seaglider" for a path, or DataFileError saying what it is not. A .nc
    file not named like a basestation dive file is judged by its contents (a renamed
    dive file is still one; a product or truth file is not a dive)."""
    path = Path(path)
    if not path.exists():
        raise DataFileError(path, "no such file or directory")
    if is_bag_dir(path):  # metadata.yaml, or one .mcap (a recording cut short)
        return "bag"
    if path.is_file() and path.suffix == ".mcap":
        return "bag"
    if path.is_file() and path.suffix == ".nc":
        kind = "seaglider" if SEAGLIDER_NAME.fullmatch(path.name) else _netcdf_kind(path)
        if kind == "seaglider":
            return kind
        raise DataFileError(path, {
            "product": "a glider_adcp_nav product (written by process), not a dive input",
            "truth": "a simulator truth file, not a dive input (process takes it with "
                     "--truth)",
        }.get(kind, "a netCDF file that is not a Seaglider dive file (it has no "
                    "log_gps_time)"))
    raise DataFileError(path, "not a dive input: expected a rosbag2 directory, an .mcap "
                              "file or a Seaglider p*.nc file")


def _netcdf_kind(path: Path) -> str:
    """"seaglider", "product", "truth" or "other", from a .nc file's variables and
    attributes; DataFileError when it does not open as netCDF."""
    import netCDF4

    try:
        with netCDF4.Dataset(path) as ds:
            if "log_gps_time" in ds.variables:
                return "seaglider"
            if str(getattr(ds, "software_version", "")).startswith("glider_adcp_nav"):
                return "product"
            if str(getattr(ds, "title", "")).startswith("Ground truth"):
                return "truth"
            return "other"
    except OSError as exc:
        raise DataFileError(path, f"cannot be read as netCDF (corrupt or cut short?): "
                                  f"{exc}") from exc


def expand_inputs(paths) -> list[Path]:
    """The dive inputs named by `paths`: a mission directory becomes its basestation
    files (``p`` + 7 digits ``.nc``: `SEAGLIDER_NAME`), or else its bags (sub-directories
    with ``metadata.yaml``, ``*.mcap``), in name order. Raises DataFileError for a path
    that holds no dive."""
    if isinstance(paths, (str, Path)):
        paths = [paths]
    out = []
    for given in map(Path, paths):
        if given.is_dir() and not is_bag_dir(given):
            # the basestation's dive files only: products written beside them
            # (p1710100_inverse2.nc, mission_*.nc) are not dives
            files = sorted(f for f in given.glob("p*.nc") if SEAGLIDER_NAME.fullmatch(f.name))
            if not files:
                files = sorted(p for p in given.iterdir()
                               if is_bag_dir(p) or (p.is_file() and p.suffix == ".mcap"))
            if not files:
                raise DataFileError(given, "directory holds neither a rosbag2 bag nor "
                                           "p*.nc files")
            out.extend(files)
        else:
            dive_kind(given)
            out.append(given)
    return out


def message_warnings(record: DiveRecord, rejected: Counter) -> tuple[str, ...]:
    """The warning for a bag whose reader rejected more than
    MAX_REJECTED_MESSAGE_FRACTION of its messages (``"<stream>/<reason>"`` counts)."""
    # (messages recovered from a truncated bag are kept, not rejected)
    rejected = Counter({k: v for k, v in rejected.items()
                        if "/" in k and k != "bag/truncated_recovered"})
    n_bad = sum(rejected.values())
    n_total = n_bad + sum(len(getattr(record, s)) for s in
                          ("ensembles", "depths", "attitudes", "ttw", "gps_fixes"))
    if n_total and n_bad / n_total > MAX_REJECTED_MESSAGE_FRACTION:
        worst = ", ".join(f"{k} {v}" for k, v in rejected.most_common(3))
        return (f"{n_bad} of {n_total} input messages rejected "
                f"({100 * n_bad / n_total:.1f} % > "
                f"{100 * MAX_REJECTED_MESSAGE_FRACTION:g} %: {worst})",)
    return ()


def qc_warnings(record: DiveRecord, removed_by_qc: Counter) -> tuple[str, ...]:
    """The warning for a dive whose ADCP QC removed more than MAX_REMOVED_CELL_FRACTION
    of its cells (the Seaglider reader's counts, by `qc.CELL_REJECTION_REASONS`)."""
    from ..qc import CELL_REJECTION_REASONS

    removed = sum(removed_by_qc.get(k, 0) for k in CELL_REJECTION_REASONS)
    kept = sum(int((e.velocity_east_m_s == e.velocity_east_m_s).sum())
               for e in record.ensembles)
    if kept + removed and removed / (kept + removed) > MAX_REMOVED_CELL_FRACTION:
        return (f"{removed} of {kept + removed} ADCP cells removed by QC "
                f"({100 * removed / (kept + removed):.0f} % > "
                f"{100 * MAX_REMOVED_CELL_FRACTION:g} %)",)
    return ()


#: Metadata key of what the Seaglider reader removed (``"reason n; reason n"``), so that a
#: bag converted from the file still says it (its products' ``rejected_*``, the QC
#: warning).
READER_REMOVED_KEY = "reader_removed"


def removed_before(metadata) -> Counter:
    """The Seaglider reader's removals a converted bag carries (READER_REMOVED_KEY)."""
    out: Counter = Counter()
    # (a combined bag not cut into its dives: one entry per dive, summed)
    for entry in str(metadata.get(READER_REMOVED_KEY, "")).split(","):
        for item in entry.split(";"):
            reason, _, count = item.strip().rpartition(" ")
            if reason and count.isdigit():
                out[reason] += int(count)
    return out


def unrecorded_warnings(record: DiveRecord) -> tuple[str, ...]:
    """Warnings for a dive whose depth samples stop short of the surface
    (`DiveRecord.unrecorded_spans`): its ascent (or descent) between the data and the fix
    is not recorded, and the estimators take that span's through-the-water displacement
    as unknown (docs/method.md section 2)."""
    try:
        spans = record.unrecorded_spans
    except GliderAdcpNavError:  # never submerged: no fix to be short of
        return ()
    return tuple(
        f"the data start at {s.depth_m:.0f} m, {s.end_s - s.start_s:.0f} s after the "
        "pre-dive fix: the descent to there is not recorded" if s.leg == "descent" else
        f"the data end at {s.depth_m:.0f} m, {s.end_s - s.start_s:.0f} s before the "
        "post-dive fix: the ascent from there is not recorded" for s in spans)


def load_dive(path, options: ReaderOptions | None = None, *,
              orientation_source: str = "") -> LoadedDive:
    """Read one dive input. `options.adcp_orientation` "up"/"down" with
    `orientation_source` (why) overrides a Seaglider file's own witnesses."""
    options = options or ReaderOptions()
    path = Path(path)
    kind = dive_kind(path)
    if kind == "bag":
        from .bag import read_dive_bag

        record, rejected = read_dive_bag(path)
        before = removed_before(record.metadata)
        return LoadedDive(path, record, rejected + before, message_warnings(record, rejected)
                          + qc_warnings(record, before) + unrecorded_warnings(record))
    from .seaglider import read_seaglider_dive

    dive = read_seaglider_dive(path, **options.seaglider_kwargs(),
                               adcp_orientation_source=orientation_source)
    rejected = Counter(dive.qc_report)
    return LoadedDive(path, dive.record, rejected, qc_warnings(dive.record, rejected)
                      + unrecorded_warnings(dive.record), dive)


def dives_of(loaded: LoadedDive) -> list[LoadedDive]:
    """The dives of one input: a bag holding several (a recording, `convert --combine`)
    split at its end-of-dive fixes (`estimators.mission.split_dives`), else `loaded`.
    The bag reader's rejections and their warning go with its first dive (they carry no
    time to place them by); the Seaglider reader's removals a converted bag carries, per
    dive (`removed_before`), with each dive."""
    if loaded.seaglider is not None:
        return [loaded]
    from ..estimators.mission import split_dives

    parts = split_dives(loaded.record)
    if len(parts) == 1:
        return [loaded]
    bag = Counter({k: v for k, v in loaded.rejected.items() if "/" in k})
    warnings = [list(message_warnings(loaded.record, bag))] + [[] for _ in parts[1:]]
    last = parts[-1]
    if last.post_dive_fix is None and not last.ensembles:
        # The recording stops early in another dive (or an aborted descent): no ADCP
        # ensemble, no surfacing -- not a dive to process; said with the one before.
        parts.pop()
        start = last.gps_fixes[0].time_s if last.gps_fixes else last.depth_time_s[0]
        warnings[len(parts) - 1].append(
            f"the recording ends {last.depth_time_s[-1] - start:.0f} s after this dive's "
            f"end fix, in another descent (to {last.max_depth_m:.0f} m, no ADCP "
            "ensemble): not processed")
    out = []
    for k, part in enumerate(parts):
        before = removed_before(part.metadata)
        out.append(dataclasses.replace(
            loaded, record=part, rejected=(bag if k == 0 else Counter()) + before,
            warnings=tuple(warnings[k]) + qc_warnings(part, before)
            + unrecorded_warnings(part)))
    return out


def orientation_decision_of(loaded: LoadedDive):
    """The OrientationDecision a Seaglider dive was read with (None for a bag)."""
    from .orientation import OrientationDecision

    if loaded.seaglider is None:
        return None
    return OrientationDecision(loaded.metadata["adcp_orientation"] == "up",
                               loaded.metadata["adcp_orientation_source"])


def resolve_undecided(decided, undecided) -> dict[str, tuple[str, str]]:
    """Mission rule for the dives read together: {undecided path: (orientation, source)}.

    `decided`: [(path, glider, OrientationDecision)] of dives that decided on their own;
    `undecided`: [(path, glider, OrientationUndecided)]. Raises DataFileError naming the
    dives of a glider whose decided dives contradict each other, or with none decided.
    """
    from .orientation import mission_orientations

    entries = [(str(p), g, d) for p, g, d in decided]
    entries += [(str(p), g, exc.decision) for p, g, exc in undecided]
    resolved = mission_orientations(entries)
    return {str(p): resolved[str(p)] for p, _g, _e in undecided}


def glider_of(path) -> str:
    """The glider id of a ``p<glider:3><dive:4>.nc`` name ('' when it is not one)."""
    stem = Path(path).stem
    return stem[1:4] if len(stem) == 8 and stem[1:].isdigit() else ""


def load_dive_inputs(paths, options: ReaderOptions | None = None, *,
                     failures: list | None = None) -> list[LoadedDive]:
    """Every dive of `paths` (`expand_inputs`; a bag of several dives gives each,
    `dives_of`), in order, with the mission rule of the ADCP orientation applied across
    them. Raises DataFileError; with a `failures`
    list, a dive that cannot be read is appended to it as (path, error) and skipped
    (a contradiction of the mission rule still raises)."""
    from .orientation import mission_orientations
    from .seaglider import OrientationUndecided

    options = options or ReaderOptions()
    inputs = expand_inputs(paths)
    loaded: dict[Path, LoadedDive] = {}
    undecided = []

    def load(path, opts, source=""):
        try:
            loaded[path] = load_dive(path, opts, orientation_source=source)
        except OrientationUndecided:
            raise
        except DataFileError as exc:
            if failures is None:
                raise
            failures.append((path, exc))

    for path in inputs:
        try:
            load(path, options)
        except OrientationUndecided as exc:
            undecided.append((path, glider_of(path), exc))
    decided = [(p, glider_of(p), orientation_decision_of(d)) for p, d in loaded.items()
               if d.seaglider is not None]
    if undecided:
        for path, (orientation, source) in resolve_undecided(decided, undecided).items():
            load(Path(path), dataclasses.replace(options, adcp_orientation=orientation),
                 source)
    else:
        mission_orientations(decided)  # raises on a contradiction
    return [dive for p in inputs if p in loaded for dive in dives_of(loaded[p])]


def load_dives(paths, options: ReaderOptions | None = None) -> list[DiveRecord]:
    """Dive records of `paths` (`load_dive_inputs`), in order."""
    return [d.record for d in load_dive_inputs(paths, options)]
