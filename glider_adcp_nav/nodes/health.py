"""What the nodes' /diagnostics level means (pure Python, no rclpy).

`InputHealth` watches the inputs a node takes: the rejection rate over the last N
messages, each topic's run of rejected messages (a stream wholly rejected, e.g. every
fix of a surfacing, is a small share of all the messages), and, while the glider is
submerged, whether ADCP ensembles, TTW and depth samples keep coming (measurement time,
against the newest input of any topic, so a replay at any rate judges alike; counted
from the submergence, so neither the surface interval nor the start of a descent makes
a stream stale) and whether anything arrives at all (wall clock). `status()` combines
that with the node's own outcome (estimate / post-dive solution) into one (level,
message), the most severe first. The levels are those of
diagnostic_msgs/DiagnosticStatus: OK 0, WARN 1, ERROR 2.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable

OK, WARN, ERROR = 0, 1, 2
#: Streams that must keep coming while the glider is submerged (without depth samples
#: "submerged" itself is judged from a stale depth).
SUBMERGED_STREAMS = {"ensembles": "ADCP ensemble", "ttw": "TTW sample",
                     "depths": "depth sample"}
#: A topic whose last this many messages were all rejected is named in a WARN: a
#: surfacing brings ~6 fixes, and three refused in a row is not chance.
REJECTED_RUN = 3


class InputHealth:
    """Rolling input accounting for the diagnostics level (module docstring)."""

    def __init__(self, config, clock: Callable[[], float] = time.monotonic):
        self.config = config  # NodeInputConfig (replaced on a dynamic parameter change)
        self._clock = clock
        self._lock = threading.Lock()
        self.reset()

    def reset(self) -> None:
        with self._lock:
            self._outcomes: deque = deque(maxlen=self.config.rejection_window_messages)
            self._runs: dict[str, tuple[int, str]] = {}  # topic: (rejected in a row, why)
            self._taken_s: dict[str, float] = {}
            self.newest_s = -math.inf
            self.depth_m = math.nan
            # measurement time of the first depth sample of this submergence (None at
            # the surface): a stream's age counts from there, not from the last dive
            self._submerged_since_s: float | None = None
            self.last_arrival = self._clock()

    def arrived(self) -> None:
        self.last_arrival = self._clock()

    def outcome(self, rejected: bool, topic: str = "", reason: str = "") -> None:
        """One input message's fate (`reason`: the rejection's counter key)."""
        with self._lock:
            self._outcomes.append(bool(rejected))
            if topic:
                run = self._runs.get(topic, (0, ""))[0]
                self._runs[topic] = (run + 1, reason) if rejected else (0, "")

    def taken(self, stream: str, time_s: float, depth_m: float | None = None) -> None:
        """A sample the node took (in measurement-time order)."""
        with self._lock:
            self._taken_s[stream] = max(self._taken_s.get(stream, -math.inf), time_s)
            self.newest_s = max(self.newest_s, time_s)
            if depth_m is not None:
                self.depth_m = depth_m
                if depth_m <= self.config.submerged_depth_m:
                    self._submerged_since_s = None
                elif self._submerged_since_s is None:
                    self._submerged_since_s = time_s

    @property
    def rejection_fraction(self) -> float:
        with self._lock:
            n = len(self._outcomes)
            return sum(self._outcomes) / n if n else 0.0

    @property
    def submerged(self) -> bool:
        return self.depth_m > self.config.submerged_depth_m

    def stale(self) -> list[str]:
        """Readable reasons why the inputs are stale (empty: they are not)."""
        if not self.submerged:
            return []
        limit = self.config.stale_input_s
        reasons = []
        with self._lock:
            since_dive = self._submerged_since_s
            for stream, what in SUBMERGED_STREAMS.items():
                last = self._taken_s.get(stream, -math.inf)
                start = last if since_dive is None else max(last, since_dive)
                age = self.newest_s - start
                if age > limit:
                    since = f"{age:.0f} s" if last >= start else \
                        f"the {age:.0f} s since submerging"
                    reasons.append(f"no {what} for {since} while submerged")
        silent = self._clock() - self.last_arrival
        if silent > limit:
            reasons.append(f"no input at all for {silent:.0f} s (wall) while submerged")
        return reasons

    def status(self, failure: str | None = None, warning: str | None = None,
               ok: str = "ok") -> tuple[int, str]:
        """(level, message): ERROR for `failure` (the node's own) or stale inputs, WARN for
        a rejection rate above the threshold or `warning`, else OK with `ok`."""
        errors = ([failure] if failure else []) + self.stale()
        if errors:
            return ERROR, "; ".join(errors)
        warnings = []
        fraction = self.rejection_fraction
        if fraction > self.config.rejection_warn_fraction:
            warnings.append(f"{fraction:.0%} of the last {len(self._outcomes)} input "
                            "messages rejected")
        with self._lock:
            runs = sorted(self._runs.items())
        warnings += [f"the last {n} {topic} messages were all rejected ({why})"
                     for topic, (n, why) in runs if n >= REJECTED_RUN]
        if warning:
            warnings.append(warning)
        return (WARN, "; ".join(warnings)) if warnings else (OK, ok)

    def values(self) -> dict:
        return {"health.rejected_fraction": self.rejection_fraction,
                "health.submerged": self.submerged,
                "health.depth_m": self.depth_m}
