"""Global least-squares inverse of one dive (paper section III), one or two profiles.

Notation: horizontal vectors are complex numbers, east + i north. East and north share
one real design matrix (its normal matrix factorised once, `linalg.ChainLeastSquares`);
they are coupled only through the complex flight-model scale a, which can rotate as well
as scale.

Unknowns (complex; k time nodes, m depth nodes, P = 1 or 2 profiles, q scale nodes):

    x = [ u_g(t_0) .. u_g(t_{k-1}),            glider over-ground velocity, m/s
          u_o^1(z_0) .. u_o^1(z_{m-1}),         ocean velocity profile(s), m/s
          (u_o^2(z_0) .. u_o^2(z_{m-1})),       (two profiles: 1 = descent, 2 = ascent)
          X(t_0) .. X(t_{k-1}) ]                glider position east/north of the datum, m
    a(s_0) .. a(s_{q-1})                        complex TTW scale at the scale nodes
                                                (if fit_ttw_scale; eliminated by a small
                                                Schur complement, `_SharedSolve`)

The time nodes t_j are the ADCP ensemble times and the GPS fix times plus gap-filling
nodes at the mean ensemble spacing (`grids.time_grid`) over the span from the first to
the last fix used: the pre- and post-dive fixes and, with `use_surface_fixes`, the
other fixes of the surface intervals within `surface_fix_window_s` (they measure the
surface drift before and after the dive). The depth nodes z_i are regular at
`depth_bin_m` from the surface to the deepest cell; a profile is piecewise linear between
them, u_o(z) = (1-w) u_o(z_i) + w u_o(z_{i+1}) (`grids.interpolation_matrix`). Which
profile a row uses is set by the descent/ascent split at the time of maximum depth
(`DiveRecord.bottom_time_s`, `grids.split_descent_ascent`). a(t) is piecewise linear on
q nodes spread over the submerged interval at most `ttw_scale_node_spacing_s` apart
(q = 1: one constant a).

Physics: the ADCP measures water relative to the glider, u_a(z, t) = u_o(z) - u_g(t);
the glider moves with the water at its depth plus its through-the-water velocity,
u_g(t) = u_o(z_g(t)) + u_p(t), and the true u_p is a(t) * u_p_model (the flight model's
velocity scaled by |a| and rotated by arg a).

Rows (each weighted by 1/sigma^2, sigma from `InverseConfig`):

1. ADCP, every valid cell c of ensemble e (time t_e, cell depth z_c):
       u_o(z_c) - u_g(t_e) = u_a,c                             sigma = adcp_noise_m_s
2. TTW, every time node j (glider depth z_g(t_j)):
       u_g(t_j) - u_o(z_g(t_j)) - a(t_j) u_p_model(t_j) = 0     sigma = ttw_noise_m_s
   (this is the correct sign; the paper prints u_o - u_g). Linear in (u_g, u_o, a).
   Without fitting a the row is u_g - u_o(z_g) = u_p_model. In the surface intervals
   (outside the submerged interval) u_p_model = 0 - the glider drifts with the water -
   with sigma = surface_drift_noise_m_s for windage and the shear between the surface
   and the top node. Submerged nodes outside the span of the TTW samples get
   u_p_model = 0 with sigma = UNCOVERED_TTW_NOISE_M_S (practically no information; it
   only keeps the system determined). A record without TTW samples raises
   EstimationError.
3. glider smoothness, every interior time node j:
       h^2 d2u_g/dt2 (t_j) = 0                                  sigma = glider_smoothness_m_s
   with h the nominal node spacing (a second difference per time step).
4. ocean smoothness, every interior depth node i of each profile:
       dz^2 d2u_o/dz2 (z_i) = 0                                 sigma = ocean_smoothness_m_s
5. two profiles only, every depth node z_i within bottom_match_range_m above the
   deepest glider depth z_b (the same water, sampled by both within minutes; one node at
   z_b alone is too weak a tie, as the ADCP rarely sees z_b itself):
       u_o^1(z_i) - u_o^2(z_i) = 0                              sigma = bottom_match_m_s
   and, for every pair of neighbouring nodes, the difference d = u_o^1 - u_o^2 changes
   slowly with depth (descent and ascent see the same water hours apart; they differ by
   its change, tides and inertial waves of large vertical scale): d is a random walk in
   depth from the bottom match reaching profile_difference_m_s (std) over the dive
   depth H:
       d(z_{i+1}) - d(z_i) = 0            sigma = profile_difference_m_s sqrt(dz / H)
   Without it each leg's shape rests on its own ADCP shear alone, whose integration
   error grows like a random walk with depth; with it both legs share that work, while
   a smooth difference of the size the prior allows is still resolved.
6. TTW-scale prior, every scale node l:  a(s_l) = 1           sigma = ttw_scale_prior_std
   and neighbours a(s_{l+1}) - a(s_l) = 0                     sigma = ttw_scale_drift_std
   (a model 1.5x too slow needs |a| = 1.5; the prior is wide enough not to resist that:
   the data - the ADCP cells next to the glider measure -a u_p directly - dominate.)
7. positions, every pair of neighbouring nodes (the trapezoid rule):
       X(t_j) - X(t_{j-1}) - (t_j - t_{j-1}) (u_g(t_{j-1}) + u_g(t_j)) / 2 = 0
                                                               sigma = INTEGRATION_ERROR_M
   Positions as unknowns keep every GPS row sparse (a displacement row of velocities
   would be dense and, added by Woodbury to a matrix that barely knows the absolute
   level, loses digits), and their variance is a diagonal entry of the covariance.
8. level prior, at the depth node nearest the deepest glider depth (descent profile):
       u_o(z_deep) = 0                                          sigma = deep_current_prior_m_s
   Rows 1-5 are all *relative* (u_o - u_g, u_g - u_o): a common shift of u_o and u_g
   changes none of them, so only GPS fixes the absolute level. This weak prior (deep
   currents are weak) makes the problem determined without a post-dive fix and gives
   the honest, large uncertainty then; with both fixes its effect is negligible.
9. GPS, every fix f used (time node j_f), in the local tangent plane of the datum (the
   pre-dive fix, else the post-dive fix):
       X(t_{j_f}) = X_f   (X = 0 for the datum fix)             sigma = the fix's error
   Positions are relative to the datum fix's *reported* position; the true position
   there differs by that fix's error, which the std includes. Without any fix,
   X(t_0) = 0 and positions are relative.

Solver: the normal matrix N = A^T W A has the shape of the state-space one. Ordered as
the chain (u_g(t_j), X(t_j)) per time node -- rows 2, 3, 7, 9 link nodes at most two
apart, a band of 4 -- and the dense block of the profile node(s), N = [[C, M], [M^T, D]]
is solved by `chain_solver.schur_solve` (banded Cholesky of C, dense Cholesky of the
Schur complement S = D - M^T C^-1 M; `linalg.ChainLayout` assembles C, M, D from the
rows with one weighted sum). With two profiles the two time nodes at the bottom join
the dense block: the chain then splits into a descent and an ascent part, each solved
against its own profile only. Further separator pairs every PART_NODES nodes cut each
part into pieces that see only the profile nodes of their depths (`chain_layout`).
IRLS changes only the weights of the down-weighted ADCP cells: later iterations keep
the first factorisation and add the change as a low-rank (Woodbury) term
(`ChainLeastSquares.reweighted`).

Uncertainty: the posterior covariance of the unknowns is N^-1 (plus the rank-2q term of
a), computed once, after the last IRLS iteration, from the factors, no dense inverse:
profile variances are diag(S^-1) (from the inverse of S's triangular factor), position
variances diag(C^-1) (forward solves at the wanted nodes, `SchurSolution`) plus
diag(Y S^-1 Y^T), Y = C^-1 M (`ChainLeastSquares.covariance_diagonal`). Positions are
exact at up to `position_std_max_points` nodes (refined towards the fixes) and
interpolated between.

Honest scaling: with the configured noise levels the a-posteriori variance factor
s0^2 = chi2 / (2 rows - 2 unknowns) should be ~1. When it exceeds 1 the noise levels
were optimistic and every variance is multiplied by s0^2 (`scale_by_variance_factor`);
when it is below 1 the configured (physical) levels are kept: the prior rows (4-6, 8)
count as rows but rarely use their sigma, so s0^2 < 1 is the norm, not evidence of
over-pessimistic noise. The calibration test checks the result on simulated dives.

Robust option (on by default): a Huber loss on the ADCP rows by iteratively reweighted
least squares: each cell's sigma is divided by sqrt(w), w = huber(|r| / adcp_noise_m_s)
of its complex residual (the same weight for east and north), re-solving until the
weights settle.

Data-quality outcomes (`SolutionStatus`): no post-dive fix -> solved with what exists
(the level from the pre-dive surface drift if those fixes exist, else from the level
prior: large position std); no fix at all -> positions relative to the first node;
fewer than `min_ensembles` ensembles with data -> NaN profile and the dead-reckoned
track (with the dive-averaged current when both fixes exist).
"""

from __future__ import annotations

import dataclasses
import math
import time
from types import SimpleNamespace

import numpy as np
import scipy.sparse as sp

from ..config import ConfigBase, setting
from ..dive import DiveRecord
from ..errors import ConfigError
from ..types import CurrentProfile
from ..errors import EstimationError
from . import baselines, grids
from .chain_solver import separator_blocks
from .linalg import ChainLayout, ChainLeastSquares, huber_weights
from .observations import DiveInputs, estimation_time_grid, prepare
from .result import DiveSolution, SolutionStatus, Track

#: One-sigma error (m) of each node-to-node trapezoid step of the position rows: the
#: quadrature error of a smooth velocity over one ensemble interval is ~mm; 1 cm keeps
#: the rows as well conditioned as the data rows and adds < 0.5 m over a dive.
INTEGRATION_ERROR_M = 0.01

#: IRLS stops when no Huber weight changes by more than this. Against the IRLS run to
#: 1e-9: within 0.005 std (profile and position) on simulated dives, within 0.15 std on
#: the real Seaglider dives (some of which never settle: weights keep flipping). 0.1
#: would save one iteration (~1.3 ms) but moves real profiles by up to 0.27 std.
IRLS_WEIGHT_TOL = 0.05

#: Time nodes per independent piece of the chain (`chain_layout`). With the pieces packed
#: into runs (`chain_solver.part_groups`), 128 is ~5 % faster than 256 on a paper-like
#: dive (1080 nodes), and 96-176 are all within 2 % of it.
PART_NODES = 128

#: Error (m/s) of the placeholder TTW row at submerged nodes the flight model does not
#: cover: larger than any glider speed, so the row carries no real information.
UNCOVERED_TTW_NOISE_M_S = 1.0


@dataclasses.dataclass(frozen=True)
class InverseConfig(ConfigBase):
    """Settings of the global inverse (noise levels are one-sigma, per component)."""

    adcp_noise_m_s: float = setting(0.02, "ADCP cell velocity error per component", "m/s")
    gps_error_m: float = setting(0.0, "GPS fix error per horizontal component; 0 = use "
                                 "each fix's horizontal_std_m", "m")
    ttw_noise_m_s: float = setting(0.02, "flight-model TTW velocity error per component "
                                   "after the scale correction", "m/s")
    surface_drift_noise_m_s: float = setting(0.03, "error of 'glider drifts with the top "
                                             "node' where the flight model does not apply "
                                             "(surface intervals)", "m/s")
    ocean_smoothness_m_s: float = setting(0.005, "std of the second difference of the "
                                          "ocean velocity per depth bin", "m/s")
    glider_smoothness_m_s: float = setting(0.05, "std of the second difference of the "
                                           "glider velocity per nominal time step", "m/s")
    deep_current_prior_m_s: float = setting(0.2, "prior std of the ocean velocity at the "
                                            "deepest glider depth (sets the absolute level "
                                            "only without a post-dive fix)", "m/s")
    use_surface_fixes: bool = setting(True, "also use the GPS fixes before the pre-dive "
                                      "fix and after the post-dive fix (surface drift)")
    surface_fix_window_s: float = setting(1800.0, "surface fixes this long before "
                                          "submerging / after surfacing are used", "s")
    depth_bin_m: float = setting(5.0, "depth node spacing of the profile(s)", "m")
    fit_ttw_scale: bool = setting(True, "estimate the complex TTW scale a (speed factor "
                                  "and heading offset of the flight model)")
    ttw_scale_prior_std: float = setting(0.5, "one-sigma width of the prior a ~ 1 (in "
                                         "speed factor; arg a in rad)", "1")
    profile_difference_m_s: float = setting(0.1, "two profiles: prior std of descent "
                                            "minus ascent at the top of the dive (a "
                                            "random walk up from the bottom; 0 = no such "
                                            "prior)", "m/s")
    ttw_scale_node_spacing_s: float = setting(1800.0, "the TTW scale a(t) is piecewise "
                                              "linear on nodes at most this far apart "
                                              "(longer than the dive = one constant a)",
                                              "s")
    ttw_scale_drift_std: float = setting(0.03, "std of the change of a between "
                                         "neighbouring scale nodes", "1")
    bottom_match_m_s: float = setting(0.005, "two profiles: std of descent minus ascent "
                                      "velocity near the deepest glider depth", "m/s")
    bottom_match_range_m: float = setting(20.0, "two profiles: depth range above the "
                                          "deepest glider depth where they must agree", "m")
    robust: bool = setting(True, "Huber loss on the ADCP rows (IRLS); off = plain "
                           "least squares as in the paper")
    huber_threshold: float = setting(2.5, "Huber threshold on |residual| / adcp_noise_m_s "
                                     "(2.5 leaves ~95 % of Gaussian cells at full weight)",
                                     "1")
    robust_max_iterations: int = setting(10, "IRLS iteration limit")
    min_ensembles: int = setting(10, "fewer ensembles with valid cells -> status "
                                 "too_few_ensembles")
    scale_by_variance_factor: bool = setting(True, "multiply variances by the a-posteriori "
                                             "variance factor when it exceeds 1")
    position_std_max_points: int = setting(64, "compute the position std exactly at at most "
                                           "this many evenly spread nodes and interpolate "
                                           "the std linearly between them (0 = every "
                                           "node)")

    def __post_init__(self):
        self.check_positive("adcp_noise_m_s", "ttw_noise_m_s", "surface_drift_noise_m_s",
                            "ocean_smoothness_m_s", "glider_smoothness_m_s", "depth_bin_m",
                            "ttw_scale_prior_std", "bottom_match_m_s", "huber_threshold",
                            "deep_current_prior_m_s", "bottom_match_range_m",
                            "ttw_scale_node_spacing_s", "ttw_scale_drift_std",
                            "surface_fix_window_s")
        self.check_positive("gps_error_m", "profile_difference_m_s", allow_zero=True)
        for name in ("fit_ttw_scale", "robust", "scale_by_variance_factor",
                     "use_surface_fixes"):
            self.check(name, isinstance(getattr(self, name), bool), "must be true or false")
        self.check_integer("robust_max_iterations", minimum=1)
        self.check_integer("min_ensembles", minimum=2)
        self.check_integer("position_std_max_points")
        self.check("position_std_max_points", self.position_std_max_points == 0
                   or self.position_std_max_points >= 2, "must be 0 (all) or >= 2")


def solve_inverse(record: DiveRecord, config: InverseConfig | None = None) -> DiveSolution:
    """One profile for the whole dive (method "inverse")."""
    return _solve(record, config, two_profiles=False)


def solve_two_profile_inverse(record: DiveRecord,
                              config: InverseConfig | None = None) -> DiveSolution:
    """Separate descent and ascent profiles that agree at the bottom (method "inverse2")."""
    return _solve(record, config, two_profiles=True)


def inverse_system(record: DiveRecord, config: InverseConfig | None = None, *,
                   two_profiles: bool = True) -> SimpleNamespace:
    """The assembled rows of the inverse for `record` (for benchmarks and tests):
    ``design`` (sparse, real, shared by east and north), ``data`` (complex),
    ``sigma`` (before any robust reweighting), the unknown layout (``ig``, ``io``, ``ix``,
    ``n``) and the TTW-scale coupling. Raises like `solve_inverse`; a record with too
    few ensembles raises EstimationError here."""
    config = InverseConfig() if config is None else config
    inputs = prepare(record, config.surface_fix_window_s if config.use_surface_fixes else 0.0)
    if len(record.ttw) < 2 or inputs.n_ensembles_with_data < config.min_ensembles:
        raise EstimationError("the record has too few TTW samples or ensembles to assemble")
    return _assemble(record, config, two_profiles, inputs)


# --- assembly ---------------------------------------------------------------------------

class _Rows:
    """COO accumulator of rows with *real* coefficients shared by east and north, and
    complex data (east + i north)."""

    def __init__(self):
        self.rows, self.cols, self.vals, self.data, self.sigma = [], [], [], [], []
        self.n = 0

    def add(self, cols, vals, data, sigma) -> slice:
        """Add r rows; cols/vals are (r, q) arrays (q entries per row)."""
        cols = np.asarray(cols)
        r = cols.shape[0]
        self.rows.append(np.repeat(np.arange(self.n, self.n + r), cols.shape[1]))
        self.cols.append(cols.ravel())
        self.vals.append(np.asarray(vals, dtype=float).ravel())
        self.data.append(np.broadcast_to(np.asarray(data, dtype=complex), (r,)))
        self.sigma.append(np.broadcast_to(np.asarray(sigma, dtype=float), (r,)))
        block = slice(self.n, self.n + r)
        self.n += r
        return block

    def build(self, n_unknowns):
        a = sp.coo_matrix((np.concatenate(self.vals),
                           (np.concatenate(self.rows), np.concatenate(self.cols))),
                          shape=(self.n, n_unknowns)).tocsr()
        return a, np.concatenate(self.data), np.concatenate(self.sigma).copy()


def _two_columns(z) -> np.ndarray:
    """Complex (r,) -> real (r, 2) [east, north]."""
    z = np.asarray(z)
    return np.column_stack([z.real, z.imag])


class _SharedSolve:
    """East and north share the real design A (ny unknowns each); the complex TTW scale
    a(t), piecewise linear on q scale nodes (a_l = ar_l + i ai_l), couples them through
    the TTW rows only. A TTW row j with scale-node weights W_jl adds -sum_l W_jl a_l p_j:
        east:  -sum_l W_jl (ar_l p_e - ai_l p_n),  north: -sum_l W_jl (ai_l p_e + ar_l p_n),
    i.e. columns B_e = [-W p_e, W p_n], B_n = [-W p_n, -W p_e] over (ar, ai).
    With N = A^T W A (`ChainLeastSquares`) factorised once, the
    2q scale unknowns are eliminated by a small Schur complement:
        y_c = h_c - G_c a,  h_c = N^-1 b_c,  G_c = N^-1 A^T W B_c,
        S = Q + P - sum_c (A^T W B_c)^T G_c,   Cov(a) = S^-1,
        Cov(y_c) = N^-1 + G_c S^-1 G_c^T,
    with P the prior precision of a (rows 6) and Q = sum_c B_c^T W B_c.
    """

    @staticmethod
    def scale_columns(design, sigma, ttw_rows, coupling, data, prior_rows, prior_sigma,
                      prior_mean):
        """The TTW-scale terms of the class docstring that IRLS never changes (only the
        TTW rows and the prior enter, whose weights it leaves alone): B_e, B_n, the extra
        right-hand sides [A^T W B_e, A^T W B_n] of every solve, and Q + P with its
        right-hand side; None without a scale fit. Computed once per dive."""
        if ttw_rows is None:
            return None
        w = 1.0 / np.asarray(sigma, dtype=float)[ttw_rows] ** 2
        c_r, c_i = coupling.real, coupling.imag                 # (r_T, q): -W_jl p_j
        b_e = np.hstack([c_r, -c_i])                           # d(row_e)/d(ar, ai)
        b_n = np.hstack([c_i, c_r])
        a_t = design[ttw_rows].T
        extra = a_t @ np.hstack([w[:, None] * b_e, w[:, None] * b_n])
        # Prior rows act on ar and ai alike (real coefficients, complex data).
        pw = 1.0 / np.asarray(prior_sigma) ** 2
        r_w = prior_rows * pw[:, None]
        p_block = prior_rows.T @ r_w
        zero = np.zeros_like(p_block)
        pm = np.asarray(prior_mean, dtype=complex)
        d = _two_columns(np.asarray(data)[ttw_rows])
        q_mat = b_e.T @ (w[:, None] * b_e) + b_n.T @ (w[:, None] * b_n) + \
            np.block([[p_block, zero], [zero, p_block]])
        q_vec = b_e.T @ (w * d[:, 0]) + b_n.T @ (w * d[:, 1]) + \
            np.concatenate([r_w.T @ pm.real, r_w.T @ pm.imag])
        # base_products: (X, m^T G, m^T h) of the base solution X, filled by the first
        # `_SharedSolve` on it and reused by the IRLS iterations that keep X.
        return SimpleNamespace(ttw_rows=ttw_rows, b_e=b_e, b_n=b_n, extra=extra,
                               q_mat=q_mat, q_vec=q_vec, prior_rows=prior_rows,
                               prior_w=pw, prior_mean=pm, base_products=None)

    @staticmethod
    def rhs_columns(data, columns, n_unknowns):
        """(data as [east, north], extra right-hand sides) of `ChainLeastSquares.solve_with`
        (also its `prime`)."""
        extra = np.zeros((n_unknowns, 0)) if columns is None else columns.extra
        return _two_columns(data), extra

    def __init__(self, ls: ChainLeastSquares, data, columns, prime=None):
        self.ls = ls
        d, extra = self.rhs_columns(data, columns, ls.n_unknowns) if prime is None else prime
        self.fit = columns is not None
        if not self.fit:
            self.y = ls.solve_with(d, extra)
            self.a = np.zeros(0)
            self.g = {}
            self.s_inv = np.zeros((0, 0))
            return
        q2 = columns.b_e.shape[1]
        m_e, m_n = extra[:, :q2], extra[:, q2:]
        # solve_with = X - U Z (a reweighting's low-rank term, `solve_with_low_rank`):
        # every product below takes X and Z apart, so the n x c x (2 + 2q) product U Z is
        # never formed -- the extra columns' products with U are m^T U = (A_c X_m)^T.
        x, z, a_c_x = ls.solve_with_low_rank(d, extra)
        h, g_e, g_n = x[:, :2], x[:, 2:2 + q2], x[:, 2 + q2:]
        z_h, z_e, z_n = z[:, :2], z[:, 2:2 + q2], z[:, 2 + q2:]
        mu_e, mu_n = a_c_x[:, 2:2 + q2].T, a_c_x[:, 2 + q2:].T
        self._prior_rows, self._prior_w = columns.prior_rows, columns.prior_w
        self._prior_mean = columns.prior_mean
        # m^T X of the base solution X is the same in every IRLS iteration: kept.
        if columns.base_products is None or columns.base_products[0] is not x:
            columns.base_products = (x, m_e.T @ g_e + m_n.T @ g_n,
                                     m_e.T @ h[:, 0] + m_n.T @ h[:, 1])
        _x, m_g, m_h = columns.base_products
        schur = columns.q_mat - m_g + mu_e @ z_e + mu_n @ z_n
        self.s_inv = np.linalg.inv(schur)                     # 2q x 2q only
        self.a = self.s_inv @ (columns.q_vec - m_h + mu_e @ z_h[:, 0] + mu_n @ z_h[:, 1])
        self.y = np.column_stack([h[:, 0] - g_e @ self.a, h[:, 1] - g_n @ self.a])
        if z.shape[0]:
            self.y -= ls.low_rank_apply(np.column_stack([z_h[:, 0] - z_e @ self.a,
                                                         z_h[:, 1] - z_n @ self.a]))
        self.g, self._z_g = {0: g_e, 1: g_n}, {0: z_e, 1: z_n}   # G = g - U z_g
        self._b_cols = (columns.ttw_rows, columns.b_e, columns.b_n)

    @property
    def complex_solution(self) -> np.ndarray:
        return self.y[:, 0] + 1j * self.y[:, 1]

    @property
    def complex_scale(self) -> np.ndarray:
        """(q,) complex TTW scale at the scale nodes."""
        q = self.a.size // 2
        return self.a[:q] + 1j * self.a[q:]

    def residuals(self, data) -> np.ndarray:
        """Complex residuals A y + B a - d of every sparse row."""
        r = self.ls.design @ self.y - _two_columns(data)
        if self.fit:
            rows, b_e, b_n = self._b_cols
            r[rows, 0] += b_e @ self.a
            r[rows, 1] += b_n @ self.a
        return r[:, 0] + 1j * r[:, 1]

    def chi2(self, data, residuals=None) -> float:
        """Weighted sum of squares of every row (`residuals`: of the sparse rows, if
        already computed)."""
        r = self.residuals(data) if residuals is None else residuals
        total = float(np.sum(self.ls.row_weight * (r.real ** 2 + r.imag ** 2)))
        if self.fit:
            rp = self._prior_rows @ self.complex_scale - self._prior_mean
            total += float(np.sum(self._prior_w * np.abs(rp) ** 2))
        return total

    def variance(self, indices) -> tuple[np.ndarray, np.ndarray]:
        """(east, north) variances of the unknowns `indices`."""
        base = self.ls.covariance_diagonal(indices)
        if not self.fit:
            return base, base.copy()
        u = self.ls.low_rank_rows(indices)
        out = []
        for c in (0, 1):
            g = self.g[c][indices] - u @ self._z_g[c]
            out.append(base + np.sum((g @ self.s_inv) * g, axis=1))   # diag(G S^-1 G^T)
        return tuple(out)

    def mean_scale(self, weights) -> tuple[complex, float]:
        """(weighted mean of a over the scale nodes, variance of its modulus)."""
        if not self.fit:
            return 1.0 + 0.0j, 0.0
        wts = np.asarray(weights, dtype=float)
        mean = complex(wts @ self.complex_scale)
        u = np.array([mean.real, mean.imag]) / max(abs(mean), 1e-12)
        grad = np.concatenate([u[0] * wts, u[1] * wts])       # d|mean| / d(ar, ai)
        return mean, float(grad @ self.s_inv @ grad)


def _assemble(record: DiveRecord, config: InverseConfig, two_profiles: bool,
              inputs: DiveInputs) -> SimpleNamespace:
    """Every row of the module docstring for `record`: the sparse design (real,
    shared by east and north), complex data and sigmas, and the layout and TTW-scale
    coupling `_solve` needs."""
    grid = estimation_time_grid(inputs, baselines.DEFAULT_SPACING_S)
    t = grid.time_s
    k = t.size
    z_g = record.glider_depth_at(t)
    depth = grids.depth_grid(0.0, max(float(inputs.cell_depth_m.max()), float(z_g.max())),
                             config.depth_bin_m)
    m = depth.size
    n_prof = 2 if two_profiles else 1
    bottom = record.bottom_time_s

    # Unknown layout (per component; a is handled by _SharedSolve).
    ig = 0
    io = [k + p * m for p in range(n_prof)]
    n = k + n_prof * m
    ix = n          # positions at the time nodes
    n += k

    def profile_of(times):
        if not two_profiles:
            return np.zeros(np.shape(times), dtype=np.int64)
        return grids.split_descent_ascent(times, bottom).astype(np.int64)

    rows = _Rows()
    # 1. ADCP cells.
    cell_node = np.searchsorted(t, inputs.cell_time_s)
    cp = profile_of(inputs.cell_time_s)
    ci, cw = grids.interpolation_weights(depth, inputs.cell_depth_m)
    base = np.asarray(io)[cp] + ci
    adcp = rows.add(np.column_stack([base, base + 1, ig + cell_node]),
                    np.column_stack([1.0 - cw, cw, -np.ones_like(cw)]),
                    inputs.cell_velocity, config.adcp_noise_m_s)
    # 2. TTW at every node (the a u_p_model term lives in _SharedSolve).
    p_model, uncovered = inputs.model_ttw(t)
    gp = profile_of(t)
    gi, gw = grids.interpolation_weights(depth, z_g)
    gbase = np.asarray(io)[gp] + gi
    sub0, sub1 = record.submerged_interval_s
    at_surface = (t < sub0) | (t > sub1)
    ttw_sigma = np.where(uncovered, UNCOVERED_TTW_NOISE_M_S, config.ttw_noise_m_s)
    ttw_sigma[at_surface] = config.surface_drift_noise_m_s
    ttw = rows.add(np.column_stack([ig + np.arange(k), gbase, gbase + 1]),
                   np.column_stack([np.ones(k), -(1.0 - gw), -gw]),
                   0.0 if config.fit_ttw_scale else p_model, ttw_sigma)
    # 3. glider smoothness (second difference per nominal step).
    if k >= 3:
        cols, vals = grids.second_difference_rows(t)
        cols = cols + ig
        rows.add(cols, vals * grid.spacing_s ** 2, 0.0, config.glider_smoothness_m_s)
    # 4. ocean smoothness.
    d2z_cols, d2z_vals = grids.second_difference_rows(depth)
    for p in range(n_prof):
        if m >= 3:
            rows.add(d2z_cols + io[p], d2z_vals * config.depth_bin_m ** 2, 0.0,
                     config.ocean_smoothness_m_s)
    # 5. descent and ascent agree at the bottom: every node within bottom_match_range_m
    # of the deepest glider depth (the same water, seen by both within minutes).
    if two_profiles:
        zb = record.max_depth_m
        nodes = np.flatnonzero((depth >= zb - config.bottom_match_range_m)
                               & (depth <= zb + config.depth_bin_m))
        rows.add(np.column_stack([io[0] + nodes, io[1] + nodes]),
                 np.column_stack([np.ones(nodes.size), -np.ones(nodes.size)]), 0.0,
                 config.bottom_match_m_s)
    # 5 (cont.). descent minus ascent is a random walk in depth up from the bottom.
    if two_profiles and config.profile_difference_m_s > 0 and m >= 2:
        step_sigma = config.profile_difference_m_s * math.sqrt(
            config.depth_bin_m / max(record.max_depth_m, config.depth_bin_m))
        nodes = np.arange(m - 1)
        rows.add(np.column_stack([io[0] + nodes, io[1] + nodes,
                                  io[0] + nodes + 1, io[1] + nodes + 1]),
                 np.column_stack([np.ones(m - 1), -np.ones(m - 1),
                                  -np.ones(m - 1), np.ones(m - 1)]), 0.0, step_sigma)
    # 6. (TTW-scale prior: in _SharedSolve.) 8. weak prior on the absolute level.
    deep = int(np.argmin(np.abs(depth - record.max_depth_m)))
    rows.add([[io[0] + deep]], [[1.0]], 0.0, config.deep_current_prior_m_s)
    # 7. positions: the trapezoid integral of u_g, node to node.
    h = np.diff(t)
    j = np.arange(1, k)
    rows.add(np.column_stack([ix + j, ix + j - 1, ig + j - 1, ig + j]),
             np.column_stack([np.ones(k - 1), -np.ones(k - 1), -h / 2, -h / 2]), 0.0,
             INTEGRATION_ERROR_M)
    # 9. GPS fixes: the anchor at 0, the others at their position in its plane.
    fix_nodes = np.zeros(0, dtype=np.int64)
    if inputs.anchor is None:
        rows.add([[ix]], [[1.0]], 0.0, INTEGRATION_ERROR_M)  # relative to the first node
    else:
        fixes = [inputs.anchor_fix, *inputs.extra_fixes]
        positions = [0.0, *inputs.extra_fix_positions]
        if inputs.other_fix is not None:
            fixes.append(inputs.other_fix)
            positions.append(inputs.other_fix_position)
        fix_nodes = np.array([int(np.argmin(np.abs(t - f.time_s))) for f in fixes])
        rows.add((ix + fix_nodes)[:, None], np.ones((fix_nodes.size, 1)),
                 np.array(positions, dtype=complex),
                 np.array([inputs.fix_std_m(f, config.gps_error_m) for f in fixes]))

    design, data, sigma = rows.build(n)
    ttw_rows = coupling = prior_rows = prior_sigma = prior_mean = None
    scale_nodes, scale_weights = np.zeros(0), np.zeros((k, 0))
    if config.fit_ttw_scale:
        ttw_rows = ttw               # (the TTW block of rows, a slice)
        scale_nodes, scale_weights, coupling, prior_rows, prior_sigma, prior_mean = \
            _scale_model(t, p_model, sub0, sub1, config)
    return SimpleNamespace(
        inputs=inputs, grid=grid, t=t, k=k, z_g=z_g, depth=depth, m=m, n_prof=n_prof,
        ig=ig, io=io, ix=ix, n=n, cp=cp, adcp=adcp, ttw=ttw, p_model=p_model, gp=gp,
        sub0=sub0, sub1=sub1, at_surface=at_surface, fix_nodes=fix_nodes, design=design,
        data=data, sigma=sigma, ttw_rows=ttw_rows, coupling=coupling,
        prior_rows=prior_rows, prior_sigma=prior_sigma, prior_mean=prior_mean,
        scale_nodes=scale_nodes, scale_weights=scale_weights, ttw_base=gbase, ttw_w=gw)


def _chain_least_squares(layout: ChainLayout, sigma, previous, prime=None):
    """The factorised problem of one IRLS iteration: the structured solve, reusing the
    previous iteration's factorisation when few weights changed; a new factorisation
    also solves the `prime` right-hand sides (`ChainLeastSquares`)."""
    return ChainLeastSquares(layout, sigma, prime=prime) if previous is None else \
        previous.reweighted(sigma, prime)


def _solve(record: DiveRecord, config, two_profiles: bool,
           least_squares=_chain_least_squares) -> DiveSolution:
    """The inverse; `least_squares(layout, sigma, previous, prime)` is the factorised problem
    of an IRLS iteration (`_chain_least_squares`; a test passes the general sparse LU,
    `SparseLeastSquares`, to compare)."""
    started = time.perf_counter()
    if config is None:
        config = InverseConfig()
    if not isinstance(config, InverseConfig):
        raise ConfigError("config", f"expected an InverseConfig, got {type(config).__name__}")
    method = "inverse2" if two_profiles else "inverse"
    inputs = prepare(record, config.surface_fix_window_s if config.use_surface_fixes else 0.0)
    if len(record.ttw) < 2:
        raise EstimationError(f"{method}: the record has {len(record.ttw)} flight-model TTW "
                              "sample(s); the inverse needs the TTW velocity along the dive")
    if inputs.n_ensembles_with_data < config.min_ensembles:
        return _too_few(inputs, config, method, started, two_profiles)

    s = _assemble(record, config, two_profiles, inputs)
    (grid, t, k, z_g, depth, m, n_prof, ig, io, ix, n, cp, adcp, ttw, p_model, gp,
     at_surface, fix_nodes, design, data, sigma, ttw_rows, coupling, prior_rows,
     prior_sigma, prior_mean, scale_nodes) = (
        s.grid, s.t, s.k, s.z_g, s.depth, s.m, s.n_prof, s.ig, s.io, s.ix, s.n, s.cp,
        s.adcp, s.ttw, s.p_model, s.gp, s.at_surface, s.fix_nodes, s.design, s.data,
        s.sigma, s.ttw_rows, s.coupling, s.prior_rows, s.prior_sigma, s.prior_mean,
        s.scale_nodes)
    n_cells = adcp.stop - adcp.start
    weights = np.ones(n_cells)
    iterations = 0
    layout = chain_layout(s)  # the structure, built once for every IRLS iteration
    columns = _SharedSolve.scale_columns(design, sigma, ttw_rows, coupling, data,
                                         prior_rows, prior_sigma, prior_mean)
    prime = _SharedSolve.rhs_columns(data, columns, layout.n_unknowns)
    ls = None
    # (the ADCP rows have no TTW-scale term: their residuals are A_adcp y - d_adcp)
    adcp_design, adcp_data = design[adcp], _two_columns(data[adcp])
    while True:
        sigma[adcp] = config.adcp_noise_m_s / np.sqrt(weights)
        ls = least_squares(layout, sigma, ls, prime)
        sol = _SharedSolve(ls, data, columns, prime)
        iterations += 1
        if not config.robust or iterations >= config.robust_max_iterations:
            break
        r2 = adcp_design @ sol.y - adcp_data
        r = (r2[:, 0] + 1j * r2[:, 1]) / config.adcp_noise_m_s
        new = huber_weights(r, config.huber_threshold)
        settled = np.max(np.abs(new - weights)) < IRLS_WEIGHT_TOL
        weights = new
        if settled:
            break
    x = sol.complex_solution

    # Real rows and unknowns: each row and unknown above counts once per component.
    n_rows = 2 * (design.shape[0]
                  + (prior_rows.shape[0] if sol.fit else 0))
    n_real_unknowns = 2 * n + sol.a.size
    dof = n_rows - n_real_unknowns
    residuals = sol.residuals(data)
    chi2 = sol.chi2(data, residuals)
    variance_factor = chi2 / dof if dof > 0 else math.nan
    scale = max(1.0, variance_factor) if (config.scale_by_variance_factor
                                          and math.isfinite(variance_factor)) else 1.0

    # Profiles with their std.
    var_e, var_n = sol.variance(np.concatenate([np.arange(o, o + m) for o in io]))
    std_e = np.sqrt(np.maximum(var_e, 0.0) * scale)
    std_n = np.sqrt(np.maximum(var_n, 0.0) * scale)
    nearest = np.clip(np.rint((inputs.cell_depth_m - depth[0]) / config.depth_bin_m), 0,
                      m - 1).astype(np.int64)
    labels = ("descent", "ascent") if two_profiles else ("combined",)
    ens_t = inputs.cell_time_s
    profiles = []
    for p in range(n_prof):
        count = np.bincount(nearest[cp == p], minlength=m)
        vel = x[io[p]:io[p] + m].copy()
        se, sn = std_e[p * m:(p + 1) * m].copy(), std_n[p * m:(p + 1) * m].copy()
        # Bins outside the depth span the profile's cells cover are not constrained by
        # data (only by smoothness): NaN. Gaps inside the span are interpolated.
        observed = np.flatnonzero(count)
        empty = np.ones(m, dtype=bool)
        if observed.size:
            empty[observed[0]:observed[-1] + 1] = False
        vel[empty] = complex(math.nan, math.nan)
        se[empty] = sn[empty] = math.nan
        sel = ens_t[cp == p]
        profiles.append(CurrentProfile(
            time_s=float(sel.max()) if sel.size else float(ens_t.max()), depth_m=depth,
            velocity_east_m_s=vel.real, velocity_north_m_s=vel.imag, std_east_m_s=se,
            std_north_m_s=sn, observation_count=count, label=labels[p]))

    # Track: positions from the anchor, their std from the functionals.
    u_g = x[ig:ig + k]
    position = x[ix:ix + k]
    pos_std_e, pos_std_n = _position_std(sol, ix, k, fix_nodes,
                                         config.position_std_max_points)
    # the ocean velocity at the glider (the TTW rows' interpolation)
    u_o_g = (1.0 - s.ttw_w) * x[s.ttw_base] + s.ttw_w * x[s.ttw_base + 1]
    u_p = u_g - u_o_g
    track = Track(time_s=t, glider_depth_m=z_g, east_m=position.real, north_m=position.imag,
                  east_std_m=pos_std_e * math.sqrt(scale),
                  north_std_m=pos_std_n * math.sqrt(scale),
                  velocity_otg_east_m_s=u_g.real, velocity_otg_north_m_s=u_g.imag,
                  velocity_ttw_east_m_s=u_p.real, velocity_ttw_north_m_s=u_p.imag)

    residual = residuals[adcp]
    # The reported scale is a(t) averaged over the submerged nodes (trapezoid in time).
    submerged = ~at_surface
    time_weights = np.zeros(k)
    if submerged.sum() >= 2:
        time_weights[submerged] = grids.trapezoid_weights(t[submerged])
    else:
        time_weights[:] = 1.0
    time_weights /= time_weights.sum()
    node_weights = time_weights @ s.scale_weights if sol.fit else np.zeros(0)
    a, a_var = sol.mean_scale(node_weights)
    diagnostics = {
        "variance_factor": float(variance_factor),
        "variance_scale_applied": float(scale),
        "robust_iterations": float(iterations),
        "downweighted_cells": float(np.sum(weights < 1.0)),
        "n_time_nodes": float(k),
        "n_depth_nodes": float(m),
        "n_rows": float(n_rows),
        "n_unknowns": float(n_real_unknowns),
    }
    if sol.fit:
        diagnostics["ttw_scale_std"] = math.sqrt(a_var * scale)
        diagnostics["ttw_scale_nodes"] = float(scale_nodes.size)
        diagnostics["ttw_scale_min"] = float(np.abs(sol.complex_scale).min())
        diagnostics["ttw_scale_max"] = float(np.abs(sol.complex_scale).max())
    datum_lat = inputs.anchor_fix.latitude_deg if inputs.anchor_fix else math.nan
    datum_lon = inputs.anchor_fix.longitude_deg if inputs.anchor_fix else math.nan
    return DiveSolution(
        method=method, profiles=tuple(profiles), track=track, datum_latitude_deg=datum_lat,
        datum_longitude_deg=datum_lon, ttw_scale=float(abs(a)),
        ttw_heading_offset_rad=float(-np.angle(a)),  # model minus true direction, ENU CCW
        adcp_residual_rms_m_s=float(np.sqrt(np.mean(np.abs(residual) ** 2) / 2)),
        n_ensembles=len(record.ensembles), n_observations=int(n_cells),
        solve_seconds=time.perf_counter() - started, status=_status(inputs),
        settings=config.to_dict(), diagnostics=diagnostics)


def chain_layout(system) -> ChainLayout:
    """The inverse's unknowns as a banded chain and a dense block: per time node j the
    pair (u_g(t_j), X(t_j)) -- smoothness, trapezoid and GPS rows only link nodes up to
    two apart, a band of 4 -- and the profile node(s) u_o, coupled to the chain through
    the ADCP and TTW rows. With two profiles the two nodes at the bottom (the last
    descent node and the next) join the dense block as a separator: no row links the
    nodes before them to those after, so the chain splits into the descent part (coupled
    only to the descent profile) and the ascent part, and the structured solver solves
    each part for its own profile's columns only (`chain_solver.chain_segments`) -- half
    the work of the whole chain against both profiles. Separator pairs every
    PART_NODES nodes cut each part again (`chain_solver.separator_blocks`): a piece
    spans ~1/4 of the dive's depth, so it meets ~1/4 of its profile's nodes. `system` is
    `inverse_system`'s result (public for the bench)."""
    j = np.arange(system.k)
    dense = np.arange(system.io[0], system.io[0] + system.n_prof * system.m)
    descent = np.flatnonzero(system.gp == 0)
    starts = []
    if system.n_prof == 2 and descent.size >= 2 and descent[-1] + 2 < system.k:
        starts.append(int(descent[-1]))
    # More separators cut each profile's part of the chain into pieces of ~PART_NODES
    # nodes: a piece sees only the profile nodes of its depth span.
    bounds = [0, *starts, system.k]
    for a, b in zip(bounds[:-1], bounds[1:]):
        starts.extend((a + separator_blocks(b - a - 1, PART_NODES)).tolist())
    if starts:
        sep = np.unique((np.array(starts)[:, None] + np.arange(2)).ravel())
        j = np.setdiff1d(j, sep)
        dense = np.concatenate([dense, system.ig + sep, system.ix + sep])
    chain = np.column_stack([system.ig + j, system.ix + j]).ravel()
    return ChainLayout(system.design, chain, dense)


def _scale_interpolation(t, scale_nodes) -> np.ndarray:
    """(k, q) dense interpolation from the TTW-scale nodes to the time nodes (a constant
    scale for a single node)."""
    if scale_nodes.size == 1:
        return np.ones((np.size(t), 1))
    return grids.interpolation_matrix(scale_nodes, t, dense=True)


def _scale_model(t, p_model, sub0, sub1, config: InverseConfig):
    """Scale nodes, their interpolation weights W (k, q) at the time nodes, the TTW-row
    coupling -W p (k, q) and the prior rows of a(t).

    Nodes are spread evenly over the submerged interval, at most
    `ttw_scale_node_spacing_s` apart (one node = a constant scale). Prior rows: every
    node a_l = 1 (sigma ttw_scale_prior_std) and neighbours a_{l+1} - a_l = 0 (sigma
    ttw_scale_drift_std): a random-walk-like drift of the flight model's error.
    """
    span = max(sub1 - sub0, 0.0)
    q = int(math.ceil(span / config.ttw_scale_node_spacing_s)) + 1 if span > 0 else 1
    nodes = np.linspace(sub0, sub1, q) if q > 1 else np.array([0.5 * (sub0 + sub1)])
    weights = _scale_interpolation(t, nodes)
    coupling = -weights * p_model[:, None]
    eye = np.eye(q)
    rows, sig, mean = [eye], [np.full(q, config.ttw_scale_prior_std)], [np.ones(q, complex)]
    if q > 1:
        rows.append(eye[1:] - eye[:-1])
        sig.append(np.full(q - 1, config.ttw_scale_drift_std))
        mean.append(np.zeros(q - 1, dtype=complex))
    return (nodes, weights, coupling, np.vstack(rows), np.concatenate(sig),
            np.concatenate(mean))


def _position_std(sol: _SharedSolve, ix, k, fix_nodes, max_points):
    """(east, north) one-sigma position error at every node: the posterior std of the
    position unknowns, exact at `grids.exact_std_nodes` and interpolated between."""
    nodes = grids.exact_std_nodes(k, fix_nodes, max_points)
    return tuple(grids.interpolate_std(np.arange(k), nodes, np.sqrt(np.maximum(var, 0.0)))
                 for var in sol.variance(ix + nodes))


def _status(inputs: DiveInputs) -> SolutionStatus:
    if inputs.anchor is None:
        return SolutionStatus.NO_GPS
    if inputs.anchor != "pre" or inputs.other_fix is None:
        return SolutionStatus.NO_POST_DIVE_FIX
    return SolutionStatus.OK


def _too_few(inputs: DiveInputs, config: InverseConfig, method: str, started: float,
             two_profiles: bool) -> DiveSolution:
    """NaN profile(s) and the dead-reckoned track when the ADCP data are too few."""
    record = inputs.record
    deepest = record.max_depth_m
    if inputs.cell_depth_m.size:
        deepest = max(deepest, float(inputs.cell_depth_m.max()))
    depth = grids.depth_grid(0.0, deepest, config.depth_bin_m)
    nan = np.full(depth.shape, math.nan)
    labels = ("descent", "ascent") if two_profiles else ("combined",)
    profiles = tuple(CurrentProfile(time_s=record.depths[-1].time_s, depth_m=depth,
                                    velocity_east_m_s=nan, velocity_north_m_s=nan,
                                    std_east_m_s=nan, std_north_m_s=nan,
                                    observation_count=np.zeros(depth.size, dtype=int),
                                    label=label) for label in labels)
    if inputs.anchor == "pre" and inputs.other_fix is not None:
        track = baselines.dead_reckon_with_dac(record, *baselines.dive_averaged_current(record))
    else:
        track = baselines.dead_reckon_model_only(record)
    datum_lat = inputs.anchor_fix.latitude_deg if inputs.anchor_fix else math.nan
    datum_lon = inputs.anchor_fix.longitude_deg if inputs.anchor_fix else math.nan
    return DiveSolution(
        method=method, profiles=profiles, track=track, datum_latitude_deg=datum_lat,
        datum_longitude_deg=datum_lon, ttw_scale=math.nan, ttw_heading_offset_rad=math.nan,
        adcp_residual_rms_m_s=math.nan, n_ensembles=len(record.ensembles),
        n_observations=int(inputs.cell_velocity.size),
        solve_seconds=time.perf_counter() - started,
        status=SolutionStatus.TOO_FEW_ENSEMBLES, settings=config.to_dict(),
        diagnostics={"ensembles_with_data": float(inputs.n_ensembles_with_data)})
