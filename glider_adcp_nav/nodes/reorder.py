"""Time-ordering of samples that arrive on several topics (pure Python, no ROS).

DDS orders messages per topic, not across topics: a SingleThreadedExecutor that finds
several subscriptions ready takes them in its own order, so a fast replay hands the
estimator an ADCP ensemble before the depth sample recorded just before it. The nodes
therefore hold samples for `window_s` of *measurement* time and release them in time
order, ties broken by stream rank (`glider_adcp_nav.dive.STREAMS`: GPS, depth, attitude,
TTW, ADCP), which is exactly the order `DiveRecord.iter_samples` gives the offline
`navigate` command; the graph and the offline run then see the same sequence.

A sample older than the newest one already released is *late*: it is returned as
rejected (the node counts it) rather than fed out of order.
"""

from __future__ import annotations

import heapq
import itertools
from typing import Iterator

from ..dive import STREAMS

#: Besides the input streams, "events": actions ordered in measurement time with the
#: samples (the next dive's prior profile), after every sample of the same time.
EVENTS = "events"
_RANK = {name: rank for rank, name in enumerate(STREAMS + (EVENTS,))}


class ReorderBuffer:
    """Holds (time_s, stream, sample) and releases them in time order."""

    def __init__(self, window_s: float):
        if not window_s >= 0:
            raise ValueError(f"window_s must be >= 0, got {window_s!r}")
        self.window_s = float(window_s)
        self._heap: list = []
        self._seq = itertools.count()
        self._newest_s = -float("inf")
        self.released_until_s = -float("inf")

    def __len__(self) -> int:
        return len(self._heap)

    def push(self, time_s: float, stream: str, sample) -> bool:
        """Queue a sample; False (not queued) if it is older than what was released."""
        if time_s < self.released_until_s:
            return False
        heapq.heappush(self._heap, (time_s, _RANK[stream], next(self._seq), stream, sample))
        if stream != EVENTS:
            # Only samples advance the clock: an event stamped far ahead (a prior from
            # another graph, a wrong stamp) must not release, and so make late, the data.
            self._newest_s = max(self._newest_s, time_s)
        return True

    def pop_ready(self) -> Iterator[tuple[float, str, object]]:
        """Samples older than the newest queued time minus `window_s`, in order."""
        return self._release(self._newest_s - self.window_s)

    def flush(self) -> Iterator[tuple[float, str, object]]:
        """Every queued sample, in order (end of input, or input idle)."""
        return self._release(float("inf"))

    def _release(self, until_s: float):
        while self._heap and self._heap[0][0] <= until_s:
            time_s, _rank, _seq, stream, sample = heapq.heappop(self._heap)
            if stream != EVENTS:
                self.released_until_s = max(self.released_until_s, time_s)
            yield time_s, stream, sample
