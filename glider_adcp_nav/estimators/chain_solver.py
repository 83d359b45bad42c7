"""Solver for a banded chain of states coupled to a small dense block (`schur_solve`).

The normal equations of the state-space model (`statespace`, `sliding_window`) are

    [[C, M], [M^H, D]] [x_c; x_d] = [eta_c; eta_d]

with C the information of the time nodes' states -- block tridiagonal (2 x 2 complex
blocks [p, v], real in practice), stored as a band of 3 sub-diagonals -- D the small
dense block of the profile and TTW scale (plus, in the window, the oldest state) and M
their coupling (few columns per time node). `schur_solve` factorises C once (banded
Cholesky), forms the Schur complement S = D - M^H C^-1 M and factorises it (dense
Cholesky), so that:
- the solution costs O(n_c n_d) banded work plus O(n_d^3);
- the dense block's covariance is S^-1, read from the inverse of S's triangular factor;
- chain variances are diag(C^-1) plus diag(Y S^-1 Y^H), Y = C^-1 M -- never a dense
  inverse of the full matrix. diag(C^-1) comes from forward solves of unit vectors for
  a few rows, or from a block Takahashi recursion on the band factor for many.
A real band factor solves complex right-hand sides as real columns (only the columns
with an imaginary part pay for it).

The global inverse (`inverse`, via `linalg.ChainLeastSquares`) has the same shape with
real coefficients: its chain is [u_g, X] per time node (second differences of u_g reach
two nodes, so C is block tridiagonal in blocks of two nodes, `block=4`), its dense block
the profile node(s); an all-real system is solved in real arithmetic throughout, for
several right-hand sides at once, and `SchurSolution.solve` reuses the factors for more.
The inverse of the Schur factor (for variances) is formed on first use only. A chain
that falls apart into independent parts (`chain_segments`) is solved part by part, each
against the dense columns it touches only. The callers make such parts on purpose
(`separator_blocks`): a separator node every few hundred nodes joins the dense block, and
each part then meets only the profile nodes of its own depths (one-way dissection).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ..errors import EstimationError


@dataclass
class SchurSolution:
    """Solution of [[C, M], [M^H, D]] [x_c; x_d] = [eta_c; eta_d] (see `schur_solve`)."""

    x_chain: np.ndarray
    x_dense: np.ndarray
    chain_factor: np.ndarray      # lower band Cholesky factor of C
    coupled: np.ndarray           # dense indices with nonzero coupling to the chain
    y: np.ndarray                 # Y = C^-1 M[:, coupled], or Re Y (see y_imag_cols)
    schur_factor: np.ndarray      # lower Cholesky factor of the Schur complement
    coupling_h: object = None     # M[:, coupled]^H (sparse or dense), for `solve`
    block: int = 2                # C is block tridiagonal in blocks of this size
    # With a real chain factor, Y is real except in the few columns whose coupling has
    # an imaginary part (the state-space TTW scale's): then `y` holds Re Y (real, C
    # order), `y_imag` the imaginary parts of the columns `y_imag_cols` only.
    y_imag_cols: np.ndarray | None = None
    y_imag: np.ndarray | None = None
    # With a block-diagonal chain (`chain_segments`): [(start, stop, columns of Y that
    # are nonzero in those rows)]; Y is zero outside these blocks, and `y` holds them
    # *packed* (`_solve_by_parts`): rows start:stop, the part's columns in its first
    # len(columns) columns (`y_imag` is not packed: few columns).
    segments: list | None = None
    _factor_inv: np.ndarray | None = field(default=None, repr=False)
    _chain_inv_diag: np.ndarray | None = field(default=None, repr=False)
    _dense_var: np.ndarray | None = field(default=None, repr=False)
    # Runs of consecutive parts solved together (`part_groups`), [(first row, stop)).
    groups: list | None = None
    # Blocked solvers of the chain's factor, by group index (None: the whole chain).
    _band_solvers: dict = field(default_factory=dict, repr=False)

    @property
    def schur_factor_inv(self) -> np.ndarray:
        """Inverse of the Schur complement's factor (lower triangular; computed on first
        use: an IRLS loop that only needs solutions never pays for it)."""
        if self._factor_inv is None:
            low = self.schur_factor
            trtri = sla.lapack.ztrtri if np.iscomplexobj(low) else sla.lapack.dtrtri
            inv, info = trtri(low, lower=1)
            if info != 0:
                raise EstimationError("singular Schur complement in the structured solve")
            # trtri leaves the (zero) strict upper triangle as it is: inv is triangular.
            self._factor_inv = inv
        return self._factor_inv

    def solve(self, eta_chain, eta_dense):
        """(x_chain, x_dense) for further right-hand sides ((n_c,) / (n_c, r) and the
        dense part alike), reusing both factors. The chain part is C^-1 (eta_c - M x_d),
        a second band solve: O(n_c bandwidth r), cheaper than the product Y x_d
        (O(n_c n_d r)) when the dense block has hundreds of unknowns."""
        eta_chain = np.asarray(eta_chain)
        y_eta = self._chain_solve(eta_chain)
        rhs_d = np.array(eta_dense, dtype=np.result_type(eta_dense, self.schur_factor,
                                                         y_eta))
        if self.coupled.size:
            rhs_d[self.coupled] -= self.coupling_h @ y_eta
        x_d = sla.cho_solve((self.schur_factor, True), rhs_d, check_finite=False)
        if not (self.y.shape[0] and self.coupled.size):
            return y_eta, x_d
        if self.segments is not None or self.y.shape[1] <= 2 * self.chain_factor.shape[0]:
            return y_eta - self._y_times(x_d[self.coupled]), x_d
        x_c = self._chain_solve(eta_chain - self.coupling_h.T.conj() @ x_d[self.coupled])
        return x_c, x_d

    def _y_times(self, v):
        """Y v."""
        if self.y_imag_cols is None:
            return self._real_y_times(v)
        v = np.asarray(v)
        # (a real Y times a complex v as two real products: no complex copy of Y)
        out = self._real_y_times(v.real) + 1j * self._real_y_times(v.imag) \
            if np.iscomplexobj(v) else self._real_y_times(v)
        if self.y_imag_cols.size:
            out = out + 1j * (self.y_imag @ v[self.y_imag_cols])
        return out

    def _real_y_times(self, v):
        """(Re) Y v; with a chain in parts, each part's rows times its own columns only
        (Y is zero elsewhere)."""
        if self.segments is None:
            return self.y @ v
        v = np.asarray(v)
        out = np.zeros((self.y.shape[0],) + v.shape[1:], np.result_type(self.y, v))
        for s0, s1, cols in self.segments:
            if cols.size:
                out[s0:s1] = self.y[s0:s1, :cols.size] @ v[cols]
        return out

    def _real_y_rows(self, rows) -> np.ndarray:
        """(Re) Y[rows], every coupled column (unpacked)."""
        rows = np.asarray(rows)
        if self.segments is None:
            return self.y[rows]
        return packed_rows(self.y, self.segments, rows, self.coupled.size)

    def _y_rows(self, rows) -> np.ndarray:
        """Y[rows] (complex when Y is stored in parts)."""
        y = self._real_y_rows(rows)
        if self.y_imag_cols is None:
            return y
        out = y.astype(complex)
        out[:, self.y_imag_cols] += 1j * self.y_imag[rows]
        return out

    #: Up to this many columns a chain solve is one banded solve of the whole chain
    #: (LAPACK, column by column): packing them by part would cost more than it saves.
    FEW_COLUMNS = 4

    def _chain_solve(self, rhs):
        """C^-1 rhs. With a block-diagonal chain (`segments`) each part solves only the
        columns that are nonzero on it (a unit vector at one node, as the low-rank IRLS
        update's columns are, touches one part only), packed (`chain_solve_entries`)."""
        if self.segments is not None and np.isrealobj(rhs) and rhs.ndim == 2 and \
                rhs.shape[1] > self.FEW_COLUMNS:
            rows, cols = np.nonzero(rhs)
            x, parts = self.chain_solve_entries(rows, cols, rhs[rows, cols], rhs.shape[1])
            return _packed_columns(x, parts, 0, rhs.shape[1])
        return self._band_solve(rhs)

    def chain_solve_entries(self, rows, cols, vals, n_cols):
        """C^-1 B for a real B (n_c, n_cols) of few entries: `vals` at (`rows`, `cols`),
        no position twice.
        Returns (X packed, [(start, stop, columns)]) as `_solve_by_parts`: in each part
        of the chain (the whole chain when it has none) its columns of X, those with an
        entry there, lead in that order (X is zero elsewhere)."""
        rows, cols = np.asarray(rows, np.int64), np.asarray(cols, np.int64)
        n = self.chain_factor.shape[1]
        bounds = [(0, n)] if self.segments is None else \
            [(s0, s1) for s0, s1, _c in self.segments]
        packed, parts, _part, _local = _pack_entries(bounds, rows, cols, vals, n_cols)
        if not packed.shape[1]:
            return packed, parts
        if self.segments is None:
            return self._band_solve(packed), parts
        return _solve_packed(self.chain_factor, packed, parts, self.groups,
                             self._band_solvers), parts

    def _band_solve(self, rhs):
        """C^-1 rhs over the whole chain, blocked for many real columns (the blocked
        solver of the whole chain is kept under the key None)."""
        factor = self.chain_factor
        if np.isrealobj(factor) and np.isrealobj(rhs) and factor.shape[1] and \
                rhs.ndim == 2 and rhs.shape[1] >= BlockedBandSolver.MIN_COLUMNS:
            if None not in self._band_solvers:
                self._band_solvers[None] = BlockedBandSolver(factor)
            return self._band_solvers[None].solve(rhs)
        return band_solve(factor, rhs)

    #: Up to this many chain variances come from forward solves of their unit vectors
    #: (diag(C^-1)_r = |L^-1 e_r|^2, part by part); more, from the Takahashi recursion
    #: over the whole chain (~2-4 ms on a full dive, ~0.3 ms for 70 rows this way).
    FEW_ROWS = 128

    def _chain_inverse_diagonal_at(self, rows) -> np.ndarray:
        """diag(C^-1)[rows] as |L^-1 e_r|^2 (C = L L^H), each part of the chain alone."""
        factor = self.chain_factor
        parts = self.segments or [(0, factor.shape[1], None)]
        trsv = sla.lapack.ztbtrs if np.iscomplexobj(factor) else sla.lapack.dtbtrs
        out = np.zeros(rows.size)
        for (_s0, s1, _cols), sel in rows_by_part(rows, parts):
            # L^-1 e_r is zero above r: solve from the part's first wanted row on.
            first = int(rows[sel].min())
            e = np.zeros((s1 - first, sel.size), factor.dtype)
            e[rows[sel] - first, np.arange(sel.size)] = 1.0
            z, info = trsv(factor[:, first:s1], e, uplo="L")
            if info != 0:
                raise EstimationError("singular chain factor in the structured solve")
            out[sel] = np.sum(np.abs(z) ** 2, axis=0)
        return out

    def dense_covariance_diagonal(self) -> np.ndarray:
        """diag(S^-1) (computed once)."""
        if self._dense_var is None:
            li = self.schur_factor_inv
            self._dense_var = np.einsum("ij,ij->j", li.conj(), li).real
        return self._dense_var

    def dense_covariance(self, idx) -> np.ndarray:
        li = self.schur_factor_inv[:, idx]
        return li.conj().T @ li

    def chain_covariance_block(self, rows) -> np.ndarray:
        """Covariance of the chain unknowns `rows` (a few): (C^-1 + Y S^-1 Y^H)[rows, rows]."""
        rows = np.asarray(rows)
        n = self.chain_factor.shape[1]
        e = np.zeros((n, rows.size), complex)
        e[rows, np.arange(rows.size)] = 1.0
        cinv = band_solve(self.chain_factor, e)[rows]
        if self.coupled.size:
            yk = self._y_rows(rows)
            sk = self.dense_covariance(self.coupled)
            cinv = cinv + yk @ sk @ yk.conj().T
        return cinv

    def chain_covariance_diagonal(self, rows) -> np.ndarray:
        """Variances of chain unknowns `rows` (any number): diag(C^-1) from forward
        solves (up to `FEW_ROWS` rows) or the block Takahashi recursion on the banded
        factor, plus diag(Y S^-1 Y^H) by a triangular solve."""
        rows = np.asarray(rows)
        if self._chain_inv_diag is None and rows.size <= self.FEW_ROWS:
            d = self._chain_inverse_diagonal_at(rows)
        else:
            if self._chain_inv_diag is None:
                self._chain_inv_diag = block_chain_inverse_diagonal(self.chain_factor,
                                                                    self.block)
            d = self._chain_inv_diag[rows]
        if self.coupled.size and self.y_imag_cols is not None:
            return d + self._parts_quadratic_diagonal(rows)
        if self.coupled.size and self.segments is not None:
            return d + self._segmented_quadratic_diagonal(rows)
        if self.coupled.size and np.isrealobj(self.y) and np.isrealobj(self.schur_factor):
            # All real (the inverse's shared east/north system): W = Linv^H is upper
            # triangular on the coupled block when every dense index is coupled.
            y = np.asfortranarray(self.y[rows])
            if self.coupled.size == self.schur_factor.shape[0]:
                z = sla.blas.dtrmm(1.0, np.asfortranarray(self.schur_factor_inv.T), y,
                                   side=1, lower=0)
            else:
                z = y @ self.schur_factor_inv[:, self.coupled].T
            return d + np.einsum("ij,ij->i", z, z)
        if self.coupled.size:
            # S = L L^H on the coupled block only matters through Y; with Y = C^-1 M_K,
            # diag(Y Sigma_KK Y^H) = |Y Linv[:, K]^H|^2 summed over the dense index.
            # Columns of Y that are real (the profile's, when C is real) multiply as
            # real matrices: half the flops of a complex product.
            y = self.y[rows]
            w = self.schur_factor_inv[:, self.coupled].conj().T
            cplx = np.any(y.imag != 0, axis=0)
            n_real = int(np.sum(~cplx))
            if self.coupled.size == w.shape[1] and not cplx[:n_real].any():
                # Every dense index is coupled (the batch): W = Linv^H is upper
                # triangular and the complex columns trail, so the real block is a
                # triangular product (half the flops again).
                yr = np.asfortranarray(y[:, :n_real].real)
                wr = np.asfortranarray(w[:n_real, :n_real].real)
                wi = np.asfortranarray(w[:n_real, :n_real].imag)
                z = np.empty((y.shape[0], w.shape[1]), complex)
                z[:, :n_real] = sla.blas.dtrmm(1.0, wr, yr, side=1, lower=0)
                z[:, :n_real] += 1j * sla.blas.dtrmm(1.0, wi, yr, side=1, lower=0)
                z[:, n_real:] = y[:, :n_real].real @ w[:n_real, n_real:]
                z += y[:, n_real:] @ w[n_real:]
            else:
                yr = np.ascontiguousarray(y[:, ~cplx].real)
                z = (yr @ w[~cplx].real) + 1j * (yr @ w[~cplx].imag) + y[:, cplx] @ w[cplx]
            d = d + np.sum(z.real ** 2 + z.imag ** 2, axis=1)
        return d.real


    def _segmented_quadratic_diagonal(self, rows) -> np.ndarray:
        """diag(Y S^-1 Y^T)[rows] for a block-diagonal chain: the rows of each part see
        only its columns J of Y, so only the covariance block Sigma_JJ = Linv_J^T Linv_J
        enters (Linv_J: those columns of the Schur factor's inverse). For a few rows,
        |Linv_J y_r|^2 directly; for many, through Sigma_JJ's Cholesky factor F
        (|y_r F|^2: |J|^2 per row instead of n_dense |J|)."""
        rows = np.asarray(rows)
        out = np.zeros(rows.size)
        li = self.schur_factor_inv[:, self.coupled]
        for (_s0, _s1, cols), sel in rows_by_part(rows, self.segments):
            if not cols.size:
                continue
            lj = li[:, cols]
            y = self.y[rows[sel], :cols.size]             # (packed)
            if sel.size * li.shape[0] < cols.size * (li.shape[0] + cols.size):
                z = y @ lj.T
            else:
                z = y @ np.linalg.cholesky(lj.T @ lj)     # Sigma_JJ = F F^T
            out[sel] = np.einsum("ij,ij->i", z, z)
        return out

    def _parts_quadratic_diagonal(self, rows) -> np.ndarray:
        """diag(Y S^-1 Y^H)[rows] with Y in parts (Re Y, Im Y on the columns H):
        |Y W|^2 summed over columns, W = Linv[:, coupled]^H. W's imaginary part lives in
        few columns (S is real but for the rows/columns of the TTW scale, so Linv is
        complex only in those rows): real products carry almost everything, and W is
        upper triangular when every dense index is coupled (a triangular product)."""
        w = self.schur_factor_inv[:, self.coupled].conj().T
        yr = np.asfortranarray(self._real_y_rows(rows))
        wr = np.asfortranarray(w.real)
        if self.coupled.size == w.shape[1]:
            zr = sla.blas.dtrmm(1.0, wr, yr, side=1, lower=0)
        else:
            zr = yr @ wr
        zi = np.zeros_like(zr)
        ci = np.flatnonzero(np.any(w.imag != 0, axis=0))
        if ci.size:
            zi[:, ci] = yr @ w.imag[:, ci]
        h = self.y_imag_cols
        if h.size:
            # i Im(Y)_H W[H] = -Im(Y)_H Im W[H] + i Im(Y)_H Re W[H]
            yi = self.y_imag[rows]
            zr -= yi @ w.imag[h]
            zi += yi @ w.real[h]
        return np.einsum("ij,ij->i", zr, zr) + np.einsum("ij,ij->i", zi, zi)


def _to_lower_band(c_dense_or_sparse, bandwidth: int) -> np.ndarray:
    """LAPACK lower band storage ab[i, j] = C[j + i, j] of a Hermitian banded matrix."""
    if sp.issparse(c_dense_or_sparse):
        c = c_dense_or_sparse.tocoo()
        n = c.shape[0]
        ab = np.zeros((bandwidth + 1, n), complex)
        keep = (c.row >= c.col) & (c.row - c.col <= bandwidth)
        np.add.at(ab, (c.row[keep] - c.col[keep], c.col[keep]), c.data[keep])
        return ab
    c = np.asarray(c_dense_or_sparse)
    n = c.shape[0]
    ab = np.zeros((bandwidth + 1, n), complex)
    for i in range(min(bandwidth + 1, n)):
        ab[i, :n - i] = np.diagonal(c, -i)
    return ab


def band_solve(factor: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """C^-1 rhs from the lower band Cholesky factor of C. A real factor with a complex
    right-hand side solves the real parts, and the imaginary parts of only the columns
    that have any, as real columns (the profile columns of the state coupling are real:
    only the TTW-scale column and the data are complex -- half the work)."""
    rhs = np.asarray(rhs)
    if not (np.isrealobj(factor) and np.iscomplexobj(rhs)):
        return sla.cho_solve_banded((factor, True), rhs, check_finite=False)
    vector = rhs.ndim == 1
    r2 = rhs[:, None] if vector else rhs
    return _band_solve_parts(factor, r2.real, r2.imag,
                             np.flatnonzero(np.any(r2.imag != 0, axis=0)), vector)


class BlockedBandSolver:
    """C^-1 B for many real right-hand sides from C's real lower band Cholesky factor L.

    LAPACK's banded solve (dpbtrs) runs one column at a time through a strictly
    sequential recurrence. Here L is cut into diagonal blocks of `block` rows (>= the
    bandwidth w): it is block bidiagonal, and the block below the diagonal is nonzero
    only in its top-right w x w corner. The forward solve L z = b is then
        z_b = L_bb^-1 b_b - G_b t_{b-1},   G_b = L_bb^-1[:, :w] corner_b,
    with t_{b-1} the last w rows of z_{b-1}: the block inverses apply to every block
    at once (one batched product), and only the w-row tails t_b recur; the backward
    solve L^T x = z likewise with the first w rows. Each recurrence is itself a unit
    triangular banded system of nb * w unknowns, solved by LAPACK (dtbtrs). The result
    equals the banded solve up to rounding (the diagonal blocks are inverted explicitly:
    triangular, of a Cholesky factor), and it is several times faster for tens to
    hundreds of columns (LAPACK's dpbtrs is faster below `MIN_COLUMNS` columns).
    """

    MIN_COLUMNS = 16
    CHUNK = 192   # one pass for the state space's ~160 columns: 48.8 -> 41.4 ms (A/B)

    def __init__(self, factor: np.ndarray, block: int = 24):
        factor = np.asarray(factor, dtype=float)
        w = factor.shape[0] - 1
        n = factor.shape[1]
        bs = max(block, w, 1)
        nb = -(-n // bs)
        padded = np.zeros((w + 1, nb * bs))
        for i in range(w + 1):        # (band storage past the matrix end is unused)
            padded[i, :max(n - i, 0)] = factor[i, :max(n - i, 0)]
        padded[0, n:] = 1.0           # identity padding, uncoupled
        blocks = bs * np.arange(nb)[:, None]
        diag = np.zeros((nb, bs, bs))
        r, c = _band_pattern(bs, w)                     # L[b*bs + r, b*bs + c]
        diag[:, r, c] = padded[r - c, blocks + c]
        corner = np.zeros((max(nb - 1, 0), w, w))
        r, c = np.triu_indices(w)     # L[b*bs + r, b*bs - w + c], offset r + w - c <= w
        corner[:, r, c] = padded[r + w - c, blocks[1:] - w + c]
        # The diagonal blocks are lower triangular: LAPACK's triangular inverse, block by
        # block, is ~3.5x faster than numpy's batched general inverse (23 blocks of 24).
        inv = np.empty_like(diag)
        trtri = sla.lapack.dtrtri
        for b in range(nb):
            inv[b], info = trtri(diag[b], lower=1)
            if info != 0:
                raise EstimationError("singular chain factor in the structured solve")
        self.n, self.w, self.bs, self.nb = n, w, bs, nb
        self.inv = inv
        self.inv_t = np.ascontiguousarray(np.swapaxes(inv, 1, 2))
        self.g = inv[1:, :, :w] @ corner                              # forward coupling
        self.h = self.inv_t[:-1, :, bs - w:] @ np.swapaxes(corner, 1, 2)  # backward
        # The w-row recurrences t_b + G_b t_{b-1} = a_b (forward, G_b the last w rows
        # of g) and h_b + H_b h_{b+1} = c_b (backward, H_b the first w rows of h) are
        # unit triangular banded systems of nb * w unknowns (bandwidth 2w - 1): one
        # LAPACK call each (dtbtrs) instead of a Python loop over the blocks.
        if w and nb > 1:
            kd = 2 * w - 1
            fwd = np.zeros((kd + 1, nb * w))
            bwd = np.zeros((kd + 1, nb * w))
            fwd[0] = bwd[kd] = 1.0
            g_tail, h_head = self.g[:, bs - w:], self.h[:, :w]
            i, j = (a.ravel() for a in np.indices((w, w)))
            col = w * np.arange(nb - 1)[:, None] + j
            # forward: row b*w + i, column (b-1)*w + j, lower storage ab[r-c, c]
            fwd[w + i - j, col] = g_tail[:, i, j]
            # backward: row b*w + i, column (b+1)*w + j, upper ab[kd+r-c, c]
            bwd[kd - (w + j - i), col + w] = h_head[:, i, j]
            self._fwd, self._bwd = fwd, bwd

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        rhs = np.asarray(rhs, dtype=float)
        vector = rhs.ndim == 1
        b2 = rhs[:, None] if vector else rhs
        if b2.shape[1] > self.CHUNK:
            # Bounded working set: a thousand-node chain times a few hundred columns
            # leaves the cache, which costs more than the extra loop passes.
            out = np.empty(b2.shape)
            for i in range(0, b2.shape[1], self.CHUNK):
                out[:, i:i + self.CHUNK] = self._solve(b2[:, i:i + self.CHUNK])
            return out
        out = self._solve(b2)
        return out[:, 0] if vector else out

    def _solve(self, b2: np.ndarray) -> np.ndarray:
        n, w, bs, nb = self.n, self.w, self.bs, self.nb
        r = b2.shape[1]
        x = np.zeros((nb * bs, r))
        x[:n] = b2
        z = self.inv @ x.reshape(nb, bs, r)
        if w and nb > 1:
            tails = sla.lapack.dtbtrs(self._fwd, z[:, bs - w:].reshape(nb * w, r),
                                      uplo="L", diag="U")[0]
            z[1:] -= self.g @ tails.reshape(nb, w, r)[:-1]
        y = self.inv_t @ z
        if w and nb > 1:
            heads = sla.lapack.dtbtrs(self._bwd, y[:, :w].reshape(nb * w, r),
                                      uplo="U", diag="U")[0]
            y[:-1] -= self.h @ heads.reshape(nb, w, r)[1:]
        return y.reshape(nb * bs, r)[:n]


@functools.lru_cache(maxsize=16)
def _band_pattern(bs: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """(rows, columns) of the lower band of width w inside a bs x bs block (cached:
    read-only)."""
    r, c = np.tril_indices(bs)
    keep = r - c <= w
    return r[keep], c[keep]


def _subtract_coupled(dense, coupled, update):
    """dense[coupled, coupled] -= update, without the fancy indexing when every dense
    index is coupled (the inverse's profile nodes all are)."""
    if coupled.size == dense.shape[0]:      # (coupled is sorted and unique: arange)
        dense -= update
    else:
        dense[np.ix_(coupled, coupled)] -= update


def _band_solve_parts(factor, real, imag, cplx, vector=False):
    """band_solve of real + i imag where only the columns `cplx` have imaginary parts."""
    k = real.shape[1]
    stacked = np.empty((real.shape[0], k + cplx.size), order="F")
    stacked[:, :k] = real
    stacked[:, k:] = imag[:, cplx]
    x = sla.cho_solve_banded((factor, True), stacked, check_finite=False,
                             overwrite_b=True)
    out = np.zeros((real.shape[0], k), complex)
    out.real = x[:, :k]
    out.imag[:, cplx] = x[:, k:]
    return out[:, 0] if vector else out


def schur_solve(chain, coupling, eta_chain, dense, eta_dense, bandwidth: int = 3, *,
                block: int = 2, chain_is_band: bool = False) -> SchurSolution:
    """Solve the Hermitian positive-definite system [[C, M], [M^H, D]] x = eta.

    C (n_c square) is banded (the state chain; dense or sparse input, `bandwidth`
    sub-diagonals; or, with `chain_is_band`, already in LAPACK lower band storage
    (bandwidth + 1, n_c)), block tridiagonal in blocks of `block` unknowns (for the
    chain variances), M (n_c x n_d, sparse or dense) couples it to the dense block D
    (n_d square, the profile and TTW scale). For a real system eta may have
    several columns ((n, r)).
    Cost O(n_c n_d (bandwidth + |coupled|) + n_d^3): one banded Cholesky of C, one
    dense Cholesky of S = D - M^H C^-1 M. When C, M, D and eta are all real the whole
    solve is real (4x cheaper than complex).
    Raises EstimationError when the system is not positive definite.
    """
    all_real = not any(np.iscomplexobj(v.data if sp.issparse(v) else np.asarray(v))
                       for v in (chain, coupling, eta_chain, dense, eta_dense))
    if all_real:
        return _schur_solve_real(chain, coupling, eta_chain, dense, eta_dense, bandwidth,
                                 block, chain_is_band)
    n_c = chain.shape[0]
    dense = np.array(dense, dtype=complex)
    rhs_d = np.array(eta_dense, dtype=complex)
    segment_cols = None
    grouped = (None, {})      # (part groups, blocked solvers by group; None: whole chain)
    y_parts = (None, None)
    try:
        if n_c:
            band = np.asarray(chain, complex) if chain_is_band else \
                _to_lower_band(chain, bandwidth)
            if not np.any(band.imag):
                # The state block is real (every state row has real coefficients): real
                # arithmetic is ~4x cheaper than complex.
                band = band.real
            factor = sla.cholesky_banded(band, lower=True, check_finite=False)
            if sp.issparse(coupling) and np.isrealobj(factor):
                m = sp.csc_matrix(coupling)
                m.eliminate_zeros()
                coupled = np.flatnonzero(np.diff(m.indptr) > 0)
                mk = m[:, coupled]
                mk_h = mk.conj().T.tocsr()  # sparse: M^H Y costs nnz(M) x |coupled|
                # Real and imaginary parts as real columns; only the columns with an
                # imaginary part (the TTW scale's, the data) solve it. One real solve
                # of [Re M_K, Re eta, Im M_K[:, H], Im eta] (H: columns with an
                # imaginary part), blocked when there are many columns.
                nk = coupled.size
                has_imag = np.zeros(0, np.int64) if nk == 0 else np.flatnonzero(
                    np.add.reduceat(np.abs(mk.data.imag), mk.indptr[:-1]) > 0)
                nh = has_imag.size
                eta_c = np.asarray(eta_chain)
                segments = chain_segments(band)
                parts = None
                if len(segments) > 1:
                    # (sparse: each part densifies only its own nonzero columns)
                    stacked = sp.hstack([mk.real, sp.csc_matrix(eta_c.real[:, None]),
                                         mk[:, has_imag].imag,
                                         sp.csc_matrix(eta_c.imag[:, None])]).tocsr()
                    sol, gram, grouped, parts = _solve_by_parts(factor, segments,
                                                                stacked)
                    segment_cols = [(s0, s1, c[c < nk]) for s0, s1, c in parts]
                    # Y packed (each part's coupled columns lead); the rest unpacked
                    y = sol
                    y_parts = (has_imag, _packed_columns(sol, parts, nk + 1, nk + 1 + nh))
                    eta_parts = _packed_columns(sol, parts, nk, nk + nh + 2)
                    y_eta = eta_parts[:, 0] + 1j * eta_parts[:, -1]
                else:
                    stacked = np.empty((n_c, nk + nh + 2))
                    stacked[:, :nk] = mk.real.toarray()
                    stacked[:, nk] = eta_c.real
                    stacked[:, nk + 1:nk + 1 + nh] = mk[:, has_imag].imag.toarray()
                    stacked[:, -1] = eta_c.imag
                    if stacked.shape[1] >= BlockedBandSolver.MIN_COLUMNS:
                        band_solver = BlockedBandSolver(factor)
                        grouped = (None, {None: band_solver})
                        sol = band_solver.solve(stacked)          # C order
                    else:
                        sol = np.ascontiguousarray(sla.cho_solve_banded(
                            (factor, True), stacked, check_finite=False))
                    y = sol[:, :nk]                               # Re Y
                    y_parts = (has_imag, np.ascontiguousarray(sol[:, nk + 1:nk + 1 + nh]))
                    y_eta = sol[:, nk] + 1j * sol[:, -1]
                # M_K^H [Y, y_eta] from real sparse products on the contiguous real
                # solution (half the work of a complex product, no copies):
                # (Mr - i Mi)^T (Xr + i Xi), Mi nonzero only in the columns H.
                if parts is None:
                    pr = mk.real.T.tocsr() @ sol                  # Mr^T X
                    qi = mk[:, has_imag].imag.T.tocsr() @ sol     # Mi[:, H]^T X
                else:   # the rows of S^T X, S = stacked = [Mr, Re eta, Mi[:, H], Im eta]
                    pr, qi = gram[:nk], gram[nk + 1:nk + 1 + nh]
                mhy = pr[:, :nk].astype(complex)
                mhy[:, has_imag] += 1j * pr[:, nk + 1:nk + 1 + nh]
                mhy[has_imag] -= 1j * qi[:, :nk]
                mhy[np.ix_(has_imag, has_imag)] += qi[:, nk + 1:nk + 1 + nh]
                mhe = pr[:, nk] + 1j * pr[:, -1]
                mhe[has_imag] += qi[:, -1] - 1j * qi[:, nk]
                _subtract_coupled(dense, coupled, mhy)
                rhs_d[coupled] -= mhe
                rhs = None
            elif sp.issparse(coupling):
                m = sp.csc_matrix(coupling)
                m.eliminate_zeros()
                coupled = np.flatnonzero(np.diff(m.indptr) > 0)
                mk = m[:, coupled]
                rhs = np.empty((n_c, coupled.size + 1), complex)
                rhs[:, :-1] = mk.toarray()
                mk_h = mk.conj().T.tocsr()
            else:
                m = np.asarray(coupling)
                coupled = np.flatnonzero(np.any(m != 0, axis=0))
                rhs = np.empty((n_c, coupled.size + 1), complex)
                rhs[:, :-1] = m[:, coupled]
                mk_h = rhs[:, :-1].conj().T
            if rhs is not None:
                rhs[:, -1] = eta_chain
                sol = band_solve(factor, rhs)
                y, y_eta = sol[:, :-1], sol[:, -1]
                _subtract_coupled(dense, coupled, mk_h @ y)
                rhs_d[coupled] -= mk_h @ y_eta
        else:
            factor = np.zeros((bandwidth + 1, 0), complex)
            coupled = np.zeros(0, np.int64)
            y = np.zeros((0, 0), complex)
            y_eta = np.zeros(0, complex)
            mk_h = np.zeros((0, 0), complex)
        # (LAPACK reads the lower triangle only: no need to symmetrise the update.)
        low = sla.cholesky(dense, lower=True, check_finite=False, overwrite_a=True)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise EstimationError(f"the state-space normal equations are not positive definite "
                              f"({exc}): a noise level or prior is degenerate") from exc
    x_d = sla.cho_solve((low, True), rhs_d, check_finite=False)
    out = SchurSolution(np.zeros(0, complex), x_d, factor, coupled, y, low, coupling_h=mk_h,
                        block=block, y_imag_cols=y_parts[0], y_imag=y_parts[1],
                        segments=segment_cols, groups=grouped[0],
                        _band_solvers=grouped[1])
    if n_c:
        out.x_chain = y_eta - out._y_times(x_d[coupled])
    return out


def _schur_solve_real(chain, coupling, eta_chain, dense, eta_dense, bandwidth, block,
                      chain_is_band) -> SchurSolution:
    """`schur_solve` when every input is real: real band and dense Cholesky factors."""
    n_c = chain.shape[-1] if chain_is_band else chain.shape[0]
    dense = np.array(dense, dtype=float)
    eta_c = np.asarray(eta_chain, dtype=float)
    rhs_d = np.array(eta_dense, dtype=float)
    grouped = (None, {})      # (part groups, blocked solvers by group; None: whole chain)
    try:
        if n_c:
            band = np.asarray(chain, float) if chain_is_band else \
                _to_lower_band(chain, bandwidth).real
            factor = sla.cholesky_banded(band, lower=True, check_finite=False)
            if sp.issparse(coupling):
                m = sp.csc_matrix(coupling)
                m.eliminate_zeros()
                coupled = np.flatnonzero(np.diff(m.indptr) > 0)
                mk = m[:, coupled]
                mk_h = mk.T.tocsr()   # sparse: M^T Y costs nnz(M) x |coupled|
            else:
                m = np.asarray(coupling, dtype=float)
                coupled = np.flatnonzero(np.any(m != 0, axis=0))
                mk = m[:, coupled]
                mk_h = mk.T
            nk = coupled.size
            eta2 = eta_c.reshape(n_c, -1)
            segments = chain_segments(band)
            if len(segments) > 1 and nk:
                y, gram, grouped, parts = _solve_by_parts(factor, segments, mk, eta2)
                segment_cols = [(s0, s1, c[c < nk]) for s0, s1, c in parts]
                # (Y packed: each part's coupled columns lead, C^-1 eta follows)
                y_eta = _packed_columns(y, parts, nk, nk + eta2.shape[1]).reshape(eta_c.shape)
                update = gram[:nk]                          # M_K^T [Y, C^-1 eta]
                _subtract_coupled(dense, coupled, update[:, :nk])
                rhs_d[coupled] -= update[:, nk:].reshape(rhs_d[coupled].shape)
            else:
                segment_cols = None
                rhs = np.empty((n_c, nk + eta2.shape[1]))
                rhs[:, :nk] = mk.toarray() if sp.issparse(mk) else mk
                rhs[:, nk:] = eta2
                if rhs.shape[1] >= BlockedBandSolver.MIN_COLUMNS:
                    band_solver = BlockedBandSolver(factor)
                    grouped = (None, {None: band_solver})
                    sol = band_solver.solve(rhs)
                else:
                    sol = sla.cho_solve_banded((factor, True), rhs, check_finite=False)
                y, y_eta = sol[:, :nk], sol[:, nk:].reshape(eta_c.shape)
                if nk:
                    mh_sol = mk_h @ sol         # (one product on the contiguous solution)
                    _subtract_coupled(dense, coupled, mh_sol[:, :nk])
                    rhs_d[coupled] -= mh_sol[:, nk:].reshape(rhs_d[coupled].shape)
        else:
            factor = np.zeros((bandwidth + 1, 0))
            coupled = np.zeros(0, np.int64)
            y = np.zeros((0, 0))
            y_eta = np.zeros(eta_c.shape)
            mk_h = np.zeros((0, 0))
            segment_cols = None
        low = sla.cholesky(dense, lower=True, check_finite=False, overwrite_a=True)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise EstimationError(f"the normal equations are not positive definite ({exc}): "
                              "a noise level or prior is degenerate, or the data do not "
                              "determine every unknown") from exc
    x_d = sla.cho_solve((low, True), rhs_d, check_finite=False)
    out = SchurSolution(y_eta, x_d, factor, coupled, y, low, coupling_h=mk_h, block=block,
                        segments=segment_cols, groups=grouped[0],
                        _band_solvers=grouped[1])
    if n_c and coupled.size:
        out.x_chain = y_eta - out._y_times(x_d[coupled])
    return out


def chain_segments(band: np.ndarray) -> list[tuple[int, int]]:
    """[(start, stop)) of the independent parts of a banded matrix in lower band storage:
    C is block diagonal with these blocks (no entry links row >= stop to column < stop).
    A chain split by moving a separator's unknowns to the dense block (the two-profile
    inverse at the bottom of the dive) has two."""
    n = band.shape[1]
    if n == 0:
        return []
    cover = np.zeros(n + 1, np.int64)   # difference array of the links across i-1 | i
    for r in range(1, band.shape[0]):
        c = np.flatnonzero(band[r, :max(n - r, 0)] != 0)
        np.add.at(cover, c + 1, 1)
        np.add.at(cover, c + r + 1, -1)
    starts = np.flatnonzero(np.cumsum(cover[:n])[1:] == 0) + 1
    edges = np.concatenate([[0], starts, [n]])
    return list(zip(edges[:-1].tolist(), edges[1:].tolist()))


def separator_blocks(n_blocks: int, part_blocks: int) -> np.ndarray:
    """Indices of the blocks that cut a block-tridiagonal chain of `n_blocks` blocks into
    parts of about `part_blocks` blocks each (none below two parts). Moved to the dense
    block, each one splits the chain (`chain_segments`), and every part is solved only
    against the dense unknowns coupled to it."""
    n_parts = int(round(n_blocks / max(part_blocks, 1)))
    if n_parts < 2:
        return np.zeros(0, np.int64)
    return np.unique(np.linspace(0, n_blocks, n_parts + 1)[1:-1].astype(np.int64))


def rows_by_part(rows, parts):
    """(part, indices into `rows`) of each part (start, stop, ...) of the chain that
    holds some of the chain rows `rows`."""
    for part in parts:
        sel = np.flatnonzero((rows >= part[0]) & (rows < part[1]))
        if sel.size:
            yield part, sel


def packed_rows(packed, parts, rows, n_cols) -> np.ndarray:
    """Rows `rows` of a matrix of n_cols columns held packed by part (`_solve_by_parts`:
    each part's columns lead in its rows), unpacked."""
    rows = np.asarray(rows)
    out = np.zeros((rows.size, n_cols), packed.dtype)
    for (_s0, _s1, cols), sel in rows_by_part(rows, parts):
        if cols.size:
            out[np.ix_(sel, cols)] = packed[rows[sel], :cols.size]
    return out


def _packed_columns(packed, parts, lo, hi) -> np.ndarray:
    """Columns lo..hi-1 of R, unpacked, from `_solve_by_parts`'s packed X and parts."""
    out = np.zeros((packed.shape[0], hi - lo))
    for s0, s1, c in parts:
        at = np.flatnonzero((c >= lo) & (c < hi))
        if at.size:
            out[s0:s1, c[at] - lo] = packed[s0:s1, at]
    return out


def _pack_entries(bounds, rows, cols, vals, n_cols, dense=None):
    """Pack the columns of a matrix part by part (bounds = [(start, stop)] of the
    parts): its n_cols sparse columns given by their distinct nonzero entries (`vals`
    at (`rows`, `cols`)), then the optional dense columns `dense` (n, r), numbered
    n_cols + j. In each part, the columns that are nonzero there take its first packed
    columns, in ascending order. Returns (packed (n, width), [(start, stop, columns)],
    each entry's part and packed column)."""
    starts = np.array([s0 for s0, _s1 in bounds])
    r = 0 if dense is None else dense.shape[1]
    part = np.searchsorted(starts, rows, side="right") - 1
    live = np.zeros((starts.size, n_cols + r), bool)
    live[part, cols] = True
    if r:
        live[:, n_cols:] = np.logical_or.reduceat(dense != 0, starts, axis=0)
    local = (np.cumsum(live, axis=1) - 1)[part, cols]
    packed = np.zeros((bounds[-1][1] if bounds else 0,
                       int(live.sum(axis=1).max(initial=0))))
    packed[rows, local] = vals
    parts = [(s0, s1, np.flatnonzero(row)) for (s0, s1), row in zip(bounds, live)]
    if r:
        for s0, s1, c in parts:
            n_dense = int(np.count_nonzero(c >= n_cols))
            if n_dense:
                packed[s0:s1, c.size - n_dense:c.size] = dense[s0:s1, c[-n_dense:] - n_cols]
    return packed, parts, part, local


#: Consecutive parts of a chain are solved together up to this many rows: packing
#: their columns side by side saves calls, but too large a working set leaves the
#: core's cache. On the paper-like inverse (2148 chain rows, parts of ~256 rows and ~70
#: columns) runs of <= 1100 rows are 3-4 % faster than of 600 or of the whole chain.
GROUP_ROWS = 1100


def part_groups(segments, group_rows: int = GROUP_ROWS) -> list[tuple[int, int]]:
    """[(first row, stop)) of runs of consecutive parts (`chain_segments`) of at most
    `group_rows` rows each (a longer part alone)."""
    groups, first = [], None
    for s0, s1 in segments:
        if first is not None and s1 - first > group_rows:
            groups.append((first, s0))
            first = None
        first = s0 if first is None else first
    if first is not None:
        groups.append((first, segments[-1][1]))
    return groups


def _solve_packed(factor, packed, parts, groups, solvers) -> np.ndarray:
    """C^-1 applied part by part to packed columns: `packed` (n_c, width) holds in rows
    s0:s1 of each part (s0, s1, cols) its len(cols) columns first (zero beyond). The
    parts do not interact, so a run of parts (`groups`) is one solve of as many columns
    as its busiest part has. `solvers` caches the blocked solvers by group index."""
    x = np.zeros(packed.shape)
    widths = [0] * len(groups)
    g = 0
    for s0, _s1, cols in parts:
        while s0 >= groups[g][1]:
            g += 1
        widths[g] = max(widths[g], cols.size)
    for g, ((r0, r1), w) in enumerate(zip(groups, widths)):
        if not w:
            continue
        f = factor[:, r0:r1]
        # (a blocked solver made for the factorisation's many columns serves a few, too)
        if w >= BlockedBandSolver.MIN_COLUMNS or (g in solvers and w > 2):
            if g not in solvers:
                solvers[g] = BlockedBandSolver(f)
            x[r0:r1, :w] = solvers[g].solve(packed[r0:r1, :w])
        else:
            x[r0:r1, :w] = sla.cho_solve_banded((f, True), packed[r0:r1, :w],
                                                check_finite=False)
    return x


def _solve_by_parts(factor, segments, rhs, dense_rhs=None):
    """X = C^-1 R and S^T X for R = [S, dense_rhs] and a block-diagonal chain
    (`chain_segments`): S = rhs sparse (n_c, p), then the optional dense columns
    dense_rhs (n_c, r). Each part needs only the columns that are nonzero on it (X is
    zero there for the others), so the parts' columns are packed side by side and
    solved together (`_solve_packed`): as many columns as the busiest part has, not
    the sum. S^T X sums each part's sparse product S_part^T X_part, all in one sparse
    product. Returns (X packed (n_c, width), S^T X (p, p + r), (groups, their blocked
    solvers), [(start, stop, columns of R in the part's packed order)]); in each part
    the columns of S come first (ascending), then those of dense_rhs."""
    n_c, p = rhs.shape
    r = 0 if dense_rhs is None else dense_rhs.shape[1]
    coo = sp.coo_matrix(rhs)
    keep = coo.data != 0
    row, col, val = coo.row[keep], coo.col[keep], coo.data[keep]
    packed, segment_cols, part, local = _pack_entries(
        segments, row, col, val, p, None if dense_rhs is None else np.asarray(dense_rhs))
    groups = part_groups(segments)
    solvers: dict = {}
    x = _solve_packed(factor, packed, segment_cols, groups, solvers)
    # S_part^T X_part of every part in one product: S^T with its rows renumbered
    # (part, touched column) -- a block-diagonal stack of the parts' S^T.
    touched = np.array([np.count_nonzero(cols < p) for _s0, _s1, cols in segment_cols])
    offset = np.concatenate([[0], np.cumsum(touched)])
    st = sp.csr_matrix((val, (offset[part] + local, row)), shape=(int(offset[-1]), n_c))
    products = st @ x
    gram = np.zeros((p, p + r))
    for k, (_s0, _s1, cols) in enumerate(segment_cols):
        t = cols[:touched[k]]
        if t.size:
            gram[np.ix_(t, cols)] += products[offset[k]:offset[k + 1], :cols.size]
    return x, gram, (groups, solvers), segment_cols


def block_chain_inverse_diagonal(factor: np.ndarray, block: int = 2) -> np.ndarray:
    """diag(C^-1) for C = L L^H block tridiagonal (blocks `block` x `block`), given L in
    lower band storage (`cholesky_banded`). L is block bidiagonal; with Sigma = C^-1,
    Sigma L = L^-H gives, from the last block up (P_k = L_{k+1,k} L_kk^-1),
        Sigma_{k+1,k} = -Sigma_{k+1,k+1} P_k,
        Sigma_kk = L_kk^-H L_kk^-1 + P_k^H Sigma_{k+1,k+1} P_k.
    """
    n = factor.shape[1]
    if n == 0:
        return np.zeros(0)
    if n % block or factor.shape[0] < 2 * block:
        # A trailing identity block and zero rows below the band change nothing: L has
        # no entries outside its band, and the padding is uncoupled.
        pad = (-n) % block
        padded = np.zeros((max(factor.shape[0], 2 * block), n + pad), factor.dtype)
        for i in range(factor.shape[0]):  # (band storage past the matrix end is unused)
            padded[i, :max(n - i, 0)] = factor[i, :max(n - i, 0)]
        padded[0, n:] = 1.0
        return block_chain_inverse_diagonal(padded, block)[:n]
    nb = n // block
    dtype = factor.dtype
    dense_l = np.zeros((nb, block, block), dtype)            # L_kk
    sub_l = np.zeros((max(nb - 1, 0), block, block), dtype)  # L_{k+1,k}
    for r in range(block):
        for c in range(block):
            # Column k*block + c of L is factor[:, c::block][:, k]; row offset r - c
            # inside the diagonal block, block + r - c into the one below it.
            if r >= c:
                dense_l[:, r, c] = factor[r - c, c::block][:nb]
            if nb > 1:
                sub_l[:, r, c] = factor[block + r - c, c::block][:nb - 1]
    inv_l = np.linalg.inv(dense_l)
    q = np.conj(np.swapaxes(inv_l, 1, 2)) @ inv_l                # L_kk^-H L_kk^-1
    p = sub_l @ inv_l[:-1]                                      # P_k
    # Sigma_kk = Q_k + P_k^H Sigma_{k+1,k+1} P_k is a linear recurrence run backwards;
    # instead of nb sequential steps (a Python loop over tiny matrices), compose the
    # maps by recursive doubling: after the step of span h, (Q_k, P_k) maps
    # Sigma_{k+h} to Sigma_k, and composing with the map at k + h doubles the span:
    #     Q_k <- Q_k + P_k^H Q_{k+h} P_k,   P_k <- P_{k+h} P_k.
    # Maps reaching the last block need no more steps (Sigma_last = Q_last). Each of
    # the log2(nb) steps is a few batched small products; the P's are products of
    # contractions of a positive-definite chain, so the composition is stable.
    # Blocks are kept "structure of arrays", (block, block, nb): a product of two stacks
    # of tiny matrices is then one broadcast multiply and a sum over the inner index,
    # several times faster than numpy's matmul loop over a stack of 2x2 or 3x3.
    sigma = np.ascontiguousarray(q.transpose(1, 2, 0))
    maps = np.zeros((block, block, nb), dtype)
    maps[:, :, :-1] = p.transpose(1, 2, 0)
    span = 1
    while span < nb:
        head = nb - span               # blocks k with k + span <= nb - 1
        pk = maps[:, :, :head]
        sigma[:, :, :head] += _soa_matmul(np.conj(pk.transpose(1, 0, 2)),
                                          _soa_matmul(sigma[:, :, span:], pk))
        maps[:, :, :head] = _soa_matmul(maps[:, :, span:], pk)
        span *= 2
    return np.real(np.diagonal(sigma)).ravel()        # (nb, block), node-major


def _soa_matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Stacks of small matrices in (rows, cols, stack) layout: out[:, :, k] = a[:, :, k]
    @ b[:, :, k]."""
    return (a[:, :, None] * b[None]).sum(axis=1)
