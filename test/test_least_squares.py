"""The structured solver (`least_squares`) against the general sparse LU and dense numpy:
solution, every variance and covariance block, with and without cross unknowns."""

import numpy as np
import pytest
import scipy.sparse as sp

from glider_adcp_nav.errors import EstimationError
from glider_adcp_nav.estimators import least_squares
from glider_adcp_nav.estimators.least_squares import (
    LeastSquaresProblem,
    NormalEquations,
    Partition,
    chain_parts,
    evenly_spaced_nodes,
    huber_weights,
    separate_nodes,
    solve_least_squares,
    solve_normal_equations,
    split_complex_design,
)

from reference_solver import reference_solve


def chain_problem(seed=3, k=37, m=6, n_cross=0, separators=()):
    """A small inverse-like design: per node j a velocity u_j and a position X_j (chain),
    m profile nodes (dense); ADCP-like rows u_o - u_j, second differences of u,
    trapezoid rows, position fixes; with `n_cross` cross unknowns on the ADCP-like rows
    (different for east and north) and a prior row on each; `separators`: nodes whose
    unknowns join the dense block (the chain then falls apart)."""
    rng = np.random.default_rng(seed)
    cols, vals = [], []

    def add(c, v):
        cols.append(list(c))
        vals.append(list(v))

    for j in range(k):
        for _ in range(3):
            i = int(rng.integers(m - 1))
            w = float(rng.uniform())
            add([j, k + i, k + i + 1], [-1.0, 1 - w, w])
    n_data = len(cols)
    for j in range(1, k - 1):
        add([j - 1, j, j + 1], [1.0, -2.0, 1.0])
    for j in range(1, k):
        add([k + m + j, k + m + j - 1, j - 1, j], [1.0, -1.0, -0.5, -0.5])
    for i in range(1, m - 1):
        add([k + i - 1, k + i, k + i + 1], [1.0, -2.0, 1.0])
    add([k + m], [1.0])
    add([k + m + k - 1], [1.0])
    for _ in range(n_cross):
        add([], [])
    r = np.concatenate([[n] * len(c) for n, c in enumerate(cols)])
    design = sp.csr_matrix((np.concatenate(vals), (r, np.concatenate(cols).astype(int))),
                           shape=(len(cols), 2 * k + m))
    sigma = rng.uniform(0.5, 2.0, design.shape[0])
    nodes = np.setdiff1d(np.arange(k), separators)
    sep = np.asarray(separators, dtype=np.int64)
    chain = np.column_stack([nodes, k + m + nodes]).ravel()
    dense = np.concatenate([np.arange(k, k + m), sep, k + m + sep])
    cross = None
    if n_cross:
        cross = np.zeros((design.shape[0], n_cross), complex)
        cross[:n_data] = (rng.normal(size=(n_data, n_cross))
                          + 1j * rng.normal(size=(n_data, n_cross))) * 0.3
        cross[design.shape[0] - n_cross:] = np.eye(n_cross)     # the priors
    data = rng.normal(size=(design.shape[0], 2))
    return LeastSquaresProblem(design, sigma, data, Partition(chain, dense), cross), rng


def dense_reference(problem):
    """(solution [y_e; y_n; s], covariance) of the stacked real system by numpy."""
    a = problem.design.toarray()
    z = np.zeros_like(a)
    c = problem.cross
    be, bn = np.hstack([c.real, -c.imag]), np.hstack([c.imag, c.real])
    stacked = np.block([[a, z, be], [z, a, bn]]) / np.concatenate([problem.sigma] * 2)[:, None]
    rhs = np.concatenate([problem.data[:, 0], problem.data[:, 1]]) / \
        np.concatenate([problem.sigma] * 2)
    x = np.linalg.lstsq(stacked, rhs, rcond=None)[0]
    return x, np.linalg.inv(stacked.T @ stacked)


@pytest.mark.parametrize("n_cross, separators, n_parts", [
    (0, (), 1), (3, (), 1), (2, (17, 18), 2), (1, (5, 6, 20, 21, 30, 31), 4),
    (0, (5, 20, 30), 1)])   # single nodes: the second differences reach across them
def test_solution_variances_and_blocks_equal_dense(n_cross, separators, n_parts,
                                                   monkeypatch):
    problem, _ = chain_problem(n_cross=n_cross, separators=separators)
    n = problem.partition.n_unknowns
    factors = []
    original = least_squares._ChainFactor
    monkeypatch.setattr(least_squares, "_ChainFactor",
                        lambda normal: factors.append(original(normal)) or factors[-1])
    sol = solve_least_squares(problem)
    assert len(factors[0].parts) == n_parts     # the separators really cut the chain
    x, cov = dense_reference(problem)
    # cond(N) ~ 1e4-1e5 for this design: 1e-9 relative is far above rounding and far
    # below any modelling error (a wrong sign or a missing term is O(1)).
    scale = np.abs(x).max()
    np.testing.assert_allclose(sol.unknowns[:, 0], x[:n], atol=1e-9 * scale)
    np.testing.assert_allclose(sol.unknowns[:, 1], x[n:2 * n], atol=1e-9 * scale)
    np.testing.assert_allclose(sol.cross, x[2 * n:], atol=1e-9 * scale)
    var = np.diag(cov)
    everything = np.arange(n)
    np.testing.assert_allclose(sol.variance(everything), np.column_stack(
        [var[:n], var[n:2 * n]]), rtol=1e-9)
    np.testing.assert_allclose(sol.cross_covariance, cov[2 * n:, 2 * n:], rtol=1e-9,
                               atol=1e-12 * np.abs(cov).max())
    # a covariance block over chain and dense unknowns, both components
    few = np.array([0, 1, problem.partition.dense[0], problem.partition.chain[-1]])
    both = np.concatenate([few, few + n])
    np.testing.assert_allclose(sol.covariance(few), cov[np.ix_(both, both)],
                               atol=1e-9 * np.abs(cov).max())
    # the general sparse LU (the tests' reference for the estimators) agrees too
    ref = reference_solve(problem)
    np.testing.assert_allclose(ref.unknowns, sol.unknowns, atol=1e-9 * scale)
    np.testing.assert_allclose(ref.variance(everything), sol.variance(everything),
                               rtol=1e-9)
    r = problem.residuals(sol)
    assert problem.chi2(r) == pytest.approx(
        np.sum((r / problem.sigma[:, None]) ** 2), rel=1e-12)


def test_complex_information_form_equals_complex_solve():
    """A complex Hermitian information matrix, real but for one cross unknown's row and
    column (the window's a), solved in real form equals the complex solve."""
    rng = np.random.default_rng(7)
    n, nd = 12, 5
    near = np.array([[abs(i // 2 - j // 2) <= 1 for j in range(n)] for i in range(n)])
    c = rng.normal(size=(n, n))
    c = (c @ c.T) * near + 40 * np.eye(n)
    m = rng.normal(size=(n, nd)) * (rng.uniform(size=(n, nd)) < 0.5)
    d = rng.normal(size=(nd, nd))
    d = d @ d.T + 50 * np.eye(nd)
    real = np.block([[c, m], [m.T, d]])
    info = np.zeros((n + nd + 1, n + nd + 1), complex)
    info[:-1, :-1] = real
    col = rng.normal(size=n + nd) + 1j * rng.normal(size=n + nd)
    info[:-1, -1], info[-1, :-1], info[-1, -1] = col, col.conj(), 60.0
    eta = rng.normal(size=n + nd + 1) + 1j * rng.normal(size=n + nd + 1)
    x, inv = np.linalg.solve(info, eta), np.linalg.inv(info)
    normal = NormalEquations.from_complex_information(info, eta, np.arange(n),
                                                      np.arange(n, n + nd), [n + nd])
    assert normal.chain_band.shape == (4, n)          # blocks of 2: bandwidth 3
    # The window states its bandwidth (only the band is read then): the same equations,
    # also with the unknowns in another order in the matrix.
    perm = rng.permutation(n + nd + 1)
    where = np.argsort(perm)                          # unknown u sits at where[u]
    shuffled = info[np.ix_(perm, perm)]
    known = NormalEquations.from_complex_information(
        shuffled, eta[perm], where[np.arange(n)], where[np.arange(n, n + nd)],
        [where[n + nd]], chain_bandwidth=3)
    for name in ("chain_band", "coupling", "dense", "rhs", "cross_coupling",
                 "cross_block", "cross_rhs"):
        np.testing.assert_array_equal(getattr(known, name), getattr(normal, name), name)
    with pytest.raises(EstimationError, match="must be real"):
        NormalEquations.from_complex_information(info, eta, np.arange(n + 1),
                                                 np.arange(n + 1, n + nd + 1), [],
                                                 chain_bandwidth=3)
    sol = solve_normal_equations(normal)
    # Well-conditioned 18x18 system: agreement to ~1e-15; 1e-12 leaves rounding room.
    np.testing.assert_allclose(sol.complex_unknowns, x[:-1], atol=1e-12)
    np.testing.assert_allclose(sol.cross, [x[-1].real, x[-1].imag], atol=1e-12)
    var = np.diag(inv).real
    v = sol.variance(np.arange(n + nd))
    np.testing.assert_allclose(v[:, 0], var[:-1], atol=1e-12)
    np.testing.assert_allclose(v[:, 1], var[:-1], atol=1e-12)   # circular: equal
    np.testing.assert_allclose(np.diag(sol.cross_covariance), [var[-1]] * 2, atol=1e-12)
    # complex covariance S = Cov(z): Cov(Re) = Cov(Im) = Re S / 2 ... per component Re S
    few = np.array([n - 2, n - 1, n + 1])
    cov = sol.covariance(few)
    s = inv[np.ix_(few, few)]
    k = few.size
    np.testing.assert_allclose(cov[:k, :k], s.real, atol=1e-12)
    np.testing.assert_allclose(cov[k:, :k], s.imag, atol=1e-12)


def test_split_complex_design_is_the_complex_least_squares():
    rng = np.random.default_rng(2)
    a = rng.normal(size=(40, 6)) * (rng.uniform(size=(40, 6)) < 0.6)
    a = a.astype(complex)
    a[:, 5] = rng.normal(size=40) + 1j * rng.normal(size=40)
    d = rng.normal(size=40) + 1j * rng.normal(size=40)
    shared, data, cross = split_complex_design(sp.csr_matrix(a), d, [5])
    problem = LeastSquaresProblem(shared, np.ones(40), data, Partition([0, 1, 2], [3, 4]),
                                  cross)
    sol = solve_least_squares(problem)
    x = np.linalg.lstsq(a, d, rcond=None)[0]
    np.testing.assert_allclose(sol.complex_unknowns, x[:5], atol=1e-12)
    np.testing.assert_allclose(sol.complex_cross, x[5:], atol=1e-12)
    with pytest.raises(EstimationError, match="complex coefficients"):
        split_complex_design(sp.csr_matrix(a), d, [4])


def test_chain_parts_and_separators():
    band = np.zeros((3, 10))     # lower band storage: band[d, j] = C[j + d, j]
    band[0] = 1.0
    band[1, :9] = 1.0            # neighbours linked...
    band[1, [3, 6]] = 0.0        # ...but 3-4 and 6-7
    band[2, [0, 6]] = 1.0        # C[2, 0] inside the first part; C[8, 6] bridges 6-7
    assert chain_parts(band) == [(0, 4), (4, 10)]
    assert chain_parts(np.ones((1, 3))) == [(0, 1), (1, 2), (2, 3)]
    assert chain_parts(np.zeros((2, 0))) == []
    part = separate_nodes(Partition(np.arange(8), [8, 9]), 2, [1, 3])
    np.testing.assert_array_equal(part.chain, [0, 1, 4, 5])
    np.testing.assert_array_equal(part.dense, [8, 9, 2, 3, 6, 7])
    assert evenly_spaced_nodes(12, 4).tolist() == [4, 8]
    assert evenly_spaced_nodes(10, 4).tolist() == [5]          # round(10 / 4) = 2 parts
    assert evenly_spaced_nodes(5, 4).size == 0


def test_bad_partitions_and_singular_systems_raise():
    problem, _ = chain_problem(k=10, m=4)
    chain, dense = problem.partition.chain, problem.partition.dense
    Partition(chain, dense)                                   # the exact split is fine
    for bad_dense in (dense[:-1], np.append(dense, 0)):      # one missing, one twice
        with pytest.raises(EstimationError, match="split the unknowns exactly"):
            Partition(chain, bad_dense)
    with pytest.raises(EstimationError, match="sigmas"):
        LeastSquaresProblem(problem.design, np.zeros(problem.design.shape[0]),
                            problem.data, problem.partition)
    # an unknown no row touches: singular
    design = sp.hstack([problem.design, sp.csr_matrix((problem.design.shape[0], 1))])
    part = Partition(chain, np.append(dense, design.shape[1] - 1))
    with pytest.raises(EstimationError, match="positive definite|singular"):
        solve_least_squares(LeastSquaresProblem(design.tocsr(), problem.sigma,
                                                problem.data, part))


def test_huber_weights():
    w = huber_weights(np.array([0.5, -1.0, 3.0, 4j]), 1.5)
    np.testing.assert_allclose(w, [1.0, 1.0, 0.5, 1.5 / 4])
    with pytest.raises(ValueError):
        huber_weights([1.0], 0.0)


@pytest.mark.parametrize("n_cross", [0, 2])
def test_hat_trace_estimates_the_dense_hat_diagonal(n_cross):
    """Hutchinson's estimate of tr(H) over a row group matches the dense hat matrix
    (to its sampling error) and `with_data` equals a fresh solve."""
    problem, _ = chain_problem(n_cross=n_cross)
    sol = solve_least_squares(problem)
    a = problem.design.toarray()
    z = np.zeros_like(a)
    c = problem.cross
    be, bn = np.hstack([c.real, -c.imag]), np.hstack([c.imag, c.real])
    w = np.concatenate([problem.sigma] * 2)[:, None]
    stacked = np.block([[a, z, be], [z, a, bn]]) / w
    hat = stacked @ np.linalg.solve(stacked.T @ stacked, stacked.T)
    rows = np.arange(0, 60)
    r = problem.design.shape[0]
    exact = np.trace(hat[np.ix_(rows, rows)]) + np.trace(hat[np.ix_(rows + r, rows + r)])
    estimate = problem.hat_trace(sol, rows, n_probes=400, seed=1)
    assert estimate == pytest.approx(exact, rel=0.05)
    again = sol.with_data(*problem.right_hand_sides(problem.data))
    np.testing.assert_allclose(again.unknowns, sol.unknowns, rtol=1e-10, atol=1e-12)
