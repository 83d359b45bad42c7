"""Pairs the post-dive node's two hand-over messages for the estimator node (no rclpy).

The post-dive node publishes one hand-over as ``prior_profile`` (the profile) and
``prior_handover`` (its scalars, `prior.HandoverScalars`), both stamped with the
profile's time; they may arrive in either order. `HandoverPairing` holds whichever
came first until its partner (same stamp within `STAMP_TOLERANCE_S`) arrives, or until
`wait_s` (wall) has passed: then a profile goes on alone (the window keeps its own TTW
scale and surface layer, the behaviour before the scalars had a topic) and lone scalars
are dropped; the caller logs and counts both. docs/topics.md, "prior_handover".
"""

from __future__ import annotations

from dataclasses import dataclass, field

#: The profile's stamp goes through builtin_interfaces/Time (ns), the scalars' through a
#: float64 (~0.3 us at 1.7e9 s): the same stamp agrees to well under this (s).
STAMP_TOLERANCE_S = 1e-3


@dataclass
class HandoverPairing:
    """prior_profile + prior_handover of the same stamp. `wait_s`: how long (wall, s)
    one waits for the other (what waits is bounded by the arrivals within `wait_s`)."""

    wait_s: float
    _profiles: list = field(default_factory=list)   # (arrival, CurrentProfile)
    _scalars: list = field(default_factory=list)    # (arrival, HandoverScalars)

    def add_profile(self, profile, now: float):
        """The scalars of `profile` if they came first (then the pair is ready), else
        None (it waits for them)."""
        return self._match(profile.time_s, self._scalars, self._profiles, profile, now)

    def add_scalars(self, scalars, now: float):
        """The profile `scalars` belong to if it came first, else None (they wait)."""
        return self._match(scalars.time_s, self._profiles, self._scalars, scalars, now)

    def expired(self, now: float) -> tuple[list, list]:
        """(profiles, scalars) that waited longer than `wait_s` for their partner, taken
        out: the profiles go on alone, the scalars are dropped."""
        out = []
        for waiting in (self._profiles, self._scalars):
            old = [item for t, item in waiting if now - t > self.wait_s]
            waiting[:] = [(t, item) for t, item in waiting if now - t <= self.wait_s]
            out.append(old)
        return out[0], out[1]

    def _match(self, time_s, partners: list, waiting: list, item, now: float):
        for k, (_t, other) in enumerate(partners):
            if abs(other.time_s - time_s) <= STAMP_TOLERANCE_S:
                del partners[k]
                return other
        # A repeat of a stamp still waiting (a latched re-delivery) replaces it.
        waiting[:] = [(t, x) for t, x in waiting if abs(x.time_s - time_s) > STAMP_TOLERANCE_S]
        waiting.append((now, item))
        return None
