"""Grids and sparse grid operators shared by the post-dive estimators.

- `depth_grid`: regular depth nodes (m, positive down) on which a current profile is
  piecewise linear.
- `time_grid`: the estimator's time nodes, a superset of the ADCP ensemble times with
  gap-filling nodes at the mean ensemble spacing, so the glider velocity is represented
  through ADCP gaps and over the surface intervals as well.
- `merge_close_times`: stamps within `CLOSE_STAMP_S` of the previous one share its time
  node (batch and sliding window alike), so near-duplicate samples never make a
  near-singular pair of nodes.
- `interpolation_matrix`: sparse linear interpolation from nodes to arbitrary points
  (depth cells, TTW sample times), clamped at the ends.
- `first_difference_matrix`, `second_difference_matrix` (`second_difference_rows`):
  sparse derivative operators on (possibly non-uniform) nodes, for smoothness rows.
- `trapezoid_weights`, `cumulative_trapezoid`: integrals of a piecewise-linear velocity
  (positions are sums of velocities).
- `split_descent_ascent`: the descent/ascent split. A sample belongs to the *descent* if
  its time is at or before `DiveRecord.bottom_time_s` (the time of the deepest depth
  sample), to the *ascent* if after it.
- `exact_std_nodes`, `interpolate_std`: where a track's position std is computed
  exactly (evenly spread, refined around the GPS fixes) and the std in between.

Every matrix is returned in CSR format; only tests call ``.toarray()``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import EstimationError, ValidationError

#: An interval between time nodes longer than this multiple of the ensemble spacing
#: gets gap-filling nodes. 1.5 keeps ordinary jitter in the ensemble times (a few
#: percent) from adding nodes while any missing ensemble is filled.
GAP_FACTOR = 1.5

#: Samples stamped within this (s) after the previous time node share that node. Two
#: nodes microseconds (window) or milliseconds (inverse) apart make the normal equations
#: singular in double precision (a velocity jump over ~0 s); 0.1 s is well clear of both
#: and moves a sample by < 0.1 s x ~0.5 m/s = 5 cm, far below any GPS or ADCP error.
CLOSE_STAMP_S = 0.1


def depth_grid(min_depth_m: float, max_depth_m: float, bin_m: float) -> np.ndarray:
    """Regular depth nodes ``k * bin_m`` covering [min_depth_m, max_depth_m] (m).

    The first node is min_depth_m rounded down to a multiple of `bin_m`, the last is
    max_depth_m rounded up, so every depth in the range lies between two nodes.
    Negative depths (a glider at the surface reading slightly above 0) are clamped to
    0: the profile starts at the sea surface.
    """
    if not (math.isfinite(bin_m) and bin_m > 0):
        raise ValidationError("depth_grid.bin_m", f"{bin_m!r} must be a finite number > 0")
    if not (math.isfinite(min_depth_m) and math.isfinite(max_depth_m)):
        raise ValidationError("depth_grid", f"depth range [{min_depth_m!r}, {max_depth_m!r}] "
                                            "must be finite")
    if max_depth_m < min_depth_m:
        raise ValidationError("depth_grid", f"max_depth_m {max_depth_m!r} < min_depth_m "
                                            f"{min_depth_m!r}")
    lo = math.floor(max(min_depth_m, 0.0) / bin_m + 1e-9)
    hi = math.ceil(max(max_depth_m, 0.0) / bin_m - 1e-9)
    hi = max(hi, lo + 1)  # at least two nodes: a profile needs a depth interval
    return np.arange(lo, hi + 1, dtype=float) * bin_m


@dataclass(frozen=True, eq=False)
class TimeGrid:
    """Time nodes of an estimator.

    Attributes:
        time_s: (k,) strictly increasing node times, s since epoch.
        ensemble_index: (m,) index into `time_s` of each ensemble time (in order).
        spacing_s: the nominal spacing used to fill gaps, s.
    """

    time_s: np.ndarray
    ensemble_index: np.ndarray
    spacing_s: float

    @property
    def size(self) -> int:
        return int(self.time_s.size)


def mean_ensemble_spacing(ensemble_time_s) -> float:
    """Mean spacing of the ensembles (s), excluding gaps longer than 3x the median
    spacing (so one long ADCP outage does not coarsen the whole grid)."""
    t = np.asarray(ensemble_time_s, dtype=float)
    if t.size < 2:
        raise EstimationError("need at least two ADCP ensembles to find their spacing")
    d = np.diff(t)
    ordinary = d[d <= 3.0 * np.median(d)]
    return float(np.mean(ordinary))


def merge_close_times(times_s, tolerance_s: float = CLOSE_STAMP_S) -> np.ndarray:
    """Sorted times with each one within `tolerance_s` after the previous *kept* time
    replaced by that time (a causal rule: the sliding window applies it sample by sample
    with `merged_node_time`, the batch to the whole array, with the same result)."""
    t = np.asarray(times_s, dtype=float).ravel()
    if t.size < 2 or np.all(np.diff(t) > tolerance_s):
        return t.copy()
    out = t.copy()
    kept = out[0]
    for i in range(1, out.size):
        if out[i] - kept <= tolerance_s:
            out[i] = kept
        else:
            kept = out[i]
    return out


def merged_node_time(last_node_s: float | None, time_s: float,
                     tolerance_s: float = CLOSE_STAMP_S) -> float:
    """The node time of a sample at `time_s` given the newest node (`merge_close_times`
    one step at a time)."""
    if last_node_s is not None and 0.0 <= time_s - last_node_s <= tolerance_s:
        return last_node_s
    return time_s


def time_grid(ensemble_time_s, start_s: float, end_s: float,
              spacing_s: float | None = None, extra_times_s=()) -> TimeGrid:
    """Time nodes spanning [start_s, end_s] and every ensemble time.

    Nodes are the ensemble times and `extra_times_s` (e.g. GPS fix times), close ones
    merged (`merge_close_times`: several ensembles may share a node), plus, in every
    interval (including start -> first ensemble and last ensemble -> end) longer than
    GAP_FACTOR x the spacing, evenly spaced filling nodes no further apart than the
    spacing. The spacing is `spacing_s`, or by default the mean ensemble spacing
    (`mean_ensemble_spacing`).
    """
    t = np.asarray(ensemble_time_s, dtype=float).ravel()
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise ValidationError("time_grid.ensemble_time_s", "must be strictly increasing")
    if spacing_s is None:
        spacing_s = mean_ensemble_spacing(t)
    if not (math.isfinite(spacing_s) and spacing_s > 0):
        raise ValidationError("time_grid.spacing_s", f"{spacing_s!r} must be finite and > 0")
    lo = min(start_s, t[0]) if t.size else start_s
    hi = max(end_s, t[-1]) if t.size else end_s
    if not hi > lo:
        raise ValidationError("time_grid", f"empty time span [{lo!r}, {hi!r}]")
    extra = np.asarray(extra_times_s, dtype=float).ravel()
    extra = extra[(extra > lo) & (extra < hi)]
    # Close ensembles share the first one's node; the span ends and the extra times
    # never displace an ensemble node: within CLOSE_STAMP_S of one they are dropped.
    t = merge_close_times(t)
    t_nodes = np.unique(t)
    others = np.unique(np.concatenate([[lo], extra, [hi]]))
    if t_nodes.size:
        i = np.clip(np.searchsorted(t_nodes, others), 1, t_nodes.size) - 1
        near = np.minimum(np.abs(others - t_nodes[i]),
                          np.abs(others - t_nodes[np.minimum(i + 1, t_nodes.size - 1)]))
        others = others[near > CLOSE_STAMP_S]
    anchors = np.unique(merge_close_times(np.unique(np.concatenate([t_nodes, others]))))
    if anchors.size < 2:
        raise ValidationError("time_grid", f"time span [{lo!r}, {hi!r}] shorter than "
                                           f"{CLOSE_STAMP_S} s")
    gaps = np.diff(anchors)
    # n nodes per interval (1: its end), at a + gap * k / n, k = 1..n.
    n = np.where(gaps > GAP_FACTOR * spacing_s, np.ceil(gaps / spacing_s), 1.0).astype(np.int64)
    ends = np.cumsum(n)
    k = np.arange(1, ends[-1] + 1) - np.repeat(ends - n, n) if n.size else np.zeros(0)
    nodes = np.concatenate([anchors[:1], np.repeat(anchors[:-1], n)
                            + np.repeat(gaps, n) * k / np.repeat(n, n)])
    # Every interval ends exactly on its anchor (a + gap may be off by an ulp, and one
    # below an ensemble time would hide it from the lookup below).
    nodes[ends] = anchors[1:]
    index = np.searchsorted(nodes, t)
    index = np.clip(index, 0, nodes.size - 1)
    if t.size and not np.allclose(nodes[index], t, rtol=0, atol=1e-6):
        raise AssertionError("time_grid lost an ensemble time")  # a bug, not bad data
    nodes[index] = t
    return TimeGrid(time_s=nodes, ensemble_index=index.astype(np.int64),
                    spacing_s=float(spacing_s))


def interpolation_weights(nodes, x) -> tuple[np.ndarray, np.ndarray]:
    """For each point of `x`: the index i of the left node and the weight of node i+1,
    so that f(x) ~ (1 - w) f[i] + w f[i+1]. Points outside the nodes are clamped
    (w = 0 at the first node, 1 at the last)."""
    nodes = np.asarray(nodes, dtype=float)
    x = np.asarray(x, dtype=float)
    if nodes.size < 2:
        raise ValidationError("interpolation_weights.nodes", "need at least two nodes")
    i = np.clip(np.searchsorted(nodes, x, side="right") - 1, 0, nodes.size - 2)
    w = (x - nodes[i]) / (nodes[i + 1] - nodes[i])
    return i, np.clip(w, 0.0, 1.0)


def interpolation_matrix(nodes, x, dense: bool = False):
    """(len(x), len(nodes)) matrix of linear interpolation, clamped at the ends: sparse
    CSR, or a numpy array with `dense` (for few nodes)."""
    nodes = np.asarray(nodes, dtype=float)
    x = np.asarray(x, dtype=float).ravel()
    i, w = interpolation_weights(nodes, x)
    rows = np.arange(x.size)
    if dense:
        out = np.zeros((x.size, nodes.size))
        out[rows, i] = 1.0 - w
        out[rows, i + 1] += w
        return out
    data = np.concatenate([1.0 - w, w])
    return sp.csr_matrix((data, (np.concatenate([rows, rows]), np.concatenate([i, i + 1]))),
                         shape=(x.size, nodes.size))


def first_difference_matrix(nodes) -> sp.csr_matrix:
    """(n-1, n) matrix of (f[i+1] - f[i]) / (x[i+1] - x[i]): the first derivative."""
    x = np.asarray(nodes, dtype=float)
    n = x.size
    if n < 2:
        raise ValidationError("first_difference_matrix.nodes", "need at least two nodes")
    h = np.diff(x)
    r = np.arange(n - 1)
    return sp.csr_matrix((np.concatenate([-1.0 / h, 1.0 / h]),
                          (np.concatenate([r, r]), np.concatenate([r, r + 1]))),
                         shape=(n - 1, n))


def second_difference_matrix(nodes) -> sp.csr_matrix:
    """(n-2, n) matrix of the three-point second derivative on non-uniform nodes.

    Row i approximates f'' at node i+1: 2 [f0/(h0 (h0+h1)) - f1/(h0 h1) + f2/(h1 (h0+h1))].
    On uniform nodes of spacing h this is (f0 - 2 f1 + f2) / h^2.
    """
    n = np.size(nodes)
    if n < 3:
        return sp.csr_matrix((0, n))
    cols, vals = second_difference_rows(nodes)
    return sp.csr_matrix((vals.ravel(), cols.ravel(), np.arange(0, 3 * n - 5, 3)),
                         shape=(n - 2, n))


def second_difference_rows(nodes) -> tuple[np.ndarray, np.ndarray]:
    """`second_difference_matrix` as its (n-2, 3) column indices and coefficients (the
    rows the estimators add; no sparse matrix to build)."""
    x = np.asarray(nodes, dtype=float)
    if x.size < 3:
        return np.zeros((0, 3), np.int64), np.zeros((0, 3))
    h0 = x[1:-1] - x[:-2]
    h1 = x[2:] - x[1:-1]
    cols = np.arange(x.size - 2)[:, None] + np.arange(3)
    vals = np.column_stack([2.0 / (h0 * (h0 + h1)), -2.0 / (h0 * h1), 2.0 / (h1 * (h0 + h1))])
    return cols, vals


def trapezoid_weights(nodes) -> np.ndarray:
    """(n,) weights w with w @ f = trapezoid integral of f over [nodes[0], nodes[-1]]."""
    x = np.asarray(nodes, dtype=float)
    h = np.diff(x)
    w = np.zeros(x.size)
    w[:-1] += h / 2
    w[1:] += h / 2
    return w


def cumulative_trapezoid(values, nodes) -> np.ndarray:
    """Integral of the piecewise-linear `values` from nodes[0] to each node (same length;
    0 at the first node). Works along the first axis of `values`."""
    v = np.asarray(values)
    h = np.diff(np.asarray(nodes, dtype=float))
    steps = 0.5 * (v[1:] + v[:-1]) * (h if v.ndim == 1 else h[:, None])
    out = np.zeros_like(v, dtype=np.result_type(v, float))
    np.cumsum(steps, axis=0, out=out[1:])
    return out


def cumulative_trapezoid_matrix(nodes, rows=None) -> np.ndarray:
    """(len(rows), n) dense matrix C with (C @ f)[j] = integral of f from nodes[0] to
    nodes[rows[j]] (rows default: every node). Dense because each row is: use for a
    bounded number of rows (e.g. the functionals whose variance is wanted)."""
    x = np.asarray(nodes, dtype=float)
    n = x.size
    rows = np.arange(n) if rows is None else np.asarray(rows, dtype=np.int64)
    h = np.diff(x)
    interior = trapezoid_weights(x)  # node i's weight when strictly inside the span
    below = np.arange(n)[None, :] < rows[:, None]
    c = np.where(below, interior[None, :], 0.0)
    upper = rows > 0
    c[upper, 0] = h[0] / 2
    c[np.flatnonzero(upper), rows[upper]] = h[rows[upper] - 1] / 2
    return c


def split_descent_ascent(time_s, bottom_time_s: float) -> np.ndarray:
    """(n,) bool, True where a sample belongs to the ascent (time > bottom_time_s).

    The split is at the time of maximum depth (`DiveRecord.bottom_time_s`); the sample
    at the bottom itself is counted in the descent.
    """
    return np.asarray(time_s, dtype=float) > bottom_time_s


def exact_std_nodes(k: int, anchors, max_points: int) -> np.ndarray:
    """Indices of the track nodes (of k) where a position std is computed exactly: every
    node when `max_points` is 0 or >= k, else `max_points` evenly spread ones refined
    geometrically (1, 3, 7, ... nodes away) around every anchor (GPS-fix node) and both
    ends, where the std changes quickly (~sqrt of the time from a fix, not linear).
    Between them the std is interpolated linearly (`interpolate_std`)."""
    if not max_points or max_points >= k:
        return np.arange(k)
    steps = 2 ** np.arange(int(math.log2(k)) + 1) - 1
    centres = np.concatenate([[0, k - 1], np.asarray(anchors, dtype=np.int64)])
    near = (centres[:, None] + np.concatenate([steps, -steps])[None, :]).ravel()
    nodes = np.rint(np.linspace(0, k - 1, max_points)).astype(np.int64)
    nodes = np.unique(np.concatenate([nodes, near]))
    return nodes[(nodes >= 0) & (nodes < k)]


def interpolate_std(x, nodes, std_at_nodes) -> np.ndarray:
    """The std at every point of `x` from its exact values at `x[nodes]` (linear: a
    velocity error that persists makes the position error grow linearly in time)."""
    x = np.asarray(x, dtype=float)
    if nodes.size == x.size:
        return np.asarray(std_at_nodes, dtype=float)
    return np.interp(x, x[nodes], std_at_nodes)
