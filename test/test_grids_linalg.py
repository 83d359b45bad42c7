"""Grids and sparse least squares: sparse == dense on tiny problems."""

import numpy as np
import pytest
import scipy.sparse as sp

from glider_adcp_nav.errors import EstimationError, ValidationError
from glider_adcp_nav.estimators import grids

from reference_solver import SparseLeastSquares

T0 = 1.7e9

# Round-off tolerance: the tiny problems below are well conditioned (cond < 1e4), so a
# sparse factorisation and a dense QR agree to ~1e-12 relative; 1e-9 leaves headroom.
TOL = 1e-9


def test_depth_grid_covers_range_on_multiples_of_bin():
    z = grids.depth_grid(-0.4, 9.1, 2.0)
    np.testing.assert_allclose(z, [0, 2, 4, 6, 8, 10])
    z = grids.depth_grid(3.0, 3.0, 2.0)  # a single depth still gets an interval
    np.testing.assert_allclose(z, [2, 4])
    with pytest.raises(ValidationError, match="bin_m"):
        grids.depth_grid(0, 10, 0.0)
    with pytest.raises(ValidationError, match="max_depth_m"):
        grids.depth_grid(10, 0, 1.0)


def test_time_grid_is_superset_with_gap_filling():
    t = T0 + np.array([0.0, 5, 10, 30, 35])
    g = grids.time_grid(t, T0 - 12, T0 + 50)
    assert g.spacing_s == pytest.approx(5.0)  # the 20 s gap is excluded from the mean
    np.testing.assert_array_equal(g.time_s[g.ensemble_index], t)
    assert g.time_s[0] == T0 - 12 and g.time_s[-1] == T0 + 50
    assert np.all(np.diff(g.time_s) > 0)
    assert np.diff(g.time_s).max() <= 5.0 + 1e-9  # every gap filled at <= the spacing
    with pytest.raises(EstimationError, match="two ADCP ensembles"):
        grids.time_grid(t[:1], T0, T0 + 10)
    g = grids.time_grid(t[:1], T0, T0 + 10, spacing_s=2.0)
    assert g.size == 6


def test_time_grid_keeps_every_ensemble_time_near_time_zero():
    # Relative times around 0 (a record whose clock starts at the dive): a + (b - a)
    # is not always b there, and an interval end one ulp below an ensemble time once
    # hid it from the node lookup (AssertionError in about half of these grids).
    rng = np.random.default_rng(7)
    for _ in range(40):
        t = np.cumsum(rng.exponential(15.0, size=int(rng.integers(2, 400))))
        t = t + np.cumsum((rng.random(t.size) < 0.02) * rng.uniform(50.0, 900.0, t.size))
        g = grids.time_grid(t, t[0] - rng.uniform(0.0, 600.0), t[-1] + rng.uniform(0.0, 600.0),
                            extra_times_s=rng.uniform(t[0], t[-1], 3))
        # Every ensemble time is a node, except those within CLOSE_STAMP_S after the
        # previous one, which share its node (#14: near-coincident nodes are singular).
        np.testing.assert_array_equal(g.time_s[g.ensemble_index], grids.merge_close_times(t))
        assert np.all(np.diff(g.time_s) > grids.CLOSE_STAMP_S)
        # (intervals up to GAP_FACTOR spacings stay whole; longer ones are filled)
        assert np.diff(g.time_s).max() <= grids.GAP_FACTOR * g.spacing_s * (1 + 1e-12)


def test_interpolation_matrix_is_linear_and_clamped():
    nodes = np.array([0.0, 2.0, 5.0])
    m = grids.interpolation_matrix(nodes, [-1.0, 1.0, 3.5, 5.0, 9.0]).toarray()
    f = np.array([1.0, 3.0, -3.0])
    np.testing.assert_allclose(m @ f, [1.0, 2.0, 0.0, -3.0, -3.0])
    np.testing.assert_allclose(m.sum(axis=1), 1.0)
    dense = grids.interpolation_matrix(nodes, [-1.0, 1.0, 3.5, 5.0, 9.0], dense=True)
    np.testing.assert_array_equal(dense, m)


def test_difference_operators_are_exact_for_polynomials():
    rng = np.random.default_rng(1)
    x = np.cumsum(rng.uniform(0.5, 2.0, 12))
    np.testing.assert_allclose(grids.second_difference_matrix(x) @ (3 * x ** 2 + x), 6.0,
                               rtol=1e-9)
    np.testing.assert_allclose(grids.first_difference_matrix(x) @ (4 * x - 1), 4.0, rtol=1e-9)


def test_trapezoid_operators_agree():
    rng = np.random.default_rng(2)
    x = np.cumsum(rng.uniform(0.5, 2.0, 9))
    f = np.sin(x)
    cum = grids.cumulative_trapezoid(f, x)
    assert cum[0] == 0
    np.testing.assert_allclose(grids.cumulative_trapezoid_matrix(x) @ f, cum, atol=1e-12)
    assert grids.trapezoid_weights(x) @ f == pytest.approx(cum[-1], abs=1e-12)
    c = grids.cumulative_trapezoid_matrix(x, rows=[0, 4])
    np.testing.assert_allclose(c @ f, cum[[0, 4]], atol=1e-12)
    # Piecewise-linear integrand: the trapezoid rule is exact.
    assert grids.trapezoid_weights(x) @ (2 * x) == pytest.approx(x[-1] ** 2 - x[0] ** 2)


def test_split_descent_ascent_at_bottom_time():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    np.testing.assert_array_equal(grids.split_descent_ascent(t, 1.0), [False, False, True, True])


def _tiny_problem(rng, complex_):
    a = sp.random(40, 12, density=0.3, random_state=3) + sp.eye(40, 12)
    if complex_:
        a = a + 1j * sp.random(40, 12, density=0.1, random_state=4)
    sigma = rng.uniform(0.5, 2.0, 40)
    data = rng.normal(size=40) + (1j * rng.normal(size=40) if complex_ else 0.0)
    dense = rng.normal(size=(2, 12))
    tau = np.array([0.3, 1.0])
    e = rng.normal(size=2)
    stacked = np.vstack([a.toarray() / sigma[:, None], dense / tau[:, None]])
    rhs = np.concatenate([data / sigma, e / tau])
    return a, sigma, data, dense, tau, e, stacked, rhs


@pytest.mark.parametrize("complex_", [False, True])
def test_sparse_solution_and_covariance_equal_dense(complex_):
    rng = np.random.default_rng(5)
    a, sigma, data, dense, tau, e, stacked, rhs = _tiny_problem(rng, complex_)
    ls = SparseLeastSquares(a, sigma, dense, tau)
    x_dense = np.linalg.lstsq(stacked, rhs, rcond=None)[0]
    cov = np.linalg.inv(stacked.conj().T @ stacked)
    np.testing.assert_allclose(ls.solve(data, e), x_dense, atol=TOL)
    np.testing.assert_allclose(ls.covariance_diagonal(), np.diag(cov).real, atol=TOL)
    np.testing.assert_allclose(ls.covariance_columns([2, 7]), cov[:, [2, 7]], atol=TOL)
    funcs = rng.normal(size=(5, 12))
    np.testing.assert_allclose(ls.functional_variance(funcs),
                               np.diag(funcs @ cov @ funcs.T).real, atol=TOL)
    np.testing.assert_allclose(ls.functional_variance(sp.csr_matrix(funcs)),
                               np.diag(funcs @ cov @ funcs.T).real, atol=TOL)
    chi2 = np.sum(np.abs(stacked @ x_dense - rhs) ** 2)
    assert ls.chi2(ls.solve(data, e), data, e) == pytest.approx(chi2, rel=1e-9)


def test_multiple_right_hand_sides_reuse_the_factor():
    rng = np.random.default_rng(6)
    a, sigma, data, dense, tau, e, stacked, rhs = _tiny_problem(rng, False)
    ls = SparseLeastSquares(a, sigma, dense, tau)
    data2 = np.column_stack([data, 2 * data])
    x2 = ls.solve(data2, np.column_stack([e, 2 * e]))
    np.testing.assert_allclose(x2[:, 1], 2 * x2[:, 0], atol=TOL)


def test_complex_variance_is_per_component_variance():
    # Monte Carlo: circular noise of per-component sigma; the empirical variance of the
    # real part of the estimate must match the reported variance. 4000 draws give a
    # relative standard error of sqrt(2/4000) = 2.2 %, so 10 % is a > 4-sigma bound.
    rng = np.random.default_rng(7)
    a = sp.csr_matrix(rng.normal(size=(30, 4)) + 1j * rng.normal(size=(30, 4)))
    sigma = rng.uniform(0.5, 1.5, 30)
    ls = SparseLeastSquares(a, sigma)
    noise = sigma[:, None] * (rng.normal(size=(30, 4000)) + 1j * rng.normal(size=(30, 4000)))
    est = ls.solve(noise)
    var = ls.covariance_diagonal()
    np.testing.assert_allclose(est.real.var(axis=1), var, rtol=0.1)
    np.testing.assert_allclose(est.imag.var(axis=1), var, rtol=0.1)


def test_singular_system_raises_estimation_error():
    a = sp.csr_matrix(np.array([[1.0, 1.0], [2.0, 2.0]]))
    with pytest.raises(EstimationError, match="singular"):
        SparseLeastSquares(a, [1.0, 1.0])
    with pytest.raises(EstimationError, match="sigmas"):
        SparseLeastSquares(sp.eye(2), [1.0, 0.0])
