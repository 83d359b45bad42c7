"""Checkpoint files of the estimator node: the window state saved atomically, resumed after
a restart.

The state itself is the core's (`SlidingWindowEstimator.state_arrays` /
`from_state_arrays`: plain arrays, no pickle); this module only does the file I/O:
`save` writes ``<path>.tmp``, fsyncs it and renames it over `path` (a kill -9 leaves the
old checkpoint or the new one, never half of one); `load` returns None for a missing,
unreadable or foreign file (the node then starts cold and says why). `Resume` decides
whether a loaded state belongs to the dive being flown: the first input after the start
must come within `resume_gap_s` of the state's newest node (an input older than that
node, held in a queue over the restart, is then refused as out of order and counted).
No rclpy here.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np

from ..errors import GliderAdcpNavError
from ..estimators.sliding_window import SlidingWindowConfig, SlidingWindowEstimator


def save(estimator: SlidingWindowEstimator, path) -> None:
    """Write the estimator's state to `path` atomically (tmp file, fsync, rename)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as f:
            np.savez(f, **estimator.state_arrays())
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)  # a full disk must not be filled further by it
        raise


def load(path, config: SlidingWindowConfig) -> tuple[SlidingWindowEstimator | None, str]:
    """(estimator, "") from a checkpoint saved with `config`, or (None, why not)."""
    path = Path(path)
    if not path.is_file():
        return None, f"no checkpoint at {path}"
    try:
        with np.load(path, allow_pickle=False) as arrays:
            return SlidingWindowEstimator.from_state_arrays(arrays, config), ""
    except (GliderAdcpNavError, OSError, ValueError, KeyError, EOFError,
            zipfile.BadZipFile) as exc:  # (an empty or cut file: EOFError, BadZipFile)
        return None, f"checkpoint {path} not usable: {type(exc).__name__}: {exc}"


class Resume:
    """A loaded state waiting for the first input to tell whether it is the same dive."""

    def __init__(self, estimator: SlidingWindowEstimator, resume_gap_s: float):
        self.estimator = estimator
        self.resume_gap_s = resume_gap_s

    def decide(self, first_time_s: float) -> tuple[bool, str]:
        newest = self.estimator.newest_time_s
        if newest is None:
            return False, "the checkpoint holds no state"
        gap = first_time_s - newest
        if gap < -self.resume_gap_s or gap > self.resume_gap_s:
            return False, (f"the first input is {gap:.0f} s from the checkpoint's newest "
                           f"state (resume_gap_s {self.resume_gap_s:.0f} s): another dive")
        when = f"{gap:.0f} s after it" if gap >= 0 else f"{-gap:.0f} s before it"
        return True, f"resumed at {newest:.1f} s (the first input {when})"
