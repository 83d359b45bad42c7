"""The inverse's structured solve (banded chain + dense profile block, low-rank IRLS
reweighting) against the general sparse LU (`SparseLeastSquares`) it replaced."""

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp

from glider_adcp_nav.estimators import inverse
from glider_adcp_nav.estimators.chain_solver import BlockedBandSolver, schur_solve
from glider_adcp_nav.estimators.linalg import (ChainLayout, ChainLeastSquares,
                                               SparseLeastSquares)
from glider_adcp_nav.simulation import load_scenario, simulate_dive

EPS = np.finfo(float).eps


def _sparse_lu(layout, sigma, previous, prime=None):
    return SparseLeastSquares(layout.design, sigma)


def _chain_problem(seed=3, k=37, m=6):
    """A small inverse-like design: per node j a velocity u_j (chain), a position X_j
    (chain), m profile nodes (dense); ADCP-like rows u_o - u_j, second differences of
    u, trapezoid rows, and position fixes."""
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
    for j in range(1, k - 1):
        add([j - 1, j, j + 1], [1.0, -2.0, 1.0])
    for j in range(1, k):
        add([k + m + j, k + m + j - 1, j - 1, j], [1.0, -1.0, -0.5, -0.5])
    for i in range(1, m - 1):
        add([k + i - 1, k + i, k + i + 1], [1.0, -2.0, 1.0])
    add([k + m], [1.0])
    add([k + m + k - 1], [1.0])
    r = np.concatenate([[n] * len(c) for n, c in enumerate(cols)])
    design = sp.csr_matrix((np.concatenate(vals), (r, np.concatenate(cols))),
                           shape=(len(cols), 2 * k + m))
    sigma = rng.uniform(0.5, 2.0, design.shape[0])
    chain = np.column_stack([np.arange(k), k + m + np.arange(k)]).ravel()
    return design, sigma, chain, np.arange(k, k + m), rng


def test_blocked_band_solver_equals_lapack():
    rng = np.random.default_rng(0)
    for n, w, r in [(203, 4, 70), (13, 4, 3), (9, 0, 2), (50, 9, 130), (60, 5, 400)]:
        ab = rng.normal(size=(w + 1, n)) * 0.3
        ab[0] = 5.0
        factor = sla.cholesky_banded(ab, lower=True)
        b = rng.normal(size=(n, r))
        ref = sla.cho_solve_banded((factor, True), b)
        # Diagonally dominant (cond ~ 2): both agree to rounding; 1e-12 leaves room.
        np.testing.assert_allclose(BlockedBandSolver(factor).solve(b), ref, atol=1e-12)
        np.testing.assert_allclose(BlockedBandSolver(factor, 4).solve(b[:, 0]), ref[:, 0],
                                   atol=1e-12)


def test_real_schur_solve_several_columns_and_block_variances():
    """The all-real path of schur_solve with a band of 4 (blocks of 4, padded to a whole
    number of blocks) against the dense inverse."""
    design, sigma, chain, dense, rng = _chain_problem()
    a = design.toarray() / sigma[:, None]
    full = a.T @ a
    perm = np.concatenate([chain, dense])
    p = full[np.ix_(perm, perm)]
    nc = chain.size
    eta = rng.normal(size=(p.shape[0], 3))
    sol = schur_solve(sp.csr_matrix(p[:nc, :nc]), sp.csr_matrix(p[:nc, nc:]), eta[:nc],
                      p[nc:, nc:], eta[nc:], bandwidth=4, block=4)
    inv = np.linalg.inv(p)
    x = np.linalg.solve(p, eta)
    # cond(p) ~ 1e4 here: 1e-9 relative agreement is 1e5 x the rounding bound.
    scale = np.abs(x).max()
    np.testing.assert_allclose(np.concatenate([sol.x_chain, sol.x_dense]), x,
                               atol=1e-9 * scale)
    x_c, x_d = sol.solve(eta[:nc, :1], eta[nc:, :1])
    np.testing.assert_allclose(np.concatenate([x_c, x_d])[:, 0], x[:, 0], atol=1e-9 * scale)
    v = np.diag(inv)
    np.testing.assert_allclose(sol.chain_covariance_diagonal(np.arange(nc - 1)),
                               v[:nc - 1], rtol=1e-9)
    np.testing.assert_allclose(sol.dense_covariance_diagonal(), v[nc:], rtol=1e-9)


@pytest.mark.parametrize("split", [False, True])
def test_chain_least_squares_and_reweighting_equal_sparse_lu(split):
    design, sigma, chain, dense, rng = _chain_problem()
    if split:
        # Two pairs of nodes (u, X) join the dense block: the chain falls apart into three
        # parts, solved packed (`chain_solver._solve_by_parts`).
        sep = np.isin(chain, [11, 12, 25, 26, 37 + 6 + 11, 37 + 6 + 12, 37 + 6 + 25,
                              37 + 6 + 26])
        chain, dense = chain[~sep], np.concatenate([dense, chain[sep]])
    layout = ChainLayout(design, chain, dense)
    assert layout.bandwidth == 4
    data = rng.normal(size=(design.shape[0], 2))
    extra = rng.normal(size=(design.shape[1], 3))
    base = ChainLeastSquares(layout, sigma)
    if split:
        assert len(base._solution.segments) == 3
    # IRLS-like: a few rows down-weighted, then a set with new rows (new U columns), then
    # a subset of it (columns of the kept U), then so many that a fresh factorisation is
    # made.
    first = rng.choice(60, 5, replace=False)
    second = np.union1d(first[:3], rng.choice(60, 6, replace=False))
    kept = []
    for changed in (first, second, second[::2], np.arange(design.shape[0])):
        s2 = sigma.copy()
        s2[changed] /= np.sqrt(rng.uniform(0.05, 0.95, changed.size))
        ref = SparseLeastSquares(design, s2)
        for ls in (ChainLeastSquares(layout, s2), base.reweighted(s2)):
            want = ref.apply_inverse(np.column_stack([ref.rhs(data), extra]))
            got = ls.solve_with(data, extra)
            # cond(N) ~ 1e4-1e5 for this design: 1e-9 relative is far above rounding
            # and far below any modelling error (a wrong sign is O(1)).
            np.testing.assert_allclose(got, want, atol=1e-9 * np.abs(want).max())
            np.testing.assert_allclose(ls.covariance_diagonal(), ref.covariance_diagonal(),
                                       rtol=1e-9)
            np.testing.assert_allclose(ls.apply_inverse(extra), ref.apply_inverse(extra),
                                       atol=1e-9 * np.abs(want).max())
        kept.append(base._last_low_rank)
    # The second set (new rows) got U columns of its own; the third (a subset) reused
    # them.
    np.testing.assert_array_equal(kept[1].changed, second)
    assert kept[2] is kept[1]


def _fields(sol):
    out = {"ttw_scale": np.array([sol.ttw_scale, sol.ttw_heading_offset_rad])}
    for p in sol.profiles:
        for f in ("velocity_east_m_s", "velocity_north_m_s", "std_east_m_s", "std_north_m_s"):
            out[f"{p.label}.{f}"] = getattr(p, f)
    for f in ("east_m", "north_m", "east_std_m", "north_std_m", "velocity_otg_east_m_s",
              "velocity_otg_north_m_s", "velocity_ttw_east_m_s"):
        out[f] = getattr(sol.track, f)
    return out


@pytest.mark.parametrize("two_profiles, robust, part_nodes", [
    (True, True, None), (True, False, None), (False, True, None), (True, True, 12),
    (False, False, 12)])
def test_structured_inverse_equals_sparse_lu_inverse(two_profiles, robust, part_nodes,
                                                     monkeypatch):
    """The whole inverse (values and std of profiles and track) through the structured
    solve with low-rank IRLS equals the previous sparse-LU solve (one factorisation per
    IRLS iteration) on a small dive; also with the chain cut into pieces of 12 nodes
    (separators in the dense block, `chain_layout`)."""
    if part_nodes is not None:
        monkeypatch.setattr(inverse, "PART_NODES", part_nodes)
    record = simulate_dive(load_scenario("realtime_subset"), 4).record
    config = inverse.InverseConfig(robust=robust)
    new = inverse._solve(record, config, two_profiles)
    old = inverse._solve(record, config, two_profiles, _sparse_lu)
    assert new.diagnostics["robust_iterations"] == old.diagnostics["robust_iterations"]
    assert new.diagnostics["downweighted_cells"] == old.diagnostics["downweighted_cells"]
    # Tolerance from the conditioning: the scaled normal matrix has condition number
    # kappa ~ 1e9-1e10 (absolute positions known to metres, node-to-node steps to 1 cm),
    # so two backward-stable factorisations in different orders agree to ~kappa * eps
    # relative (measured 0.1-0.3 kappa eps); 2 kappa eps keeps a margin while a wrong
    # term (sign, missing row, wrong Woodbury update) is orders of magnitude larger.
    s = inverse.inverse_system(record, config, two_profiles=two_profiles)
    a = s.design.toarray() / s.sigma[:, None]
    normal = a.T @ a
    d = 1.0 / np.sqrt(np.diag(normal))
    eig = np.linalg.eigvalsh(normal * d[:, None] * d[None, :])
    rel = 2.0 * eig[-1] / eig[0] * EPS
    assert rel < 1e-5  # the premise of the tolerance: not a degenerate system
    # The bottom separator (and the pieces' separators) split the chain: the split path
    # is the one tested.
    from glider_adcp_nav.estimators.chain_solver import chain_segments
    layout = inverse.chain_layout(s)
    pieces = len(chain_segments(layout.blocks(1.0 / s.sigma ** 2)[0]))
    assert pieces == (int(two_profiles) + 1 if part_nodes is None else s.k // part_nodes)
    a_f, b_f = _fields(new), _fields(old)
    for key in a_f:
        scale = np.nanmax(np.abs(b_f[key]))
        np.testing.assert_allclose(a_f[key], b_f[key], atol=rel * scale, rtol=0,
                                   err_msg=key)


@pytest.mark.parametrize("m", [6, 24])   # 24 profile nodes: the blocked band solve per part
def test_split_chain_schur_solve_equals_dense(m):
    """Two nodes moved from the chain to the dense block (the two-profile inverse's
    bottom separator) split the chain in two independent parts (`chain_segments`);
    solution, chain and dense variances still equal the dense inverse."""
    from glider_adcp_nav.estimators.chain_solver import chain_segments
    k = 37
    design, sigma, _, _, rng = _chain_problem(k=k, m=m)
    sep = np.array([17, 18])
    nodes = np.setdiff1d(np.arange(k), sep)
    chain = np.column_stack([nodes, k + m + nodes]).ravel()
    dense = np.concatenate([np.arange(k, k + m), sep, k + m + sep])
    a = design.toarray() / sigma[:, None]
    perm = np.concatenate([chain, dense])
    p = (a.T @ a)[np.ix_(perm, perm)]
    nc = chain.size
    layout = ChainLayout(design, chain, dense)
    band, _, _ = layout.blocks(1.0 / sigma ** 2)
    assert chain_segments(band) == [(0, 34), (34, nc)]
    eta = rng.normal(size=(p.shape[0], 2))
    sol = schur_solve(band, sp.csr_matrix(p[:nc, nc:]), eta[:nc], p[nc:, nc:], eta[nc:],
                      bandwidth=layout.bandwidth, block=4, chain_is_band=True)
    assert sol.segments is not None and len(sol.segments) == 2
    inv, x = np.linalg.inv(p), np.linalg.solve(p, eta)
    # As above: cond(p) ~ 1e4, 1e-9 relative is far above rounding, far below any error.
    scale = np.abs(x).max()
    np.testing.assert_allclose(np.concatenate([sol.x_chain, sol.x_dense]), x,
                               atol=1e-9 * scale)
    v = np.diag(inv)
    np.testing.assert_allclose(sol.chain_covariance_diagonal(np.arange(nc)), v[:nc],
                               rtol=1e-9)
    # Both ways to diag(C^-1): forward solves of a few unit vectors (part by part, from
    # the first wanted row) and the Takahashi recursion over the whole chain.
    from glider_adcp_nav.estimators.chain_solver import block_chain_inverse_diagonal
    few = np.array([nc - 1, 3, 40, 35, 0])
    np.testing.assert_allclose(sol._chain_inverse_diagonal_at(few),
                               block_chain_inverse_diagonal(sol.chain_factor, 4)[few],
                               rtol=1e-12)
    np.testing.assert_allclose(sol.dense_covariance_diagonal(), v[nc:], rtol=1e-9)
    # Later solves part by part: unit vectors in one part only (as the IRLS update's
    # columns), many of them (the blocked path), and dense right-hand sides.
    e = np.zeros((p.shape[0], 20))
    e[rng.choice(nc, 20, replace=False), np.arange(20)] = 1.0
    for b in (e, eta[:, :1], np.column_stack([e, eta])):
        x_c, x_d = sol.solve(b[:nc], b[nc:])
        np.testing.assert_allclose(np.concatenate([x_c, x_d]), np.linalg.solve(p, b),
                                   atol=1e-9 * np.abs(inv).max())


def test_separator_blocks_cut_even_parts():
    from glider_adcp_nav.estimators.chain_solver import separator_blocks
    assert separator_blocks(10, 4).tolist() == [5]            # round(10 / 4) = 2 parts
    assert separator_blocks(12, 4).tolist() == [4, 8]
    assert separator_blocks(5, 4).size == 0                   # one part: nothing to cut
    assert separator_blocks(0, 4).size == 0


def test_part_groups_run_consecutive_parts_up_to_the_row_limit():
    from glider_adcp_nav.estimators.chain_solver import part_groups
    parts = [(0, 300), (300, 550), (550, 1400), (1400, 1600), (1600, 1700)]
    assert part_groups(parts, 600) == [(0, 550), (550, 1400), (1400, 1700)]
    assert part_groups(parts[:1], 600) == [(0, 300)]
    assert part_groups(parts, 10) == parts                    # every part alone
    assert part_groups(parts, 10_000) == [(0, 1700)]


def test_chain_layout_needs_an_exact_split_of_the_unknowns():
    from glider_adcp_nav.errors import EstimationError
    k, m = 37, 6
    design, _, _, _, _ = _chain_problem(k=k, m=m)
    chain = np.column_stack([np.arange(k), k + m + np.arange(k)]).ravel()
    dense = np.arange(k, k + m)
    ChainLayout(design, chain, dense)                        # the exact split is fine
    for bad_dense in (dense[:-1], np.append(dense, 0)):      # one missing, one twice
        with pytest.raises(EstimationError, match="split the unknowns exactly"):
            ChainLayout(design, chain, bad_dense)
