"""Global least-squares inverse of one dive (paper section III), one or two profiles.

Notation: horizontal vectors are complex numbers, east + i north. East and north share
one real design matrix (`least_squares`: two data columns); they are coupled only through
the complex flight-model scale a, which can rotate as well as scale (the solver's
complex cross unknowns).

Unknowns (complex; k time nodes, m depth nodes, P = 1 or 2 profiles, q scale nodes):

    x = [ u_g(t_0) .. u_g(t_{k-1}),            glider over-ground velocity, m/s
          u_o^1(z_0) .. u_o^1(z_{m-1}),         ocean velocity profile(s), m/s
          (u_o^2(z_0) .. u_o^2(z_{m-1})),       (two profiles: 1 = descent, 2 = ascent)
          X(t_0) .. X(t_{k-1}) ]                glider position east/north of the datum, m
    a(s_0) .. a(s_{q-1})                        complex TTW scale at the scale nodes
                                                (if fit_ttw_scale; the cross unknowns
                                                of `least_squares`)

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
   only keeps the system determined). Nodes of an unrecorded ascent or descent
   (`DiveRecord.unrecorded_spans`) get u_p_model = 0 with sigma = speed x sqrt(n)
   (`observations.unrecorded_ttw_sigma`: its mean TTW unknown to a glider's speed), and
   from its fix on the glider is at 0 m. A record without TTW samples raises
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

Solver (`least_squares`, docs/method.md section 4): the chain is (u_g(t_j), X(t_j)) per
time node -- rows 2, 3, 7, 9 link nodes at most two apart, a band of 4 -- and the dense
block the profile node(s); a is eliminated last. IRLS re-solves with the new ADCP
weights. The posterior covariance (profile nodes; positions exact at up to
`position_std_max_points` nodes, refined towards the fixes, and interpolated between)
comes from the same factors, after the last iteration.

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

import numpy as np
import scipy.sparse as sp

from ..config import ConfigBase, setting
from ..dive import DiveRecord
from ..errors import ConfigError, EstimationError
from ..types import CurrentProfile
from . import baselines, grids
from .least_squares import (
    LeastSquaresProblem,
    LeastSquaresSolution,
    Partition,
    evenly_spaced_nodes,
    huber_weights,
    separate_nodes,
    solve_least_squares,
)
from .observations import (
    DiveInputs,
    estimation_time_grid,
    glider_depth_m,
    prepare,
    unrecorded_span_index,
    unrecorded_ttw_sigma,
)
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

#: Variance-component estimation of the TTW sigma: at most this many re-fits, stopping
#: when the sigma changes by less than VCE_TOL (relative); Hutchinson probes per trace;
#: the estimate is kept within VCE_SIGMA_RANGE_M_S (a dive without usable TTW rows
#: must not drive it to 0 or infinity).
VCE_MAX_ITERATIONS = 6
VCE_TOL = 0.03
VCE_PROBES = 8
VCE_SIGMA_RANGE_M_S = (0.005, 0.5)

#: Error (m/s) of the placeholder TTW row at submerged nodes the flight model does not
#: cover: larger than any glider speed, so the row carries no real information.
UNCOVERED_TTW_NOISE_M_S = 1.0

#: Time nodes per independent part of the chain (`_partition`): each part is solved
#: against the profile nodes of its own depths only (bench/bench_estimators.py).
PART_NODES = 128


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
    estimate_ttw_noise: bool = setting(False, "estimate the TTW rows' sigma from the dive "
                                       "(variance-component estimation: chi2 of the TTW "
                                       "residuals over their redundancy), starting from "
                                       "ttw_noise_m_s")
    ttw_scale_per_leg: bool = setting(False, "one constant TTW scale a for the descent "
                                      "and another for the ascent (split at the deepest "
                                      "point) instead of a(t) on time nodes: a flight "
                                      "model whose error depends on the pitch")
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
                     "use_surface_fixes", "ttw_scale_per_leg", "estimate_ttw_noise"):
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
                   two_profiles: bool = True) -> InverseSystem:
    """The assembled rows of the inverse for `record` (for benchmarks and tests), sigmas
    before any robust reweighting. Raises like `solve_inverse`; a record with too few
    ensembles raises EstimationError here."""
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


@dataclasses.dataclass(frozen=True, eq=False)
class InverseSystem:
    """The inverse of one dive as assembled (`_assemble`): every row of the module
    docstring as one least-squares problem, and where its unknowns and rows are.

    Unknowns per component: u_g at `velocity_index` + j, profile p at
    `profile_index[p]` + i, X at `position_index` + j (j < n_nodes time nodes, i <
    n_depth depth nodes); the cross unknowns [Re a, Im a] on the scale nodes."""

    problem: LeastSquaresProblem
    inputs: DiveInputs
    time_s: np.ndarray              # time nodes (k,)
    glider_depth_m: np.ndarray      # glider depth at the time nodes (k,)
    depth_m: np.ndarray             # profile depth nodes (m,)
    n_profiles: int
    velocity_index: int
    profile_index: tuple
    position_index: int
    adcp_rows: slice                # the ADCP rows (1), the only ones IRLS reweights
    ttw_rows: slice                 # the TTW rows (2)
    ttw_flight: np.ndarray          # TTW rows with the flight model's sigma (submerged,
                                    # covered): the ones whose sigma VCE estimates
    cell_profile: np.ndarray        # profile of each ADCP cell (0 descent / 1 ascent)
    node_profile: np.ndarray        # profile of each time node
    at_surface: np.ndarray          # time nodes outside the submerged interval
    fix_nodes: np.ndarray           # time node of each GPS fix used
    scale_nodes_s: np.ndarray       # TTW-scale nodes (q,), empty without a scale fit
    scale_weights: np.ndarray       # (k, q) interpolation of a to the time nodes
    ttw_depth_node: np.ndarray      # the TTW rows' depth interpolation: node below z_g
    ttw_depth_weight: np.ndarray    # and its weight (k,)

    @property
    def n_nodes(self) -> int:
        return int(self.time_s.size)

    @property
    def n_depth(self) -> int:
        return int(self.depth_m.size)


def _assemble(record: DiveRecord, config: InverseConfig, two_profiles: bool,
              inputs: DiveInputs) -> InverseSystem:
    """Every row of the module docstring for `record`: the sparse design (real,
    shared by east and north), complex data and sigmas, and the layout and TTW-scale
    coupling `_solve` needs."""
    grid = estimation_time_grid(inputs, baselines.DEFAULT_SPACING_S)
    t = grid.time_s
    k = t.size
    z_g = glider_depth_m(record, t)  # (0 at and beyond an unrecorded span's fix)
    depth = grids.depth_grid(0.0, max(float(inputs.cell_depth_m.max()), float(z_g.max())),
                             config.depth_bin_m)
    m = depth.size
    n_prof = 2 if two_profiles else 1
    bottom = record.bottom_time_s

    # Unknown layout (per component; a: the cross unknowns).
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
    # 2. TTW at every node (the a u_p_model term: the cross unknowns' coefficients).
    p_model, uncovered = inputs.model_ttw(t)
    gp = profile_of(t)
    gi, gw = grids.interpolation_weights(depth, z_g)
    gbase = np.asarray(io)[gp] + gi
    sub0, sub1 = record.submerged_interval_s
    at_surface = (t < sub0) | (t > sub1)
    ttw_sigma = np.where(uncovered, UNCOVERED_TTW_NOISE_M_S, config.ttw_noise_m_s)
    ttw_sigma[at_surface] = config.surface_drift_noise_m_s
    span = unrecorded_span_index(record, t)  # unrecorded ascent/descent: flight unknown
    ttw_sigma = np.where(span >= 0, unrecorded_ttw_sigma(record, span), ttw_sigma)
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
    # 8. weak prior on the absolute level (6, the TTW-scale prior, comes last).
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

    scale_nodes, scale_weights = np.zeros(0), np.zeros((k, 0))
    cross = {}
    if config.fit_ttw_scale:
        scale_nodes, scale_weights, coupling, prior_rows, prior_sigma, prior_mean = \
            _scale_model(t, p_model, sub0, sub1, config, bottom)
        # 6. the TTW-scale prior: rows in a alone (no shared unknown).
        prior = rows.add(np.zeros((prior_rows.shape[0], 0), np.int64),
                         np.zeros((prior_rows.shape[0], 0)), prior_mean, prior_sigma)
        cross = _scale_coefficients(rows.n, ttw, coupling, prior, prior_rows)
    design, data, sigma = rows.build(n)
    problem = LeastSquaresProblem(design, sigma, _two_columns(data),
                                  _partition(k, io, n_prof, m, ig, ix, gp), **cross)
    return InverseSystem(
        problem=problem, inputs=inputs, time_s=t, glider_depth_m=z_g, depth_m=depth,
        n_profiles=n_prof, velocity_index=ig, profile_index=tuple(io), position_index=ix,
        adcp_rows=adcp, ttw_rows=ttw,
        ttw_flight=~uncovered & ~at_surface, cell_profile=cp, node_profile=gp,
        at_surface=at_surface,
        fix_nodes=fix_nodes, scale_nodes_s=scale_nodes, scale_weights=scale_weights,
        ttw_depth_node=gbase, ttw_depth_weight=gw)


def _scale_coefficients(n_rows, ttw, coupling, prior, prior_rows) -> dict:
    """The coefficients (n_rows, q) of the scale nodes' a in every row: a TTW row j with
    scale-node weights W_jl adds -sum_l W_jl p_j a_l (`coupling` = -W p), a prior row
    its real coefficients."""
    c = np.zeros((n_rows, coupling.shape[1]), complex)
    c[ttw] = coupling
    c[prior] = prior_rows
    return {"cross": c}


def _partition(k, io, n_prof, m, ig, ix, node_profile) -> Partition:
    """The chain: the pair (u_g(t_j), X(t_j)) per time node j -- smoothness, trapezoid and
    GPS rows link nodes at most two apart, a band of 4; the dense block: the profile
    node(s), coupled to the chain through the ADCP and TTW rows. Pairs of separator
    nodes join the dense block: with two profiles the last descent node and the next
    (the chain then splits into a descent part, coupled to the descent profile only,
    and an ascent part), and a pair every PART_NODES nodes (a part then meets only the
    profile nodes of its depths)."""
    j = np.arange(k)
    whole = Partition(np.column_stack([ig + j, ix + j]).ravel(),
                      np.arange(io[0], io[0] + n_prof * m))
    descent = np.flatnonzero(node_profile == 0)
    starts = []
    if n_prof == 2 and descent.size >= 2 and descent[-1] + 2 < k:
        starts.append(int(descent[-1]))
    bounds = [0, *starts, k]
    for a, b in zip(bounds[:-1], bounds[1:]):
        starts.extend((a + evenly_spaced_nodes(b - a - 1, PART_NODES)).tolist())
    pairs = np.unique((np.array(starts, dtype=np.int64)[:, None] + np.arange(2)).ravel())
    return separate_nodes(whole, 2, pairs)


def _solve(record: DiveRecord, config, two_profiles: bool,
           solve=solve_least_squares) -> DiveSolution:
    """The inverse; `solve(problem)` solves each IRLS iteration's least-squares problem
    (a test passes the general sparse LU, to compare)."""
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
    t, k, z_g, depth, m = s.time_s, s.n_nodes, s.glider_depth_m, s.depth_m, s.n_depth
    ig, io, ix, adcp = s.velocity_index, s.profile_index, s.position_index, s.adcp_rows
    n_prof, cp = s.n_profiles, s.cell_profile
    n_cells = adcp.stop - adcp.start
    problem, sol, weights, iterations, ttw_sigma = _fit(s, config, solve)
    x = sol.complex_unknowns
    fit = sol.cross.size > 0
    complex_scale = sol.complex_cross

    # Real rows and unknowns: each row and unknown above counts once per component.
    n_rows = 2 * problem.design.shape[0]
    n_real_unknowns = 2 * problem.design.shape[1] + sol.cross.size
    dof = n_rows - n_real_unknowns
    residual_pairs = problem.residuals(sol)
    residuals = residual_pairs[:, 0] + 1j * residual_pairs[:, 1]
    chi2 = problem.chi2(residual_pairs)
    variance_factor = chi2 / dof if dof > 0 else math.nan
    scale = max(1.0, variance_factor) if (config.scale_by_variance_factor
                                          and math.isfinite(variance_factor)) else 1.0

    # Profiles with their std.
    var_e, var_n = sol.variance(np.concatenate([np.arange(o, o + m) for o in io])).T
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
    pos_std_e, pos_std_n = _position_std(sol, ix, k, s.fix_nodes,
                                         config.position_std_max_points)
    # the ocean velocity at the glider (the TTW rows' interpolation)
    gw, gbase = s.ttw_depth_weight, s.ttw_depth_node
    u_o_g = (1.0 - gw) * x[gbase] + gw * x[gbase + 1]
    u_p = u_g - u_o_g
    track = Track(time_s=t, glider_depth_m=z_g, east_m=position.real, north_m=position.imag,
                  east_std_m=pos_std_e * math.sqrt(scale),
                  north_std_m=pos_std_n * math.sqrt(scale),
                  velocity_otg_east_m_s=u_g.real, velocity_otg_north_m_s=u_g.imag,
                  velocity_ttw_east_m_s=u_p.real, velocity_ttw_north_m_s=u_p.imag)

    residual = residuals[adcp]
    # The reported scale is a(t) averaged over the submerged nodes (trapezoid in time).
    submerged = ~s.at_surface
    time_weights = np.zeros(k)
    if submerged.sum() >= 2:
        time_weights[submerged] = grids.trapezoid_weights(t[submerged])
    else:
        time_weights[:] = 1.0
    time_weights /= time_weights.sum()
    a, a_var = _mean_scale(sol, time_weights @ s.scale_weights)
    diagnostics = {
        "variance_factor": float(variance_factor),
        "variance_scale_applied": float(scale),
        "robust_iterations": float(iterations),
        "ttw_noise_m_s": float(ttw_sigma),
        "downweighted_cells": float(np.sum(weights < 1.0)),
        "n_time_nodes": float(k),
        "n_depth_nodes": float(m),
        "n_rows": float(n_rows),
        "n_unknowns": float(n_real_unknowns),
    }
    if fit:
        diagnostics["ttw_scale_std"] = math.sqrt(a_var * scale)
        diagnostics["ttw_scale_nodes"] = float(s.scale_nodes_s.size)
        diagnostics["ttw_scale_min"] = float(np.abs(complex_scale).min())
        diagnostics["ttw_scale_max"] = float(np.abs(complex_scale).max())
        if config.ttw_scale_per_leg:
            diagnostics["ttw_scale_descent"] = float(abs(complex_scale[0]))
            diagnostics["ttw_scale_ascent"] = float(abs(complex_scale[1]))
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


def _fit(s: InverseSystem, config: InverseConfig, solve=solve_least_squares):
    """(problem with the final sigmas, its solution, Huber weights of the ADCP cells,
    iterations, TTW sigma m/s): the least-squares fit, by IRLS when `config.robust`;
    with `estimate_ttw_noise` repeated with the TTW sigma from variance-component
    estimation (Helmert: sigma^2 <- sigma^2 chi2_ttw / redundancy_ttw, the redundancy
    2 n - tr(H_ttw) by Hutchinson probes) until it settles."""
    ttw_sigma = config.ttw_noise_m_s
    rows = np.arange(s.ttw_rows.start, s.ttw_rows.stop)[s.ttw_flight]
    estimate = config.estimate_ttw_noise and rows.size >= 2
    iterations = 0
    for _ in range(VCE_MAX_ITERATIONS if estimate else 1):
        sigma = s.problem.sigma.copy()
        sigma[rows] = ttw_sigma
        problem, sol, weights, its = _irls(s, dataclasses.replace(s.problem, sigma=sigma),
                                           config, solve)
        iterations += its
        if not estimate:
            break
        r = problem.residuals(sol)[rows]
        redundancy = 2 * rows.size - problem.hat_trace(sol, rows, VCE_PROBES)
        new = ttw_sigma * math.sqrt(np.sum(r ** 2) / ttw_sigma ** 2 / max(redundancy, 1.0))
        new = float(np.clip(new, *VCE_SIGMA_RANGE_M_S))
        settled = abs(new / ttw_sigma - 1.0) < VCE_TOL
        ttw_sigma = new
        if settled:
            break
    return problem, sol, weights, iterations, ttw_sigma


def _irls(s: InverseSystem, problem, config: InverseConfig, solve):
    """(problem with the final ADCP sigmas, its solution, Huber weights, iterations)."""
    adcp = s.adcp_rows
    weights = np.ones(adcp.stop - adcp.start)
    iterations = 0
    sigma = problem.sigma.copy()
    # (the ADCP rows have no TTW-scale term: their residuals are A_adcp y - d_adcp)
    adcp_design, adcp_data = problem.design[adcp], problem.data[adcp]
    while True:
        sigma[adcp] = config.adcp_noise_m_s / np.sqrt(weights)
        problem = dataclasses.replace(problem, sigma=sigma.copy())
        sol = solve(problem)
        iterations += 1
        if not config.robust or iterations >= config.robust_max_iterations:
            return problem, sol, weights, iterations
        r2 = adcp_design @ sol.unknowns - adcp_data
        r = (r2[:, 0] + 1j * r2[:, 1]) / config.adcp_noise_m_s
        new = huber_weights(r, config.huber_threshold)
        settled = np.max(np.abs(new - weights)) < IRLS_WEIGHT_TOL
        weights = new
        if settled:
            return problem, sol, weights, iterations


def fitted_inverse_system(record: DiveRecord, config: InverseConfig | None = None, *,
                          two_profiles: bool = True):
    """(InverseSystem, its problem with the final IRLS sigmas): the fit as `_solve`
    makes it, for cross validation (`cross_validation`). Raises like `inverse_system`."""
    config = InverseConfig() if config is None else config
    s = inverse_system(record, config, two_profiles=two_profiles)
    return s, _fit(s, config)[0]


def _mean_scale(sol: LeastSquaresSolution, weights) -> tuple[complex, float]:
    """(weighted mean of a over the scale nodes, variance of its modulus); (1, 0) without
    a scale fit."""
    if not sol.cross.size:
        return 1.0 + 0.0j, 0.0
    wts = np.asarray(weights, dtype=float)
    mean = complex(wts @ sol.complex_cross)
    u = np.array([mean.real, mean.imag]) / max(abs(mean), 1e-12)
    grad = np.concatenate([u[0] * wts, u[1] * wts])       # d|mean| / d(ar, ai)
    return mean, float(grad @ sol.cross_covariance @ grad)


def _scale_interpolation(t, scale_nodes) -> np.ndarray:
    """(k, q) dense interpolation from the TTW-scale nodes to the time nodes (a constant
    scale for a single node)."""
    if scale_nodes.size == 1:
        return np.ones((np.size(t), 1))
    return grids.interpolation_matrix(scale_nodes, t, dense=True)


def _scale_model(t, p_model, sub0, sub1, config: InverseConfig, bottom_s: float):
    """Scale nodes, their interpolation weights W (k, q) at the time nodes, the TTW-row
    coupling -W p (k, q) and the prior rows of a(t).

    Nodes are spread evenly over the submerged interval, at most
    `ttw_scale_node_spacing_s` apart (one node = a constant scale). Prior rows: every
    node a_l = 1 (sigma ttw_scale_prior_std) and neighbours a_{l+1} - a_l = 0 (sigma
    ttw_scale_drift_std): a random-walk-like drift of the flight model's error. With
    `ttw_scale_per_leg` two independent constants instead, one per leg (nodes at the
    legs' middles, W the legs' indicators), each with the prior a_l = 1 only.
    """
    if config.ttw_scale_per_leg:
        ascent = grids.split_descent_ascent(t, bottom_s).astype(bool)
        weights = np.column_stack([~ascent, ascent]).astype(float)
        nodes = np.array([0.5 * (sub0 + bottom_s), 0.5 * (bottom_s + sub1)])
        return (nodes, weights, -weights * p_model[:, None], np.eye(2),
                np.full(2, config.ttw_scale_prior_std), np.ones(2, complex))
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


def _position_std(sol: LeastSquaresSolution, ix, k, fix_nodes, max_points):
    """(east, north) one-sigma position error at every node: the posterior std of the
    position unknowns, exact at `grids.exact_std_nodes` and interpolated between."""
    nodes = grids.exact_std_nodes(k, fix_nodes, max_points)
    return tuple(grids.interpolate_std(np.arange(k), nodes, np.sqrt(np.maximum(var, 0.0)))
                 for var in sol.variance(ix + nodes).T)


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
