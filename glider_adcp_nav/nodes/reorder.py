"""Time-ordering of samples that arrive on several topics (pure Python, no ROS).

DDS orders messages per topic, not across topics: a SingleThreadedExecutor that finds
several subscriptions ready takes one message from each per round, so a topic with few
messages per hour (ADCP ensembles) runs ahead in measurement time of one with many
(attitude) whenever messages are queued -- during a fast replay, by up to the whole dive.
The nodes therefore release samples in measurement-time order, ties broken by stream
rank (`glider_adcp_nav.dive.STREAMS`: GPS, depth, attitude, TTW, ADCP), exactly the
order `DiveRecord.iter_samples` gives the offline `navigate` command, so the graph and
the offline run see the same sequence. A sample at time t is released when both

- *watermark*: every stream that is **active** (has delivered within the last
  `idle_s` of wall time; at the start, every expected stream for `idle_s`) has
  delivered a sample at or after t -- each topic is in order, so nothing older can
  still come from it; a stream that is silent (GPS under water, the ADCP at the
  surface, the end of a bag) does not hold the others back;
- *window*: t is at least `window_s` older than the newest sample (measurement
  time), which covers transport jitter of a stream that was silent a moment ago.

A stream can also be *vouched for* up to a time (`vouch`): another stream's sample says
it cannot deliver anything older that has not come yet. A depth sample under water
does so for the GPS: a fix taken there would be refused anyway (`input_checks`), so
the last pre-dive fix holds the data after it only until the glider is seen to dive,
not for `idle_s` of wall time (in a fast replay that was minutes of data, the dive's
first ensembles among them). A fix stamped before such a depth sample but arriving
after it is then late; the nodes subscribe in release order, so that one executor wake
takes a queued fix before a queued depth sample.

A sample older than one already released is *late*: `push` refuses it (the node
counts it) rather than feed it out of order.
"""

from __future__ import annotations

import heapq
import itertools
import math
import time
from collections.abc import Callable, Iterator

from ..dive import STREAMS

#: Besides the input streams, "events": actions ordered in measurement time with the
#: samples (the next dive's prior profile), after every sample of the same time.
EVENTS = "events"
_RANK = {name: rank for rank, name in enumerate(STREAMS + (EVENTS,))}


class ReorderBuffer:
    """Holds (time_s, stream, sample) and releases them in time order (module doc)."""

    def __init__(self, window_s: float, idle_s: float = 0.5,
                 clock: Callable[[], float] = time.monotonic, expected=STREAMS):
        if not window_s >= 0:
            raise ValueError(f"window_s must be >= 0, got {window_s!r}")
        if not idle_s > 0:
            raise ValueError(f"idle_s must be > 0, got {idle_s!r}")
        self.window_s = float(window_s)
        self.idle_s = float(idle_s)
        self._clock = clock
        self._expected = tuple(expected)
        self._heap: list = []
        self._seq = itertools.count()
        self._newest_s = -math.inf
        self._latest_s: dict[str, float] = {}      # newest time delivered, per stream
        self._arrival: dict[str, float] = {}       # wall time of its last delivery
        self.released_until_s = -math.inf

    def __len__(self) -> int:
        return len(self._heap)

    def push(self, time_s: float, stream: str, sample) -> bool:
        """Queue a sample; False (not queued) if it is older than what was released."""
        if time_s < self.released_until_s:
            return False
        heapq.heappush(self._heap, (time_s, _RANK[stream], next(self._seq), stream, sample))
        if stream != EVENTS:
            if not self._arrival:
                # At the first sample every expected stream counts as active (with
                # nothing delivered yet) for idle_s: a flood may bring one topic's
                # first burst before another topic's first message.
                now = self._clock()
                for name in self._expected:
                    self._latest_s[name] = -math.inf
                    self._arrival[name] = now
            # Only samples advance the clocks: an event stamped far ahead (a prior from
            # another graph, a wrong stamp) must not release, and so make late, the data.
            self._newest_s = max(self._newest_s, time_s)
            self._latest_s[stream] = max(self._latest_s.get(stream, -math.inf), time_s)
            self._arrival[stream] = self._clock()
        return True

    def vouch(self, stream: str, until_s: float) -> None:
        """`stream` has nothing pending stamped at or before `until_s` (module doc): its
        newest time advances there, as if it had delivered a sample, without counting as
        an arrival (a silent stream stays silent)."""
        if stream in self._latest_s:
            self._latest_s[stream] = max(self._latest_s[stream], until_s)

    def watermark_s(self) -> float:
        """Oldest of the active streams' newest times (inf when none is active)."""
        now = self._clock()
        active = [t for s, t in self._latest_s.items() if now - self._arrival[s] < self.idle_s]
        return min(active, default=math.inf)

    def pop_ready(self) -> Iterator[tuple[float, str, object]]:
        """Samples that satisfy both the watermark and the window, in order."""
        return self._release(min(self.watermark_s(), self._newest_s - self.window_s))

    def flush(self) -> Iterator[tuple[float, str, object]]:
        """Every queued sample, in order (end of input, or input idle)."""
        return self._release(math.inf)

    def _release(self, until_s: float):
        while self._heap and self._heap[0][0] <= until_s:
            time_s, _rank, _seq, stream, sample = heapq.heappop(self._heap)
            if stream != EVENTS:
                self.released_until_s = max(self.released_until_s, time_s)
            yield time_s, stream, sample
