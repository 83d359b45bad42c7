"""The one least-squares solver of every estimator: a banded chain plus a dense block.

A problem (`LeastSquaresProblem`) is a real sparse design shared by the east and the
north component (two data columns), a sigma per row, a `Partition` saying which unknowns
form the chain (time-node states, in time order: their normal matrix is banded) and
which the small dense block (profile nodes, separators), and optionally a few complex
*cross* unknowns with complex coefficients, which couple east and north (the TTW scale
a: a u_p rotates as well as scales). All arithmetic is real: the normal equations are
solved with a banded Cholesky of the chain (`scipy.linalg.cholesky_banded`), a dense
Cholesky of the Schur complement onto the dense block, and a small Schur complement for
the cross unknowns' real and imaginary parts; variances come from the same factors.
Method: docs/method.md section 4.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ..errors import EstimationError

#: Unit vectors solved at once for chain variances (bounds memory at n_chain x this).
_CHUNK = 256
#: A squared pivot below this fraction of its unknown's diagonal entry marks a
#: (numerically) singular system: the unknown is a combination of the ones before it, to
#: rounding. Cholesky without pivoting would otherwise run on with tiny pivots.
_PIVOT_TOL = 1e-13


def huber_weights(normalised_residual, threshold: float) -> np.ndarray:
    """IRLS weights of the Huber loss for residuals already divided by their sigma:
    1 where |r| <= threshold, threshold / |r| beyond. A complex residual (east + i
    north) gets one weight from its magnitude."""
    if not threshold > 0:
        raise ValueError(f"Huber threshold must be > 0, got {threshold!r}")
    r = np.abs(np.asarray(normalised_residual))
    w = np.ones_like(r, dtype=float)
    big = r > threshold
    w[big] = threshold / r[big]
    return w


@dataclasses.dataclass(frozen=True, eq=False)
class Partition:
    """Which unknowns form the chain (`chain`, in chain order: unknowns of neighbouring
    time nodes next to each other) and which the dense block (`dense`); together they
    hold every unknown exactly once."""

    chain: np.ndarray
    dense: np.ndarray

    def __post_init__(self):
        chain = np.asarray(self.chain, dtype=np.int64).ravel()
        dense = np.asarray(self.dense, dtype=np.int64).ravel()
        order = np.concatenate([chain, dense])
        if order.size and (order.min() < 0 or np.bincount(order).max() != 1
                           or order.max() != order.size - 1):
            raise EstimationError("chain and dense indices must split the unknowns exactly")
        position = np.empty(order.size, dtype=np.int64)
        position[order] = np.arange(order.size)
        object.__setattr__(self, "chain", chain)
        object.__setattr__(self, "dense", dense)
        object.__setattr__(self, "order", order)        # unknown at each solver position
        object.__setattr__(self, "position", position)  # solver position of each unknown

    @property
    def n_unknowns(self) -> int:
        return self.chain.size + self.dense.size


@dataclasses.dataclass(frozen=True, eq=False)
class NormalEquations:
    """The normal equations, shared unknowns y = y_e + i y_n in solver order
    [chain | dense] (one real matrix N for both components), complex cross unknowns a:

        N y + K a = b,   K^H y + Q a = b_a,

    with N = [[C, M], [M^T, D]] real, C banded (`chain_band`, LAPACK lower band
    storage); K, Q (Hermitian), b, b_a complex (east + i north)."""

    partition: Partition
    chain_band: np.ndarray      # (bandwidth + 1, n_chain)
    coupling: object            # M (n_chain, n_dense), sparse or dense
    dense: np.ndarray           # D (n_dense, n_dense)
    rhs: np.ndarray             # (n, 2): Re b, Im b (east, north) in solver order
    cross_coupling: np.ndarray  # K (n, q) complex, in solver order
    cross_block: np.ndarray     # Q (q, q) complex Hermitian
    cross_rhs: np.ndarray       # b_a (q,) complex
    #: the caller knows the chain is one connected part (its parts are not searched)
    connected_chain: bool = False

    @classmethod
    def from_complex_information(cls, information, eta, chain, dense, cross=(),
                                 chain_bandwidth: int | None = None,
                                 connected_chain: bool = False):
        """The real form of complex normal equations Lambda z = eta (z = east + i north,
        Lambda Hermitian: the sliding window's information form) over the unknowns
        `chain` (in chain order) and `dense` (their coefficients must be real: east and
        north decouple there) and `cross` (any complex coupling). The shared unknowns are
        numbered [chain, dense]. `chain_bandwidth`: the chain's bandwidth when the caller
        knows it by construction (the window's block-tridiagonal states): only the band
        is read then, not the whole chain block (a third of the copy);
        `connected_chain`: it also knows the chain does not fall apart (every node tied
        to the next), so its parts are not searched (a speed-up only: solved as one
        part, a chain that does fall apart is still solved exactly)."""
        chain, dense, cross = (np.asarray(i, dtype=np.int64) for i in (chain, dense, cross))
        shared = np.concatenate([chain, dense])
        n_c = chain.size
        if chain_bandwidth is None:
            block = information[np.ix_(shared, shared)]
            pieces = (block,)
            band = None
        else:
            block = information[np.ix_(dense, shared)]      # [M^T | D] rows
            band = np.zeros((chain_bandwidth + 1, n_c), complex)
            for i in range(min(chain_bandwidth + 1, n_c)):
                band[i, :n_c - i] = information[chain[i:], chain[:n_c - i]]
            pieces = (block, band)
        if any(np.any(p.imag) for p in pieces):
            raise EstimationError("the information of the chain and dense unknowns must be "
                                  "real (only cross unknowns may couple east and north)")
        if band is None:
            block = block.real
            chain_band, coupling, dense_block = (lower_band(block[:n_c, :n_c]),
                                                 block[:n_c, n_c:], block[n_c:, n_c:])
        else:
            block = block.real
            chain_band, coupling, dense_block = band.real, block[:, :n_c].T, block[:, n_c:]
        return cls(partition=Partition(np.arange(n_c), np.arange(n_c, shared.size)),
                   chain_band=chain_band, coupling=coupling, dense=dense_block,
                   rhs=np.column_stack([eta[shared].real, eta[shared].imag]),
                   cross_coupling=information[np.ix_(shared, cross)],
                   cross_block=information[np.ix_(cross, cross)],
                   cross_rhs=np.asarray(eta[cross], dtype=complex),
                   connected_chain=connected_chain)


@dataclasses.dataclass(frozen=True, eq=False)
class LeastSquaresProblem:
    """Minimise sum_rows |(A y + c a - d) / sigma|^2, y = y_e + i y_n, d = d_e + i d_n.

    design: A, sparse real (r, n), shared by both components; sigma: (r,) > 0;
    data: (r, 2) [east, north]; partition: chain and dense unknowns of A;
    cross: c (r, q) complex (sparse or dense), the coefficients of q complex cross
    unknowns a, or None. A row with no entry in A (a prior on a) is allowed.
    """

    design: sp.csr_matrix
    sigma: np.ndarray
    data: np.ndarray
    partition: Partition
    cross: object = None

    def __post_init__(self):
        sigma = np.asarray(self.sigma, dtype=float).ravel()
        r = self.design.shape[0]
        if sigma.shape != (r,) or not np.all(sigma > 0) or not np.all(np.isfinite(sigma)):
            raise EstimationError(f"row sigmas must be {r} finite values > 0")
        if self.design.shape[1] != self.partition.n_unknowns:
            raise EstimationError(f"the design has {self.design.shape[1]} columns, the "
                                  f"partition {self.partition.n_unknowns} unknowns")
        object.__setattr__(self, "sigma", sigma)
        object.__setattr__(self, "design", sp.csr_matrix(self.design))
        c = np.zeros((r, 0), complex) if self.cross is None else \
            self.cross.toarray() if sp.issparse(self.cross) else self.cross
        c = np.asarray(c, dtype=complex)
        # (held as the rows that have a cross coefficient: the TTW rows and a's prior)
        rows = np.flatnonzero(np.any(c != 0, axis=1))
        object.__setattr__(self, "cross", c)
        object.__setattr__(self, "_cross_rows", (rows, c[rows]))

    @property
    def n_cross(self) -> int:
        return self.cross.shape[1]

    def normal_equations(self) -> NormalEquations:
        """A^T W A split into chain band, coupling and dense block (W = diag sigma^-2)."""
        part = self.partition
        w = 1.0 / self.sigma ** 2
        a = self.design
        weighted = a.copy()                                # W A
        weighted.data *= np.repeat(w, np.diff(a.indptr))
        awt = weighted.T.tocsr()                           # A^T W
        normal = (awt @ a).tocoo()                         # (no duplicate entries)
        i, j, v = part.position[normal.row], part.position[normal.col], normal.data
        n_c, n_d = part.chain.size, part.dense.size
        in_chain = (i < n_c) & (j < n_c) & (i >= j)
        bandwidth = int((i - j)[in_chain].max(initial=0))
        band = np.zeros((bandwidth + 1, n_c))
        band[(i - j)[in_chain], j[in_chain]] = v[in_chain]
        cpl = (i < n_c) & (j >= n_c)
        coupling = sp.csr_matrix((v[cpl], (i[cpl], j[cpl] - n_c)), shape=(n_c, n_d))
        dense = np.zeros((n_d, n_d))
        dd = (i >= n_c) & (j >= n_c)
        dense[i[dd] - n_c, j[dd] - n_c] = v[dd]
        rows, c = self._cross_rows
        wc = w[rows, None] * c                                     # W c
        at_rows = a[rows].T.tocsr()
        k = (at_rows @ wc.real + 1j * (at_rows @ wc.imag))[part.order]   # A^T W c
        rhs, cross_rhs = self.right_hand_sides(self.data)
        return NormalEquations(part, band, coupling, dense, rhs, k, c.conj().T @ wc,
                               cross_rhs)

    def right_hand_sides(self, data) -> tuple[np.ndarray, np.ndarray]:
        """(A^T W d in solver order (n, 2), c^H W d (q,)) for data d (r, 2)."""
        data = np.asarray(data, dtype=float)
        w = 1.0 / self.sigma ** 2
        rhs = (self.design.T @ (w[:, None] * data))[self.partition.order]
        rows, c = self._cross_rows
        d = data[rows, 0] + 1j * data[rows, 1]
        return rhs, (w[rows, None] * c).conj().T @ d

    def hat_trace(self, solution: LeastSquaresSolution, rows, n_probes: int = 8,
                  seed: int = 0) -> float:
        """Estimate of the sum of the hat-matrix diagonal over `rows` (both components,
        whitened): Hutchinson's trace estimator, z^T H_gg z averaged over Rademacher
        probes z, each one solve with the factors of `solution` (no refactorisation).
        2 len(rows) minus it is those rows' redundancy (variance-component estimation)."""
        rows = np.asarray(rows, dtype=np.int64)
        rng = np.random.default_rng(seed)
        total = 0.0
        for _ in range(n_probes):
            z = rng.choice([-1.0, 1.0], size=(rows.size, 2))
            data = np.zeros_like(self.data)
            data[rows] = z * self.sigma[rows, None]
            # (residuals() subtracts the problem's own data: add it back for A y + c a)
            fitted = self.residuals(solution.with_data(*self.right_hand_sides(data))) \
                + self.data
            total += float(np.sum(z * fitted[rows] / self.sigma[rows, None]))
        return total / n_probes

    def residuals(self, solution: LeastSquaresSolution) -> np.ndarray:
        """A y + c a - d of every row as (r, 2) [east, north]."""
        r = self.design @ solution.unknowns - self.data
        rows, c = self._cross_rows
        ca = c @ solution.complex_cross
        r[rows, 0] += ca.real
        r[rows, 1] += ca.imag
        return r

    def chi2(self, residuals) -> float:
        """Weighted sum of squares of (r, 2) `residuals` over both components."""
        return float(np.sum(np.asarray(residuals) ** 2 / self.sigma[:, None] ** 2))


def lower_band(matrix: np.ndarray) -> np.ndarray:
    """LAPACK lower band storage ab[i, j] = C[j + i, j] of a dense symmetric banded C
    (bandwidth from its nonzero pattern)."""
    n = matrix.shape[0]
    first = np.argmax(matrix != 0, axis=1) if n else np.zeros(0, np.int64)
    bandwidth = int(np.max(np.arange(n) - first, initial=0))   # (first: nonzero column)
    ab = np.zeros((bandwidth + 1, n))
    for i in range(bandwidth + 1):
        ab[i, :n - i] = np.diagonal(matrix, -i)
    return ab


def solve_least_squares(problem: LeastSquaresProblem) -> LeastSquaresSolution:
    """The least-squares solution of `problem`, with its covariance available from the
    factors (`LeastSquaresSolution`)."""
    return solve_normal_equations(problem.normal_equations())


def solve_normal_equations(normal: NormalEquations) -> LeastSquaresSolution:
    """Solve real normal equations (`NormalEquations`); raises EstimationError when they
    are not (numerically) positive definite."""
    return LeastSquaresSolution(normal, _ChainFactor(normal))


def chain_parts(band: np.ndarray) -> list[tuple[int, int]]:
    """[(start, stop)) of the independent parts of a banded matrix in lower band storage:
    no entry links a row >= stop to a column < stop (the chain of a partition made with
    `separate_nodes` falls apart at each separator)."""
    n = band.shape[1]
    first, past = [], []
    for offset in range(1, band.shape[0]):
        j = np.flatnonzero(band[offset, :max(n - offset, 0)])   # C[j + offset, j] != 0
        first.append(j + 1)
        past.append(j + offset + 1)
    cover = np.zeros(n + 2, np.int64)
    if first:
        cover = np.bincount(np.concatenate(first), minlength=n + 2) - \
            np.bincount(np.concatenate(past), minlength=n + 2)
    cuts = np.flatnonzero(np.cumsum(cover)[1:n] == 0) + 1    # boundaries no entry spans
    edges = [0, *cuts.tolist(), n] if n else []
    return list(zip(edges[:-1], edges[1:]))


def separate_nodes(partition: Partition, node_size: int, nodes) -> Partition:
    """`partition` with the chain unknowns of the time nodes `nodes` (the chain holds
    node_size unknowns per node, node by node) moved to the end of the dense block.
    A run of separator nodes as long as the longest reach of a row cuts the chain: each
    part is then solved against the dense unknowns it couples to only (section 4)."""
    chain = partition.chain.reshape(-1, node_size)
    cut = np.zeros(chain.shape[0], bool)
    cut[np.asarray(nodes, dtype=np.int64)] = True
    return Partition(chain[~cut].ravel(), np.concatenate([partition.dense,
                                                          chain[cut].ravel()]))


def evenly_spaced_nodes(n_nodes: int, part_nodes: int) -> np.ndarray:
    """Time nodes that cut a chain of n_nodes nodes into parts of ~part_nodes (none for
    fewer than two parts)."""
    n_parts = int(round(n_nodes / max(part_nodes, 1)))
    if n_parts < 2:
        return np.zeros(0, np.int64)
    return np.unique(np.linspace(0, n_nodes, n_parts + 1)[1:-1].astype(np.int64))


class _ChainFactor:
    """Factors of N = [[C, M], [M^T, D]]: C = L L^T (banded), S = D - M^T C^-1 M = F F^T
    (dense). C^-1 M is kept part by part of the chain (`chain_parts`): Y_p = C_p^-1 M_p
    over the dense columns J_p that part p couples to (zero elsewhere)."""

    def __init__(self, normal: NormalEquations):
        band, dense = normal.chain_band, np.array(normal.dense, dtype=float)
        n_c = band.shape[1]
        diagonal = np.concatenate([band[0], np.diag(dense)])
        coupling = normal.coupling
        m = coupling.toarray() if sp.issparse(coupling) else np.asarray(coupling)
        self.parts = []                      # (start, stop, columns J_p, Y_p)
        try:
            self.chain_factor = sla.cholesky_banded(band, lower=True, check_finite=False) \
                if n_c else np.zeros(band.shape)
            parts = ([(0, n_c)] if n_c else []) if normal.connected_chain \
                else chain_parts(band)
            for start, stop in parts:
                columns = np.flatnonzero(np.any(m[start:stop] != 0, axis=0))
                m_part = m[start:stop, columns]
                y = sla.cho_solve_banded((self.chain_factor[:, start:stop], True),
                                         m_part, check_finite=False)
                dense[np.ix_(columns, columns)] -= m_part.T @ y
                self.parts.append((start, stop, columns, y))
            self.schur_factor = sla.cholesky(dense, lower=True, check_finite=False,
                                             overwrite_a=True)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise EstimationError(f"the normal equations are not positive definite ({exc}): "
                                  "a noise level or prior is degenerate, or the data do not "
                                  "determine every unknown") from exc
        pivots = np.concatenate([self.chain_factor[0], np.diag(self.schur_factor)]) ** 2
        if not np.all(np.isfinite(pivots)) or np.any(pivots < _PIVOT_TOL * diagonal):
            raise EstimationError(f"the least-squares system of {pivots.size} unknowns is "
                                  "singular or nearly so: the data do not determine them")
        self.coupling_t = coupling.T.tocsr() if sp.issparse(coupling) else m.T   # M^T
        self.n_chain = n_c
        self._schur_inverse_factor = None

    def _chain_solve(self, rhs) -> np.ndarray:
        if not self.n_chain:
            return np.zeros(rhs.shape)
        return sla.cho_solve_banded((self.chain_factor, True), rhs, check_finite=False)

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """N^-1 rhs for rhs (n, k) in solver order: x_d = S^-1 (b_d - M^T C^-1 b_c),
        x_c = C^-1 b_c - Y x_d."""
        n_c = self.n_chain
        x = np.empty(rhs.shape)
        w = self._chain_solve(rhs[:n_c])
        x_d = sla.cho_solve((self.schur_factor, True), rhs[n_c:] - self.coupling_t @ w,
                            check_finite=False)
        x[n_c:] = x_d
        for start, stop, columns, y in self.parts:
            w[start:stop] -= y @ x_d[columns]
        x[:n_c] = w
        return x

    @property
    def schur_inverse_factor(self) -> np.ndarray:
        """F^-1 (lower triangular): S^-1 = F^-T F^-1."""
        if self._schur_inverse_factor is None:
            inv, info = sla.lapack.dtrtri(self.schur_factor, lower=1)
            if info != 0:
                raise EstimationError("singular Schur complement in the least-squares solve")
            self._schur_inverse_factor = np.tril(inv)
        return self._schur_inverse_factor

    def _by_part(self, positions):
        """(part, indices into `positions`) of each chain part holding some of them."""
        for part in self.parts:
            sel = np.flatnonzero((positions >= part[0]) & (positions < part[1]))
            if sel.size:
                yield part, sel

    def _schur_term(self, positions) -> np.ndarray:
        """F^-1 V^T with N^-1[P, P] = C^-1[P, P] + V S^-1 V^T: V_r = Y_r for chain
        positions, -e_j for dense ones (N^-1's dense columns are [-Y S^-1; S^-1])."""
        n_c = self.n_chain
        inv = self.schur_inverse_factor
        out = np.zeros((inv.shape[0], positions.size))
        dense = positions >= n_c
        out[:, dense] = -inv[:, positions[dense] - n_c]
        for (start, _stop, columns, y), sel in self._by_part(positions):
            out[:, sel] = inv[:, columns] @ y[positions[sel] - start].T
        return out

    def inverse_diagonal(self, positions) -> np.ndarray:
        """diag(N^-1) at solver positions: |L^-1 e_r|^2 + |F^-1 V_r|^2."""
        positions = np.asarray(positions, dtype=np.int64)
        z = self._schur_term(positions)
        out = np.einsum("ij,ij->j", z, z)
        for (_start, stop, _columns, _y), sel in self._by_part(positions):
            for chunk in range(0, sel.size, _CHUNK):
                rows = sel[chunk:chunk + _CHUNK]
                z = self._unit_solve(positions[rows], stop)
                out[rows] += np.einsum("ij,ij->j", z, z)
        return out

    def inverse_block(self, positions) -> np.ndarray:
        """N^-1[P, P] for a few solver positions P."""
        positions = np.asarray(positions, dtype=np.int64)
        z = self._schur_term(positions)
        out = z.T @ z
        # C^-1[P, P] = Z^T Z with Z = L^-1 E_P (a few rows for a window's newest state)
        for (_start, stop, _columns, _y), sel in self._by_part(positions):
            zc = self._unit_solve(positions[sel], stop)
            out[np.ix_(sel, sel)] += zc.T @ zc
        return out

    def _unit_solve(self, chain_positions, stop: int) -> np.ndarray:
        """L^-1 E for the unit columns of `chain_positions` (all in the chain part that
        ends at `stop`), its rows from min(positions) to `stop`: L^-1 e_r is zero above
        r and outside its part, so only those rows are solved."""
        first = int(chain_positions.min())
        e = np.zeros((stop - first, chain_positions.size))
        e[chain_positions - first, np.arange(chain_positions.size)] = 1.0
        z, info = sla.lapack.dtbtrs(self.chain_factor[:, first:stop], e, uplo="L")
        if info != 0:
            raise EstimationError("singular chain factor in the least-squares solve")
        return z


class LeastSquaresSolution:
    """Solution of `NormalEquations`: `unknowns` (n, 2) [east, north] in the problem's
    order, `cross` (2q,) = [Re a, Im a], and the posterior covariance from the factors
    (never a dense inverse of N). In real form, s = [Re a, Im a], a's coefficients on the
    east rows K_e = [Re K, -Im K] and on the north rows K_n = [Im K, Re K]; with s
    eliminated last,
        y_c = h_c - G_c s,  h_c = N^-1 b_c,  G_c = N^-1 K_c (c = east, north),
        T = Q_real - sum_c K_c^T G_c,  Cov(s) = T^-1,
        Cov(y_c, y_c') = [c = c'] N^-1 + G_c T^-1 G_c'^T.
    (G_e = [g_r, -g_i], G_n = [g_i, g_r] with g = N^-1 K: one solve of 2q columns.)"""

    def __init__(self, normal: NormalEquations, factor: _ChainFactor):
        self.partition = normal.partition
        self._normal = normal
        self._factor = factor
        k = normal.cross_coupling
        q = k.shape[1]
        p = 2 * q
        columns = factor.solve(np.column_stack([normal.rhs, k.real, k.imag]))
        h, g_r, g_i = columns[:, :2], columns[:, 2:2 + q], columns[:, 2 + q:]
        self._gain = (np.hstack([g_r, -g_i]), np.hstack([g_i, g_r]))
        # T = Q_real - K_e^T G_e - K_n^T G_n, written out in its q x q blocks (K_e^T G_e
        # + K_n^T G_n = [[Re, -Im], [Im, Re]] of K^H G with G = g_r + i g_i).
        kg = k.conj().T @ (g_r + 1j * g_i)
        qc = normal.cross_block - kg
        t = np.empty((p, p))
        t[:q, :q] = t[q:, q:] = qc.real
        t[:q, q:] = -qc.imag
        t[q:, :q] = qc.imag
        # b_s - K_e^T h_e - K_n^T h_n: the real form of b_a - K^H (h_e + i h_n).
        b_a = normal.cross_rhs - k.conj().T @ (h[:, 0] + 1j * h[:, 1])
        if p:
            # (a few unknowns: numpy's Cholesky and inverse, without scipy's per-call cost)
            try:
                t_factor = np.linalg.cholesky(t)
            except np.linalg.LinAlgError as exc:
                raise EstimationError("the cross unknowns (TTW scale) are not determined: "
                                      f"their Schur complement is not positive definite "
                                      f"({exc})") from exc
            inv_factor = np.linalg.inv(t_factor)
            self.cross_covariance = inv_factor.T @ inv_factor
            self.cross = self.cross_covariance @ np.concatenate([b_a.real, b_a.imag])
        else:
            self.cross = np.zeros(0)
            self.cross_covariance = np.zeros((0, 0))
        y = h - np.column_stack([self._gain[0] @ self.cross, self._gain[1] @ self.cross])
        self.unknowns = y[self.partition.position]

    def with_data(self, rhs, cross_rhs) -> LeastSquaresSolution:
        """The solution of the same normal matrix for other right-hand sides (the
        factors are reused)."""
        return LeastSquaresSolution(dataclasses.replace(self._normal, rhs=rhs,
                                                        cross_rhs=cross_rhs), self._factor)

    @property
    def complex_unknowns(self) -> np.ndarray:
        """unknowns as east + i north."""
        return self.unknowns[:, 0] + 1j * self.unknowns[:, 1]

    @property
    def complex_cross(self) -> np.ndarray:
        """The cross unknowns a (q,) complex."""
        q = self.cross.size // 2
        return self.cross[:q] + 1j * self.cross[q:]

    def variance(self, indices) -> np.ndarray:
        """(len(indices), 2) posterior variances [east, north] of the unknowns `indices`."""
        pos = self.partition.position[np.asarray(indices, dtype=np.int64)]
        base = self._factor.inverse_diagonal(pos)
        out = np.column_stack([base, base])
        for c, g in enumerate(self._gain):
            gp = g[pos]
            out[:, c] += np.einsum("ij,jk,ik->i", gp, self.cross_covariance, gp)
        return out

    def covariance(self, indices) -> np.ndarray:
        """Posterior covariance (2k, 2k) of [east of `indices`, north of `indices`]."""
        pos = self.partition.position[np.asarray(indices, dtype=np.int64)]
        k = pos.size
        out = np.zeros((2 * k, 2 * k))
        base = self._factor.inverse_block(pos)
        out[:k, :k] = out[k:, k:] = base
        gains = [g[pos] for g in self._gain]
        for a in range(2):
            for b in range(2):
                out[a * k:(a + 1) * k, b * k:(b + 1) * k] += \
                    gains[a] @ self.cross_covariance @ gains[b].T
        return out


def split_complex_design(design, data, cross_columns):
    """(real shared design, data (r, 2), cross coefficients (r, q) complex) of a complex
    design whose columns `cross_columns` alone carry complex coefficients (the TTW
    scale's -u_p). The other columns keep their order; their coefficients must be real."""
    a = sp.csc_matrix(design)
    cross_columns = np.asarray(cross_columns, dtype=np.int64)
    keep = np.setdiff1d(np.arange(a.shape[1]), cross_columns)
    shared = a[:, keep]
    if np.any(shared.data.imag):
        raise EstimationError("complex coefficients outside the cross unknowns")
    d = np.asarray(data)
    return shared.real.tocsr(), np.column_stack([d.real, d.imag]), a[:, cross_columns]
