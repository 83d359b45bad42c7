"""`DiveRecord`: every measurement of one dive (or one run of dives), time-ordered.

This is the batch input of the post-dive estimators and the common output of the
simulator, the Seaglider reader and the bag reader. It holds tuples of the core sample
types (`glider_adcp_nav.types`) plus stacked numpy views of them for vectorised code.

Streams must be strictly increasing in time; `DiveRecord.from_unsorted` sorts them and
removes exact duplicates, returning what it removed so that nothing is lost silently.
"""

from __future__ import annotations

import heapq
from collections import Counter
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .errors import ValidationError
from .types import AdcpEnsemble, Attitude, DepthSample, GpsFix, TtwSample

#: Deeper than this (m) the glider counts as submerged, for finding the pre- and
#: post-dive GPS fixes and the dive's start and end.
SUBMERGED_DEPTH_M = 2.0

#: Deeper than this (m) at the last depth sample before the post-dive fix (or the first
#: after the pre-dive fix), the dive's data end (start) under water: the ascent to that
#: fix (the descent from it) is not recorded (`DiveRecord.unrecorded_spans`).
UNRECORDED_DEPTH_M = 10.0

STREAMS = ("gps_fixes", "depths", "attitudes", "ttw", "ensembles")
#: Metadata that differ from dive to dive: a record of several dives holds each as a
#: comma-separated list, one entry per dive (`convert --combine`, `mission.split_dives`).
PER_DIVE_METADATA = ("source_file", "dive", "basestation_dac_east_m_s",
                     "basestation_dac_north_m_s", "reader_removed")


@dataclass(frozen=True)
class UnrecordedSpan:
    """A fix-to-data span of a dive no depth sample covers (`DiveRecord.unrecorded_spans`):
    start and end times (s), the depth (m) of the sample at its recorded end, and the
    leg it hides ("descent": from the pre-dive fix; "ascent": to the post-dive fix)."""

    start_s: float
    end_s: float
    depth_m: float
    leg: str

    @property
    def fix_time_s(self) -> float:
        """The time of its fix, where the glider is at the surface."""
        return self.start_s if self.leg == "descent" else self.end_s


@dataclass(frozen=True, eq=False)
class DiveRecord:
    """Measurements of a dive. Each stream is a tuple sorted strictly by `time_s`.

    Attributes:
        ensembles: ADCP ensembles (water velocity relative to the glider).
        depths: glider depth samples (m positive down).
        attitudes: glider attitude samples.
        ttw: hydrodynamic-model through-the-water velocity samples.
        gps_fixes: surface GPS fixes, before and after the dive.
        metadata: free-form string facts (source file, glider id, dive number, scenario).
    """

    ensembles: tuple[AdcpEnsemble, ...]
    depths: tuple[DepthSample, ...]
    attitudes: tuple[Attitude, ...] = ()
    ttw: tuple[TtwSample, ...] = ()
    gps_fixes: tuple[GpsFix, ...] = ()
    metadata: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self):
        kinds = {"ensembles": AdcpEnsemble, "depths": DepthSample, "attitudes": Attitude,
                 "ttw": TtwSample, "gps_fixes": GpsFix}
        for name, kind in kinds.items():
            items = tuple(getattr(self, name))
            for item in items:
                if not isinstance(item, kind):
                    raise ValidationError(f"DiveRecord.{name}",
                                          f"expected {kind.__name__}, got {type(item).__name__}")
            times = np.array([s.time_s for s in items])
            if times.size > 1 and not np.all(np.diff(times) > 0):
                bad = int(np.argmin(np.diff(times) > 0)) + 1
                raise ValidationError(
                    f"DiveRecord.{name}",
                    f"times must be strictly increasing (sample {bad} at {times[bad]!r} s "
                    f"follows {times[bad - 1]!r} s); use DiveRecord.from_unsorted")
            object.__setattr__(self, name, items)
        object.__setattr__(self, "metadata", dict(self.metadata))
        if not self.depths:
            raise ValidationError("DiveRecord.depths", "a dive needs glider depth samples")

    # --- construction -----------------------------------------------------------------
    @classmethod
    def from_unsorted(cls, *, ensembles=(), depths=(), attitudes=(), ttw=(), gps_fixes=(),
                      metadata=None) -> tuple[DiveRecord, Counter]:
        """Sort each stream by time and drop samples whose time repeats an earlier one.

        Returns the record and a Counter of removed samples by reason
        (``"duplicate_<stream>"``), so callers can report what was dropped.
        """
        removed: Counter = Counter()
        streams = {}
        for name, items in (("ensembles", ensembles), ("depths", depths),
                            ("attitudes", attitudes), ("ttw", ttw), ("gps_fixes", gps_fixes)):
            ordered = sorted(items, key=lambda s: s.time_s)
            kept = []
            for s in ordered:
                if kept and s.time_s == kept[-1].time_s:
                    removed[f"duplicate_{name}"] += 1
                    continue
                kept.append(s)
            streams[name] = tuple(kept)
        return cls(metadata=metadata or {}, **streams), removed

    def iter_samples(self) -> Iterator[tuple[float, str, object]]:
        """All samples of all streams merged in time order: (time_s, stream, sample).

        At equal times the order is that of `STREAMS` (GPS first, ADCP last), so a
        causal consumer sees the navigation inputs before the ensemble that uses them.
        """
        def keyed(rank, name):
            return ((s.time_s, rank, i, name, s) for i, s in enumerate(getattr(self, name)))

        iterables = [keyed(rank, name) for rank, name in enumerate(STREAMS)]
        for t, _rank, _i, name, s in heapq.merge(*iterables):
            yield t, name, s

    # --- stacked views ------------------------------------------------------------------
    @cached_property
    def ensemble_time_s(self) -> np.ndarray:
        """(m,) ensemble times, s."""
        return np.array([e.time_s for e in self.ensembles], dtype=float)

    @cached_property
    def max_cells(self) -> int:
        return max((e.n_cells for e in self.ensembles), default=0)

    def _stack(self, attr: str) -> np.ndarray:
        out = np.full((len(self.ensembles), self.max_cells), np.nan)
        for i, e in enumerate(self.ensembles):
            out[i, :e.n_cells] = getattr(e, attr)
        out.setflags(write=False)
        return out

    @cached_property
    def cell_depth_m(self) -> np.ndarray:
        """(m, c) cell depths, m; NaN pads ensembles with fewer cells."""
        return self._stack("cell_depth_m")

    @cached_property
    def cell_velocity_east_m_s(self) -> np.ndarray:
        """(m, c) water velocity relative to the glider, east, m/s; NaN = missing."""
        return self._stack("velocity_east_m_s")

    @cached_property
    def cell_velocity_north_m_s(self) -> np.ndarray:
        """(m, c) water velocity relative to the glider, north, m/s; NaN = missing."""
        return self._stack("velocity_north_m_s")

    @cached_property
    def depth_time_s(self) -> np.ndarray:
        return np.array([d.time_s for d in self.depths], dtype=float)

    @cached_property
    def depth_m(self) -> np.ndarray:
        """(k,) glider depth, m positive down, at `depth_time_s`."""
        return np.array([d.depth_m for d in self.depths], dtype=float)

    @cached_property
    def ttw_time_s(self) -> np.ndarray:
        return np.array([s.time_s for s in self.ttw], dtype=float)

    @cached_property
    def ttw_velocity_east_m_s(self) -> np.ndarray:
        return np.array([s.velocity_east_m_s for s in self.ttw], dtype=float)

    @cached_property
    def ttw_velocity_north_m_s(self) -> np.ndarray:
        return np.array([s.velocity_north_m_s for s in self.ttw], dtype=float)

    def glider_depth_at(self, time_s) -> np.ndarray:
        """Glider depth (m) linearly interpolated at `time_s` (clamped at the ends)."""
        return np.interp(time_s, self.depth_time_s, self.depth_m)

    # --- dive structure -----------------------------------------------------------------
    @cached_property
    def submerged_interval_s(self) -> tuple[float, float]:
        """(first, last) time the glider is deeper than SUBMERGED_DEPTH_M, s."""
        deep = self.depth_m > SUBMERGED_DEPTH_M
        if not deep.any():
            raise ValidationError("DiveRecord.depths",
                                  f"the glider never goes deeper than {SUBMERGED_DEPTH_M} m")
        idx = np.flatnonzero(deep)
        return float(self.depth_time_s[idx[0]]), float(self.depth_time_s[idx[-1]])

    @cached_property
    def bottom_time_s(self) -> float:
        """Time of the deepest depth sample, s: the descent/ascent split."""
        return float(self.depth_time_s[int(np.argmax(self.depth_m))])

    @cached_property
    def max_depth_m(self) -> float:
        return float(np.max(self.depth_m))

    @property
    def pre_dive_fix(self) -> GpsFix | None:
        """The last GPS fix before the glider submerges, or None."""
        start, _ = self.submerged_interval_s
        before = [f for f in self.gps_fixes if f.time_s <= start]
        return before[-1] if before else None

    @property
    def post_dive_fix(self) -> GpsFix | None:
        """The first GPS fix after the glider surfaces, or None."""
        _, end = self.submerged_interval_s
        after = [f for f in self.gps_fixes if f.time_s >= end]
        return after[0] if after else None

    @cached_property
    def unrecorded_spans(self) -> tuple[UnrecordedSpan, ...]:
        """The spans between a fix and depth samples that stop (or start) deeper than
        UNRECORDED_DEPTH_M: from the last depth sample at or before the post-dive fix to
        that fix (its ascent is not recorded), from the pre-dive fix to the first sample
        at or after it (the descent). Empty when the depths reach the surface at both
        ends (p2650001: the data end at 51 m, 693 s before its post-dive fix)."""
        t, z = self.depth_time_s, self.depth_m
        spans = []
        pre, post = self.pre_dive_fix, self.post_dive_fix
        if pre is not None:
            after = np.flatnonzero(t >= pre.time_s)
            if after.size and z[after[0]] > UNRECORDED_DEPTH_M:
                spans.append(UnrecordedSpan(pre.time_s, float(t[after[0]]),
                                            float(z[after[0]]), "descent"))
        if post is not None:
            before = np.flatnonzero(t <= post.time_s)
            if before.size and z[before[-1]] > UNRECORDED_DEPTH_M:
                spans.append(UnrecordedSpan(float(t[before[-1]]), post.time_s,
                                            float(z[before[-1]]), "ascent"))
        return tuple(spans)

    def describe(self) -> str:
        """One line for logs: counts and span."""
        t0, t1 = self.submerged_interval_s
        return (f"{len(self.ensembles)} ensembles, {len(self.depths)} depths, "
                f"{len(self.attitudes)} attitudes, {len(self.ttw)} TTW, "
                f"{len(self.gps_fixes)} GPS fixes; submerged {(t1 - t0) / 3600:.2f} h "
                f"to {self.max_depth_m:.0f} m")
