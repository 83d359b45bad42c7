"""Reference solvers the estimators' structured solve is tested against (tests only).

`SparseLeastSquares`: general sparse weighted least squares (SuperLU in symmetric mode,
dense rows by Woodbury), real or complex, with covariance columns by one solve per
unknown -- the solver the estimators used before the chain + dense-block structure.
`reference_solve`: a `least_squares.LeastSquaresProblem` solved as one stacked real
system [y_east, y_north, s] by `SparseLeastSquares`, with the interface of
`least_squares.LeastSquaresSolution` (unknowns, cross, variance, covariance).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from glider_adcp_nav.errors import EstimationError

#: Right-hand sides solved at once when computing covariance columns; bounds memory at
#: n x 256 values per chunk.
_CHUNK = 256
#: Iterative refinement of the Woodbury solve: relative residual target and step limit.
_REFINE_TOL = 1e-12
_MAX_REFINEMENTS = 4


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



class ReferenceSolution:
    """`LeastSquaresSolution`'s interface over the stacked real solve."""

    def __init__(self, problem):
        a = sp.csr_matrix(problem.design)
        n, p = a.shape[1], problem.n_cross
        zero = sp.csr_matrix(a.shape)
        blocks = [[a, zero], [zero, a]]
        if p:   # a = ar + i ai: c a = (cr ar - ci ai) + i (ci ar + cr ai)
            c = problem.cross
            blocks[0].append(sp.csr_matrix(np.hstack([c.real, -c.imag])))
            blocks[1].append(sp.csr_matrix(np.hstack([c.imag, c.real])))
        stacked = sp.bmat(blocks).tocsr()
        self._ls = SparseLeastSquares(stacked, np.concatenate([problem.sigma] * 2))
        x = self._ls.solve(np.concatenate([problem.data[:, 0], problem.data[:, 1]]))
        self._n = n
        self.unknowns = np.column_stack([x[:n], x[n:2 * n]])
        self.cross = x[2 * n:]
        self.complex_cross = self.cross[:p] + 1j * self.cross[p:]
        self.cross_covariance = self._ls.covariance_columns(
            2 * n + np.arange(2 * p))[2 * n:] if p else np.zeros((0, 0))

    @property
    def complex_unknowns(self):
        return self.unknowns[:, 0] + 1j * self.unknowns[:, 1]

    def variance(self, indices):
        idx = np.asarray(indices, dtype=np.int64)
        return np.column_stack([self._ls.covariance_diagonal(idx),
                                self._ls.covariance_diagonal(idx + self._n)])

    def covariance(self, indices):
        idx = np.asarray(indices, dtype=np.int64)
        both = np.concatenate([idx, idx + self._n])
        return self._ls.covariance_columns(both)[both]


def reference_solve(problem) -> ReferenceSolution:
    """`least_squares.solve_least_squares` by the general sparse LU (tests only)."""
    return ReferenceSolution(problem)
