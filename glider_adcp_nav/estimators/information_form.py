"""The sliding window's information-form algebra: Lambda x = eta, complex unknowns.

The window (`sliding_window`) keeps its model as one fixed-size information matrix
Lambda (complex Hermitian, unknowns east + i north) and vector eta over [dense block:
profile, a (, w) | window states]. These are the exact operations on them, in place:
adding whitened rows, Schur marginalisation (of any set, and of the oldest state, whose
structure makes it cheap), the circular projection after a scale is marginalised, and
the exact elimination of the deep profile nodes no data touch. Pure numpy/scipy on the
arrays, no window bookkeeping (slots, times, caches stay in `sliding_window`). Each
in-place operation returns the unknowns whose rows and columns it changed, sorted (an
entry (i, j) changes only if i or j is among them): the window keeps its eliminated
tail while none of them is in it.
docs/method.md section 6 is the reference.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ..errors import EstimationError
from .state_space_model import RowBlock


def add_rows(info: np.ndarray, eta: np.ndarray, block: RowBlock, n_dense: int) -> np.ndarray:
    """Lambda += H^H H, eta += H^H b for the whitened rows of `block` (state columns
    offset by `n_dense`, the dense block's size; dense columns as they are)."""
    cols = np.concatenate([n_dense + block.s_col, block.p_col])
    rows = np.concatenate([block.s_row, block.p_row])
    vals = np.concatenate([block.s_val, block.p_val])
    uniq, local = np.unique(cols, return_inverse=True)
    h = np.zeros((block.n_rows, uniq.size), complex)
    np.add.at(h, (rows, local), vals)
    hh = h.conj().T
    info[np.ix_(uniq, uniq)] += hh @ h
    eta[uniq] += hh @ block.rhs
    return uniq


def clear(info: np.ndarray, eta: np.ndarray, idx) -> None:
    """Zero the rows, columns and eta entries of the unknowns `idx` (a free slot)."""
    info[idx, :] = 0.0
    info[:, idx] = 0.0
    eta[idx] = 0.0


_NOT_POSITIVE_DEFINITE = ("marginalisation of a window state failed: its information is "
                          "not positive definite")


def marginalise(info: np.ndarray, eta: np.ndarray, out_idx: np.ndarray,
                keep_idx: np.ndarray) -> np.ndarray:
    """Schur complement of the unknowns `out_idx` into `keep_idx` (all they couple to);
    `out_idx` is cleared. Raises EstimationError, with nothing changed, when their
    information is not positive definite."""
    l_oo = info[np.ix_(out_idx, out_idx)]
    l_ko = info[np.ix_(keep_idx, out_idx)]
    try:
        c = np.linalg.cholesky(l_oo)
    except np.linalg.LinAlgError as exc:
        raise EstimationError(_NOT_POSITIVE_DEFINITE) from exc
    g = np.linalg.solve(c, l_ko.conj().T)                     # C^-1 L_ok
    ge = np.linalg.solve(c, eta[out_idx])
    info[np.ix_(keep_idx, keep_idx)] -= g.conj().T @ g
    eta[keep_idx] -= g.conj().T @ ge
    clear(info, eta, out_idx)
    return np.sort(np.concatenate([keep_idx, out_idx]))


def marginalise_oldest_state(info: np.ndarray, eta: np.ndarray, oldest: slice,
                             following: slice | None, n_dense: int) -> np.ndarray:
    """Marginalise the oldest window state (columns `oldest`), which is coupled only to
    the next state (`following`, None if it is the only one) and to the dense block
    [0, n_dense): a rank-ns Schur update of that block on contiguous views; `oldest`
    is cleared. Raises EstimationError, with nothing changed, when its information is
    not positive definite."""
    try:
        c = np.linalg.cholesky(info[oldest, oldest])
    except np.linalg.LinAlgError as exc:
        raise EstimationError(_NOT_POSITIVE_DEFINITE) from exc
    ns = oldest.stop - oldest.start
    # A state's rows touch only the profile nodes near the glider's depth (its ADCP
    # cells, its TTW row), a and w: the Schur update is confined to those columns
    # (exact: the other columns of L_op are zero), O(touched^2) instead of O(J^2).
    c_inv = sla.solve_triangular(c, np.eye(ns), lower=True, check_finite=False)
    touched = np.flatnonzero(np.any(info[oldest, :n_dense] != 0, axis=0))
    g_p = c_inv @ info[oldest, touched]                       # C^-1 L_op
    ge = c_inv @ eta[oldest]
    g_ph = g_p.conj().T
    info[np.ix_(touched, touched)] -= g_ph @ g_p
    eta[touched] -= g_ph @ ge
    if following is not None:
        n = following
        g_n = c_inv @ info[oldest, n]
        cross = g_ph @ g_n                                    # (touched, ns)
        info[touched, n] -= cross
        info[n, touched] -= cross.conj().T
        info[n, n] -= g_n.conj().T @ g_n
        eta[n] -= g_n.conj().T @ ge
    clear(info, eta, oldest)
    states = [oldest] if following is None else sorted([oldest, following],
                                                       key=lambda s: s.start)
    return np.concatenate([touched] + [np.arange(s.start, s.stop) for s in states])


def keep_circular(info: np.ndarray, eta: np.ndarray, idx) -> np.ndarray:
    """After a is marginalised out, its fill-in (through the complex TTW rows) couples
    east and north of what remains (the newest state, w); the solver needs real
    information there. Keep the exact mean and the circular part of the information,
    Re Lambda (the east-north cross-covariance of the newest state is dropped: the one
    approximation, at a hand-over)."""
    block = info[np.ix_(idx, idx)]
    if not np.any(block.imag):
        return np.zeros(0, np.int64)
    mean = np.linalg.solve(block, eta[idx])
    info[np.ix_(idx, idx)] = block.real
    eta[idx] = block.real @ mean
    return np.sort(idx)


def eliminated_tail(info: np.ndarray, eta: np.ndarray, n_profile: int, n_active: int):
    """The profile nodes n_active..n_profile-1, eliminated exactly when they couple to
    the rest only through the first difference to node n_active - 1 (a real banded
    block): (link, first column of Lambda_TT^-1, Lambda_TT^-1 eta_T), or None when they
    couple to more (then the whole profile is solved)."""
    t = slice(n_active, n_profile)
    rows = info[t]
    block = rows[:, t]
    main, upper = np.diagonal(block), np.diagonal(block, 1)
    # (float views: `any` on complex entries converts each to bool first)
    if (rows[:, :n_active - 1].view(float).any() or rows[:, n_profile:].view(float).any()
            or block.imag.any() or np.triu(block.real, 2).any()):
        return None
    m = n_profile - n_active
    ab = np.zeros((2, m))
    ab[0, 1:] = upper.real
    ab[1] = main.real
    rhs = np.zeros((m, 2), complex)
    rhs[0, 0] = 1.0
    rhs[:, 1] = eta[t]
    x = sla.solveh_banded(ab, rhs, check_finite=False)
    return info[n_active - 1, n_active], x[:, 0], x[:, 1]


class KeptTail:
    """`eliminated_tail` kept from solve to solve while no change reaches the nodes it
    eliminated: the operations above return the unknowns they change, and `touch` with
    them drops the kept tail when one of them is among its nodes."""

    def __init__(self, n_profile: int):
        self.n_profile = n_profile
        self.value = None  # (n_active, tail) or None

    def get(self, info: np.ndarray, eta: np.ndarray, n_active: int):
        """(n_active, tail) of the information as it is (None: the nodes couple to more)."""
        if self.value is None or self.value[0] != n_active:
            tail = eliminated_tail(info, eta, self.n_profile, n_active)
            self.value = None if tail is None else (n_active, tail)
        return self.value

    def touch(self, idx) -> None:
        """The rows and columns of the unknowns `idx` (sorted; a slice: all) changed."""
        if self.value is None:
            return
        if isinstance(idx, slice):
            self.value = None
            return
        first = idx.searchsorted(self.value[0])   # the first at or below the tail's top
        if first < idx.size and idx[first] < self.n_profile:
            self.value = None

    def drop(self) -> None:
        """After a change `touch` does not see (a restore, a shift of eta)."""
        self.value = None
