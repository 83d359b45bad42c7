"""Sparse weighted least squares with one factorisation reused, and its uncertainty.

`SparseLeastSquares` solves

    minimise  sum_i |(A x - d)_i|^2 / sigma_i^2  +  sum_j |(D x - e)_j|^2 / tau_j^2

for a sparse design A (rows of a few nonzeros each) and an optional handful of *dense*
rows D (e.g. a GPS displacement: the integral of every glider velocity). A and x may be
real or complex (u + i v: east and north in one unknown).

Method: the normal matrix N1 = A^H W A (W = diag 1/sigma^2) is assembled once in CSC and
factorised once with SuperLU in symmetric mode (minimum-degree ordering on A^T + A, no
pivoting: N1 is Hermitian positive definite, so this is a sparse LDL^H). The dense rows
are *not* added to N1 (each would make a dense block of N1 and destroy the fill
ordering); they enter through the Woodbury identity

    N^-1 = (N1 + D^H T D)^-1 = N1^-1 - Z (T^-1 + D Z)^-1 Z^H,   Z = N1^-1 D^H,

with Z computed once (one solve per dense row). Every later solve, covariance column or
functional variance reuses the same factor.

Uncertainty: the posterior covariance is N^-1 (for the given sigmas). Only what is asked
for is computed, never a dense inverse of N: `covariance_diagonal(indices)` solves N for
the unit vectors of the wanted unknowns, `functional_variance(L)` for the rows of L
(positions are linear functionals of velocities), in bounded chunks.

For complex unknowns with circular noise (independent east and north noise of equal
variance sigma^2, i.e. E|n|^2 = 2 sigma^2 per row written with weight 1/sigma^2), the
returned variances are the variance of *each* real component.

`ChainLeastSquares` (with `ChainLayout`) solves the same kind of problem (real design,
no dense rows) when the unknowns split into a banded chain and a small dense block, as
the global inverse's do: through `chain_solver.schur_solve`, with every variance from the
factors, and with low-rank (Woodbury) reweighting for IRLS.

`huber_weights` gives the IRLS weights of a Huber loss.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.linalg as sla
import scipy.sparse.linalg as spla

from ..errors import EstimationError
from .chain_solver import packed_rows, rows_by_part, schur_solve

#: Right-hand sides solved at once when computing covariance columns; bounds memory at
#: n x 256 values per chunk.
_CHUNK = 256
#: Iterative refinement of the Woodbury solve: relative residual target and step limit.
_REFINE_TOL = 1e-12
_MAX_REFINEMENTS = 4


def huber_weights(normalised_residual, threshold: float) -> np.ndarray:
    """IRLS weights of the Huber loss for residuals already divided by their sigma.

    w = 1 where |r| <= threshold, threshold / |r| beyond (the loss grows linearly, so an
    outlier's pull is bounded). `normalised_residual` may be complex (vector residual:
    the weight then depends on its magnitude, the same for east and north).
    """
    if not threshold > 0:
        raise ValueError(f"Huber threshold must be > 0, got {threshold!r}")
    r = np.abs(np.asarray(normalised_residual))
    w = np.ones_like(r, dtype=float)
    big = r > threshold
    w[big] = threshold / r[big]
    return w


class SparseLeastSquares:
    """Factorised weighted least-squares problem (see the module docstring).

    Args:
        design: sparse (r, n) matrix A.
        sigma: (r,) one-sigma error of each row of A (> 0).
        dense_rows: optional (q, n) dense matrix D of a few rows with many nonzeros.
        dense_sigma: (q,) one-sigma error of each dense row.

    Raises EstimationError when the sparse part is singular (the data do not determine
    every unknown without the dense rows) or the problem is otherwise degenerate.
    """

    def __init__(self, design, sigma, dense_rows=None, dense_sigma=None):
        a = sp.csr_matrix(design)
        self.n_unknowns = a.shape[1]
        sigma = np.asarray(sigma, dtype=float).ravel()
        if sigma.shape != (a.shape[0],) or not np.all(sigma > 0) or not np.all(np.isfinite(sigma)):
            raise EstimationError(f"row sigmas must be {a.shape[0]} finite values > 0")
        self.design = a
        self.row_weight = 1.0 / sigma ** 2
        self.complex = np.iscomplexobj(a.data)
        self.dtype = np.complex128 if self.complex else np.float64
        weighted_h = (a.conj().T.multiply(self.row_weight[None, :])).tocsr()
        self._weighted_h = weighted_h  # A^H W, for right-hand sides
        normal = (weighted_h @ a).tocsc()
        normal.sum_duplicates()
        self.normal_matrix = normal
        try:
            self._lu = spla.splu(normal, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                                 options={"SymmetricMode": True})
        except RuntimeError as exc:
            raise EstimationError(f"the least-squares system of {self.n_unknowns} unknowns "
                                  f"is singular: the data do not determine them ({exc})") from exc
        self._check_factor()
        if dense_rows is not None and np.size(dense_rows):
            d = np.atleast_2d(np.asarray(dense_rows, dtype=self.dtype if self.complex
                                         else np.result_type(dense_rows, float)))
            if d.shape[1] != self.n_unknowns:
                raise EstimationError(f"dense rows have {d.shape[1]} columns, "
                                      f"expected {self.n_unknowns}")
            if np.iscomplexobj(d) and not self.complex:
                raise EstimationError("complex dense rows with a real design")
            tau = np.asarray(dense_sigma, dtype=float).ravel()
            if tau.shape != (d.shape[0],) or not np.all(tau > 0):
                raise EstimationError(f"dense-row sigmas must be {d.shape[0]} values > 0")
            self.dense_rows = d
            self.dense_weight = 1.0 / tau ** 2
            self._z = self._solve1(d.conj().T)                       # N1^-1 D^H   (n, q)
            cap = np.diag(tau ** 2).astype(self.dtype) + d @ self._z  # T^-1 + D Z (q, q)
            self._cap = np.linalg.inv(cap)                           # q x q only
        else:
            self.dense_rows = None
            self.dense_weight = np.zeros(0)
            self._z = None
            self._cap = None

    # --- internals ------------------------------------------------------------------------
    def _check_factor(self):
        """SuperLU in symmetric mode does not pivot: a (numerically) singular N1 shows as
        a tiny or non-finite pivot rather than an exception."""
        u_diag = np.abs(self._lu.U.diagonal())
        n_diag = np.abs(self.normal_matrix.diagonal())
        scale = n_diag.max() if n_diag.size else 0.0
        if not np.all(np.isfinite(u_diag)) or scale == 0 or u_diag.min() < 1e-13 * scale:
            raise EstimationError(f"the least-squares system of {self.n_unknowns} unknowns "
                                  "is singular or nearly so: the data do not determine them")

    def _solve1(self, b):
        # SuperLU works column by column: Fortran order avoids a transposed copy.
        b = np.asarray(b, dtype=self.dtype, order="F")
        return self._lu.solve(b)

    # --- public ------------------------------------------------------------------------------
    def _woodbury(self, b):
        x = self._solve1(b)
        if self._z is not None:
            x = x - self._z @ (self._cap @ (self.dense_rows @ x))
        return x

    def apply_normal(self, x) -> np.ndarray:
        """N x, with N including the dense rows."""
        y = self.normal_matrix @ x
        if self.dense_rows is not None:
            dx = self.dense_rows @ x
            w = self.dense_weight if dx.ndim == 1 else self.dense_weight[:, None]
            y = y + self.dense_rows.conj().T @ (w * dx)
        return y

    def apply_inverse(self, b) -> np.ndarray:
        """N^-1 b for b of shape (n,) or (n, k), with N including the dense rows.

        With dense rows the Woodbury update cancels large terms when N1 alone barely
        determines some direction (e.g. the absolute level before the GPS rows), so
        the result is refined iteratively (x += N^-1 (b - N x)) to round-off.
        """
        b = np.asarray(b, dtype=self.dtype)
        x = self._woodbury(b)
        if self._z is None:
            return x
        scale = np.linalg.norm(b, axis=0) + 1e-300
        for _ in range(_MAX_REFINEMENTS):
            r = b - self.apply_normal(x)
            if np.all(np.linalg.norm(r, axis=0) <= _REFINE_TOL * scale):
                break
            x = x + self._woodbury(r)
        return x

    def rhs(self, data, dense_data=None) -> np.ndarray:
        """A^H W d (+ D^H T e): the normal-equation right-hand side(s)."""
        d = np.asarray(data)
        b = self._weighted_h @ d
        if self.dense_rows is not None:
            if dense_data is None:
                raise EstimationError("dense rows were given but no data for them")
            e = np.asarray(dense_data)
            w = self.dense_weight if e.ndim == 1 else self.dense_weight[:, None]
            b = b + self.dense_rows.conj().T @ (w * e)
        return b

    def solve(self, data, dense_data=None) -> np.ndarray:
        """Least-squares solution(s) for data (r,) or (r, k) (and dense data (q,) / (q, k))."""
        return self.apply_inverse(self.rhs(data, dense_data))

    def solve_with(self, data, extra) -> np.ndarray:
        """N^-1 [A^H W data, extra] (as `ChainLeastSquares.solve_with`)."""
        d = np.asarray(data)
        d2 = d[:, None] if d.ndim == 1 else d
        extra = np.asarray(extra).reshape(self.n_unknowns, -1)
        return self.apply_inverse(np.column_stack([self.rhs(d2), extra]))

    def solve_with_low_rank(self, data, extra):
        """`ChainLeastSquares.solve_with_low_rank`'s form of `solve_with`: this solver
        has no low-rank term (U has no columns)."""
        x = self.solve_with(data, extra)
        x = x[:, None] if x.ndim == 1 else x
        none = np.zeros((0, x.shape[1]))
        return x, none, none

    def low_rank_rows(self, indices) -> np.ndarray:
        return np.zeros((np.size(indices), 0))

    def low_rank_apply(self, w) -> np.ndarray:
        return np.zeros((self.n_unknowns,) + np.shape(w)[1:])

    def residuals(self, x, data) -> np.ndarray:
        """A x - d for the sparse rows."""
        return self.design @ x - np.asarray(data)

    def chi2(self, x, data, dense_data=None) -> float:
        """Weighted sum of squared residuals of all rows (per real component summed)."""
        r = self.residuals(x, data)
        total = float(np.sum(self.row_weight * np.abs(r) ** 2))
        if self.dense_rows is not None:
            rd = self.dense_rows @ x - np.asarray(dense_data)
            total += float(np.sum(self.dense_weight * np.abs(rd) ** 2))
        return total

    def covariance_columns(self, indices) -> np.ndarray:
        """(n, len(indices)) columns of the posterior covariance N^-1."""
        idx = np.asarray(indices, dtype=np.int64).ravel()
        out = np.empty((self.n_unknowns, idx.size), dtype=self.dtype)
        for start in range(0, idx.size, _CHUNK):
            cols = idx[start:start + _CHUNK]
            e = np.zeros((self.n_unknowns, cols.size), dtype=self.dtype, order="F")
            e[cols, np.arange(cols.size)] = 1.0
            out[:, start:start + cols.size] = self.apply_inverse(e)
        return out

    def covariance_diagonal(self, indices=None) -> np.ndarray:
        """Posterior variances of the unknowns `indices` (default all), real."""
        idx = np.arange(self.n_unknowns) if indices is None else \
            np.asarray(indices, dtype=np.int64).ravel()
        var = np.empty(idx.size)
        for start in range(0, idx.size, _CHUNK):
            cols = idx[start:start + _CHUNK]
            e = np.zeros((self.n_unknowns, cols.size), dtype=self.dtype, order="F")
            e[cols, np.arange(cols.size)] = 1.0
            x = self.apply_inverse(e)
            var[start:start + cols.size] = x[cols, np.arange(cols.size)].real
        return var

    def functional_variance(self, functionals) -> np.ndarray:
        """Posterior variance of each linear functional l_j^T x, rows l_j of `functionals`
        ((q, n), dense or sparse, real coefficients): diag(L N^-1 L^H)."""
        sparse_in = sp.issparse(functionals)
        L = sp.csr_matrix(functionals) if sparse_in else np.atleast_2d(functionals)
        q = L.shape[0]
        var = np.empty(q)
        for start in range(0, q, _CHUNK):
            block = L[start:start + _CHUNK]
            bt = block.conj().T.toarray(order="F") if sparse_in \
                else np.asfortranarray(np.asarray(block).conj().T)
            x = self.apply_inverse(bt)
            var[start:start + bt.shape[1]] = np.einsum("ij,ij->j", bt.conj(), x).real
        return var


def _csr_entries(a: sp.csr_matrix, rows) -> tuple[np.ndarray, np.ndarray]:
    """(positions in a.indices / a.data of the entries of `rows`, in row order; the
    number of entries of each row)."""
    start = a.indptr[rows]
    counts = a.indptr[np.asarray(rows) + 1] - start
    first = np.cumsum(counts) - counts             # each row's first output position
    return np.repeat(start - first, counts) + np.arange(int(counts.sum())), counts


def _csr_rows(a: sp.csr_matrix, rows) -> sp.csr_matrix:
    """a[rows] for a CSR matrix, from its arrays (scipy's row indexing costs more)."""
    idx, counts = _csr_entries(a, rows)
    indptr = np.concatenate([[0], np.cumsum(counts)])
    return sp.csr_matrix((a.data[idx], a.indices[idx], indptr), shape=(len(rows), a.shape[1]))


class ChainLayout:
    """The fixed structure of a least-squares problem whose normal matrix is a banded
    chain coupled to a small dense block (`ChainLeastSquares`), built once per design.

    Args:
        design: sparse real (r, n) matrix A.
        chain_order: indices of the chain unknowns in chain order (neighbours in time
            next to each other, so that A^T W A restricted to them is banded).
        dense_index: the other unknowns (few; they may couple to any chain unknown).

    Every row's entries pair up into the normal matrix; for each pair the layout keeps
    the product of the two coefficients, the row and where it lands (the lower band of
    the chain block C, the chain-dense coupling M, the dense block D). A new set of row
    weights then assembles C, M and D with one weighted bincount -- no sparse product.
    """

    def __init__(self, design, chain_order, dense_index):
        a = sp.csr_matrix(design)
        if np.iscomplexobj(a.data):
            raise EstimationError("ChainLayout needs a real design")
        a.sum_duplicates()
        self.design = a
        self.n_unknowns = a.shape[1]
        chain = np.asarray(chain_order, dtype=np.int64).ravel()
        dense = np.asarray(dense_index, dtype=np.int64).ravel()
        perm = np.concatenate([chain, dense])
        if perm.size != self.n_unknowns or perm.size and (
                perm.min() < 0 or perm.max() >= self.n_unknowns
                or np.bincount(perm, minlength=self.n_unknowns).max() != 1):
            raise EstimationError("chain and dense indices must split the unknowns exactly")
        self.chain, self.dense, self.perm = chain, dense, perm
        self.position = np.empty(self.n_unknowns, dtype=np.int64)  # old -> new index
        self.position[perm] = np.arange(self.n_unknowns)
        nc, nd = chain.size, dense.size
        self.n_chain, self.n_dense = nc, nd

        # Every unordered pair {e, f} of entries of the same row (e = f included): for
        # the rows of each length c, the c (c + 1) / 2 index pairs of triu(c) at once.
        counts = np.diff(a.indptr)
        first, second, row = [], [], []
        for c in np.unique(counts[counts > 0]).tolist():
            rows_c = np.flatnonzero(counts == c)
            p, q = np.triu_indices(c)
            base = a.indptr[rows_c][:, None]
            first.append((base + p[None, :]).ravel())
            second.append((base + q[None, :]).ravel())
            row.append(np.repeat(rows_c, p.size))
        cat = lambda parts: np.concatenate(parts) if parts else np.zeros(0, np.int64)  # noqa: E731
        first, second, row = cat(first), cat(second), cat(row)
        pe, pf = self.position[a.indices[first]], self.position[a.indices[second]]
        i, j = np.maximum(pe, pf), np.minimum(pe, pf)          # i >= j
        val = a.data[first] * a.data[second]
        band_pair = i < nc
        self.bandwidth = int((i - j)[band_pair].max(initial=0))
        bw1 = self.bandwidth + 1
        coupling_pair = (j < nc) & (i >= nc)
        # Coupling pattern in CSC order (column = dense index, sorted rows inside): the
        # distinct keys by marking them in the (dense x chain) key space (a few hundred
        # thousand flags, cheaper than sorting the pairs).
        keys = (i[coupling_pair] - nc) * nc + j[coupling_pair]
        mark = np.zeros(nd * nc, dtype=bool)
        mark[keys] = True
        unique_keys = np.flatnonzero(mark)
        slot = np.empty(nd * nc, dtype=np.int64)    # (only the marked entries are read)
        slot[unique_keys] = np.arange(unique_keys.size)
        coupling_slot = slot[keys]
        self._m_rows = unique_keys % nc
        self._m_indptr = np.searchsorted(unique_keys // nc, np.arange(nd + 1))
        n_band = bw1 * nc
        d0 = n_band + unique_keys.size
        # Band pairs land at (i - j) * nc + j, dense ones in D's lower triangle (mirrored
        # in `blocks`).
        target = np.where(band_pair, (i - j) * nc + j, d0 + (i - nc) * nd + (j - nc))
        target[coupling_pair] = n_band + coupling_slot
        self._target, self._row, self._val = target, row, val
        self._sizes = (n_band, unique_keys.size, nd * nd)

    def blocks(self, row_weight):
        """(C in lower band storage, M sparse (n_chain, n_dense), D dense) of A^T W A."""
        n_band, n_m, n_d = self._sizes
        buf = np.bincount(self._target, weights=row_weight[self._row] * self._val,
                          minlength=n_band + n_m + n_d)
        band = buf[:n_band].reshape(self.bandwidth + 1, self.n_chain)
        m = sp.csc_matrix((buf[n_band:n_band + n_m], self._m_rows, self._m_indptr),
                          shape=(self.n_chain, self.n_dense))
        low = buf[n_band + n_m:].reshape(self.n_dense, self.n_dense)
        d = low + np.tril(low, -1).T              # (the pairs filled the lower triangle)
        return band, m, d


class _LowRankColumns:
    """U = N0^-1 A_c^T for the rows c of a reweighting (`ChainLeastSquares`), kept
    implicit: n x c would be the largest array of every IRLS step, and U is needed only
    through A_c U, a few of its rows and products U w. With B = A_c^T = [B_c; B_d] in the
    solver's order (chain / dense), C = L L^T the chain block, Y = C^-1 M, S the Schur
    complement:
        U_d = S^-1 V,  V = B_d - Y^T B_c,      U_c = P - Y U_d,  P = C^-1 B_c,
        A_c U = B^T U = B_c^T P + V^T S^-1 V.
    B_c has one entry per down-weighted cell (its u_g node), so P is a few packed
    columns per part of the chain, and Y^T B_c takes rows of Y only."""

    def __init__(self, base: "ChainLeastSquares", rows):
        layout, sol, a = base.layout, base._solution, base.design
        self._layout, self._sol = layout, sol
        self.changed = np.asarray(rows, dtype=np.int64)
        c = self.changed.size
        idx, counts = _csr_entries(a, self.changed)
        pos = layout.position[a.indices[idx]]
        col = np.repeat(np.arange(c), counts)
        val = a.data[idx]
        nc = layout.n_chain
        chain = pos < nc
        self._entries = (pos, col, val)
        r_e, j_e, v_e = pos[chain], col[chain], val[chain]
        self.p, self.parts = sol.chain_solve_entries(r_e, j_e, v_e, c)
        v = np.zeros((layout.n_dense, c))
        np.add.at(v, (pos[~chain] - nc, col[~chain]), val[~chain])
        coupled = sol.coupled
        if coupled.size and r_e.size:
            yb = np.zeros((c, coupled.size))
            np.add.at(yb, j_e, sol._real_y_rows(r_e) * v_e[:, None])
            v[coupled] -= yb.T
        # V^T S^-1 V = W^T W, W = F^-1 V (S = F F^T): one triangular solve; U_d = F^-T W
        # only when rows of U are asked for (the last IRLS iteration's variances).
        self._w = sla.solve_triangular(sol.schur_factor, v, lower=True, check_finite=False)
        self._u_dense = None
        btu = self._w.T @ self._w
        for (_s0, _s1, cols), e in rows_by_part(r_e, self.parts):
            np.add.at(btu, (j_e[e][:, None], cols[None, :]),
                      v_e[e][:, None] * self.p[r_e[e], :cols.size])
        self.btu = btu

    @property
    def u_dense(self) -> np.ndarray:
        """U_d = S^-1 V (n_dense, c)."""
        if self._u_dense is None:
            self._u_dense = sla.solve_triangular(self._sol.schur_factor, self._w, lower=True,
                                                 trans="T", check_finite=False)
        return self._u_dense

    def rows(self, positions) -> np.ndarray:
        """U at the solver positions `positions` (chain rows, then dense indices)."""
        positions = np.asarray(positions, dtype=np.int64)
        nc = self._layout.n_chain
        out = np.empty((positions.size, self.changed.size))
        dense = positions >= nc
        out[dense] = self.u_dense[positions[dense] - nc]
        at = np.flatnonzero(~dense)
        if at.size:
            r = positions[at]
            chain = packed_rows(self.p, self.parts, r, self.changed.size)
            coupled = self._sol.coupled
            if coupled.size:
                chain -= self._sol._real_y_rows(r) @ self.u_dense[coupled]
            out[at] = chain
        return out

    def apply(self, w) -> np.ndarray:
        """U w = N0^-1 (B w) for w (c, k), in the unknowns' order."""
        pos, col, val = self._entries
        layout = self._layout
        b = np.zeros((layout.n_unknowns,) + w.shape[1:])
        np.add.at(b, pos, val.reshape((-1,) + (1,) * (w.ndim - 1)) * w[col])
        nc = layout.n_chain
        x_c, x_d = self._sol.solve(b[:nc], b[nc:])
        x = np.empty(b.shape)
        x[layout.chain] = x_c
        x[layout.dense] = x_d
        return x


class ChainLeastSquares:
    """Weighted least squares (real design, real or complex data) solved through the
    chain + dense-block structure of its normal matrix (`chain_solver.schur_solve`):
    the same interface as `SparseLeastSquares` without dense rows, the same solution,
    but the variances come from the banded and the small dense factors (a Takahashi
    recursion on the chain, the Schur complement's triangular inverse for the dense
    block) instead of one sparse solve per wanted unknown.

    `reweighted(sigma)` is the same problem with new row sigmas (IRLS). When few rows
    change (the Huber weights of the outlier cells), it keeps this factorisation N0 and
    adds the change as a low-rank term (Woodbury):
        N = N0 + A_c^T Delta A_c,   N^-1 = N0^-1 - U K^-1 U^T,
        U = N0^-1 A_c^T,   K = Delta^-1 + A_c U,
    Delta = diag of the weight changes of the rows c (negative for down-weighted rows;
    K is then negative definite and well conditioned as long as no row carries most
    of an unknown's information). U is kept implicit (`_LowRankColumns`), its columns
    for a superset of the rows serve later iterations, and `solve_with` reuses the
    base's solutions. (No iterative refinement: the inverse's
    normal matrix has a scaled condition number ~1e9-1e10 -- absolute positions known
    to metres, their steps to centimetres -- so any two factorisations agree only to
    ~1e-7 relative, and a refinement step does not change that.) With more changed rows
    than dense unknowns a fresh factorisation is cheaper and is made instead.

    Args:
        layout: `ChainLayout` of the design (reused while only the weights change).
        sigma: (r,) one-sigma error of each row (> 0).
        prime: optional (data, extra), the first `solve_with` arguments: solved with the
            factorisation itself, sharing its band pass (and kept for `solve_with`).
    """

    def __init__(self, layout: ChainLayout, sigma, _base: "ChainLeastSquares | None" = None,
                 prime=None):
        sigma = np.asarray(sigma, dtype=float).ravel()
        a = layout.design
        if sigma.shape != (a.shape[0],) or not np.all(sigma > 0) or not np.all(np.isfinite(sigma)):
            raise EstimationError(f"row sigmas must be {a.shape[0]} finite values > 0")
        self.layout = layout
        self.design = a
        self.n_unknowns = layout.n_unknowns
        self.row_weight = 1.0 / sigma ** 2
        if _base is not None:
            self._base_ls = _base
            self._low_rank(_base)
            return
        self._base_ls = None        # (not self: no reference cycle holding the factors)
        self._changed = np.zeros(0, dtype=np.int64)
        self._last_low_rank = None
        band, m, d = layout.blocks(self.row_weight)
        nc = layout.n_chain
        scale = max(float(band[0].max(initial=0.0)), float(np.diag(d).max(initial=0.0)))
        # `prime` = (data, extra): the first `solve_with` right-hand sides, solved with the
        # factorisation itself (one band pass shared with the Schur complement's columns)
        # and kept for `solve_with`.
        if prime is not None:
            d2, extra = self._rhs_columns(*prime)
            b = np.column_stack([self.rhs(d2), extra])[layout.perm]
            eta_c, eta_d = b[:nc], b[nc:]
        else:
            eta_c, eta_d = np.zeros(nc), np.zeros(layout.n_dense)
        self._solution = schur_solve(band, m, eta_c, d, eta_d,
                                     layout.bandwidth, block=max(layout.bandwidth, 1),
                                     chain_is_band=True)
        if prime is not None:
            x0 = np.empty((self.n_unknowns, b.shape[1]))
            x0[layout.chain] = self._solution.x_chain
            x0[layout.dense] = self._solution.x_dense
            self._solved = (d2.copy(), extra.copy(), x0)
        # Cholesky without pivoting succeeds on a numerically singular matrix with tiny
        # pivots: the same test as SparseLeastSquares.
        pivots = np.concatenate([self._solution.chain_factor[0] if nc else np.zeros(0),
                                 np.diag(self._solution.schur_factor)]) ** 2
        if scale == 0 or not np.all(np.isfinite(pivots)) or pivots.min() < 1e-13 * scale:
            raise EstimationError(f"the least-squares system of {self.n_unknowns} unknowns "
                                  "is singular or nearly so: the data do not determine them")

    @property
    def _base(self) -> "ChainLeastSquares":
        """The factorised problem a reweighting builds on (itself for a factorisation)."""
        return self if self._base_ls is None else self._base_ls

    def reweighted(self, sigma, prime=None) -> "ChainLeastSquares":
        """The same design with new row sigmas, reusing this factorisation when few rows
        change (class docstring); `prime` as in the constructor, for a new one."""
        base = self._base
        w = 1.0 / np.asarray(sigma, dtype=float).ravel() ** 2
        changed = np.count_nonzero(w != base.row_weight) if w.shape == base.row_weight.shape \
            else w.size
        if changed > max(64, self.layout.n_dense):
            return ChainLeastSquares(self.layout, sigma, prime=prime)
        return ChainLeastSquares(self.layout, sigma, _base=base)

    # --- low-rank reweighting ----------------------------------------------------------
    def _low_rank(self, base: "ChainLeastSquares"):
        self._solution = base._solution
        c = np.flatnonzero(self.row_weight != base.row_weight)
        self._changed = c
        if not c.size:
            return
        # U's columns for any superset of the rows serve (its columns `_lr_cols`): IRLS's
        # later row sets are nearly always subsets of the last (cells settle back to
        # weight 1), so one set of columns serves the iterations that follow. A set with
        # new rows gets columns of its own (not of the union: the sets shrink, and the
        # columns cost in proportion to their number).
        last = base._last_low_rank
        if last is None or not np.isin(c, last.changed).all():
            last = base._last_low_rank = _LowRankColumns(base, c)
        self._lr = last
        self._lr_cols = np.searchsorted(last.changed, c)
        self._lr_rows = None
        self._a_c = _csr_rows(self.design, c)
        delta = self.row_weight[c] - base.row_weight[c]
        k = np.diag(1.0 / delta) + last.btu[np.ix_(self._lr_cols, self._lr_cols)]
        try:
            self._k_inv = np.linalg.inv(k)
        except np.linalg.LinAlgError as exc:
            raise EstimationError("the reweighted least-squares system is singular: the "
                                  "down-weighted rows carried all the information on some "
                                  "unknown") from exc

    def _base_inverse(self, b) -> np.ndarray:
        """N0^-1 b with the factorisation of this (base) problem; b real."""
        bp = b[self.layout.perm]
        nc = self.layout.n_chain
        x_c, x_d = self._solution.solve(bp[:nc], bp[nc:])
        x = np.empty(b.shape)
        x[self.layout.chain] = x_c
        x[self.layout.dense] = x_d
        return x

    def _woodbury(self, b) -> np.ndarray:
        x = self._base._base_inverse(b)
        if self._changed.size:      # U K^-1 U^T b, U^T b = A_c N0^-1 b
            x = x - self.low_rank_apply(self._k_inv @ (self._a_c @ x))
        return x

    def apply_normal(self, x) -> np.ndarray:
        """N x = A^T W A x (with the current weights)."""
        ax = self.design @ x
        w = self.row_weight if ax.ndim == 1 else self.row_weight[:, None]
        return self.design.T @ (w * ax)

    # --- public ------------------------------------------------------------------------
    def rhs(self, data) -> np.ndarray:
        """A^T W d: the normal-equation right-hand side(s)."""
        d = np.asarray(data)
        w = self.row_weight if d.ndim == 1 else self.row_weight[:, None]
        return self.design.T @ (w * d)

    def apply_inverse(self, b) -> np.ndarray:
        """N^-1 b for b of shape (n,) or (n, k) (real; complex as two real solves)."""
        b = np.asarray(b)
        if np.iscomplexobj(b):
            return self.apply_inverse(b.real) + 1j * self.apply_inverse(b.imag)
        return self._woodbury(b)

    def solve_with(self, data, extra) -> np.ndarray:
        """N^-1 [A^T W data, extra]: least-squares solutions for real data (r,) or (r, p)
        and extra right-hand sides (n, q) that do not depend on the reweighted rows'
        weights (the TTW-scale coupling in the inverse). A reweighting of the base
        problem reuses the base's solutions X0 = N0^-1 [A^T W0 d, extra]: with
        A^T W d = A^T W0 d + A_c^T Delta d_c,
            N^-1 [A^T W d, extra] = X0 - U K^-1 (A_c X0 - [d_c, 0])
        (`solve_with_low_rank`), so an IRLS iteration needs no band solve of its own
        but the one that applies U."""
        d = np.asarray(data, dtype=float)
        x, z, _ = self.solve_with_low_rank(data, extra)
        x = x - self.low_rank_apply(z) if z.shape[0] else x.copy()   # (x may be kept)
        return x[:, 0] if d.ndim == 1 and x.shape[1] == 1 else x

    def solve_with_low_rank(self, data, extra):
        """`solve_with` as (X, Z, A_c X) with solve_with = X - U Z: X the base problem's
        solution, U = N0^-1 A_c^T the low-rank term's columns (never formed: their
        products `low_rank_apply`, their rows `low_rank_rows`), Z = K^-1 (A_c X -
        [d_c, 0]) (c rows, one per reweighted row). A caller that needs only the
        products of the solution with the extra columns E needs no U at all:
        E^T U = (A_c N0^-1 E)^T is the extra part of A_c X. X is the kept base
        solution: read it, do not write it."""
        d2, extra = self._rhs_columns(data, extra)
        base = self._base
        cached = getattr(base, "_solved", None)
        if cached is None or cached[0].shape != d2.shape or cached[1].shape != extra.shape \
                or not np.array_equal(cached[0], d2) or not np.array_equal(cached[1], extra):
            x0 = base._base_inverse(np.column_stack([base.rhs(d2), extra]))
            base._solved = cached = (d2.copy(), extra.copy(), x0)
        x0 = cached[2]
        c = self._changed
        if not c.size:
            none = np.zeros((0, x0.shape[1]))
            return x0, none, none
        a_c_x = self._a_c @ x0
        misfit = a_c_x.copy()
        misfit[:, :d2.shape[1]] -= d2[c]
        return x0, self._k_inv @ misfit, a_c_x

    def low_rank_apply(self, w) -> np.ndarray:
        """U w for w (c, k) (U of `solve_with_low_rank`): N0^-1 (A_c^T w), one solve of
        k columns; zeros without a low-rank term."""
        w = np.asarray(w, dtype=float)
        if not self._changed.size:
            return np.zeros((self.n_unknowns,) + w.shape[1:])
        full = np.zeros((self._lr.changed.size,) + w.shape[1:])
        full[self._lr_cols] = w
        return self._lr.apply(full)

    def low_rank_rows(self, indices) -> np.ndarray:
        """U[indices] of `solve_with_low_rank` (len(indices), c; read-only: the last
        rows asked for are kept); no columns without a low-rank term."""
        if not self._changed.size:
            return np.zeros((np.size(indices), 0))
        indices = np.asarray(indices, dtype=np.int64)
        last = self._lr_rows
        if last is None or not np.array_equal(last[0], indices):   # (asked for twice:
            last = self._lr_rows = (indices.copy(),                 # variance and scale)
                                    self._lr.rows(self.layout.position[indices])
                                    [:, self._lr_cols])
        return last[1]

    def solve(self, data) -> np.ndarray:
        return self.apply_inverse(self.rhs(data))

    def _rhs_columns(self, data, extra):
        d = np.asarray(data, dtype=float)
        return (d[:, None] if d.ndim == 1 else d,
                np.asarray(extra, dtype=float).reshape(self.n_unknowns, -1))

    def covariance_diagonal(self, indices=None) -> np.ndarray:
        """Posterior variances of the unknowns `indices` (default all): chain unknowns
        from diag(C^-1) + diag(Y S^-1 Y^T), dense ones from diag(S^-1), less the
        low-rank term diag(U K^-1 U^T) of a reweighting."""
        idx = np.arange(self.n_unknowns) if indices is None else \
            np.asarray(indices, dtype=np.int64).ravel()
        pos = self.layout.position[idx]
        nc = self.layout.n_chain
        var = np.empty(idx.size)
        in_chain = pos < nc
        if in_chain.any():
            var[in_chain] = self._solution.chain_covariance_diagonal(pos[in_chain])
        if (~in_chain).any():
            var[~in_chain] = self._solution.dense_covariance_diagonal()[pos[~in_chain] - nc]
        if self._changed.size:
            u = self.low_rank_rows(idx)
            var -= np.sum((u @ self._k_inv) * u, axis=1)     # diag(U K^-1 U^T)
        return var
