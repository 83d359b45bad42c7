"""State-space joint inversion (paper section IV): track, current profile and TTW scale.

Everything horizontal is written as a complex number east + i north (all noise here is
circular: east and north errors independent with the same sigma), so one complex
least-squares problem carries both components and the TTW scale/rotation is linear.

Unknowns (complex):
    p_k, v_k      glider position (m from the datum) and over-ground velocity (m/s) at
                  every time node t_k, k = 0..K-1 (the state [east, north, d_east,
                  d_north] of the paper, two complex numbers per node);
    b_k           (when current_anomaly_std_m_s > 0) the depth-uniform current anomaly
                  (m/s) at t_k: the time variation of the current during the dive
                  (internal tides, inertial motions) that one profile u_o(z) cannot hold.
                  Near the glider (the ADCP cells reach ~30 m) a depth-varying anomaly
                  is locally depth-uniform, so b_k is "the current anomaly around the
                  glider at t_k"; a third complex number per node, in the chain;
    u_o[j]        ocean velocity (m/s) at the depth nodes z_j = j * depth_bin_m,
                  j = 0..J-1 (the profile is piecewise linear between nodes); with
                  `descent_ascent_profiles` (the batch's default) this is the descent's,
                  and u_o^asc[j] the ascent's: the rows of every sample after the bottom
                  time use u_o^asc, and `leg_tie_rows` tie the two (docs/method.md §5);
    a             complex TTW scale: a = s exp(i theta) multiplies the flight model's TTW
                  velocity (s = speed scale, theta = heading offset, counter-clockwise);
    w             (when surface_layer_std_m_s > 0) the surface-layer velocity: at the
                  surface the glider drifts with u_o(0) + w (windage, Stokes drift), so
                  the surface drift informs w and the surface track, not the deep level,
                  unless w's prior ties them (docs/method.md §6).

Time nodes: every *measurement epoch* -- each ADCP ensemble with at least one usable
cell, each TTW sample with a depth sample at or before it, each usable GPS fix -- plus
evenly spaced filling nodes wherever consecutive epochs are more than `time_step_s`
apart (`next_node_times`; the sliding window builds the same nodes causally).

Measurement model, derived from the physics (u_a = water relative to the glider), with
the ocean velocity u_o(z) + b(t) at depth z and time t:
    u_a(z, t) = u_o(z) + b(t) - u_g(t) + n_a,   u_g(t) = u_o(z_g(t)) + b(t) + u_p(t).
The ADCP and TTW rows see b only through v - b (the velocity relative to the water), so
b is constrained by the positions (GPS) and its own process only: between fixes the
position uncertainty grows honestly with the unmodelled current variation. Without b
(sigma_b = 0) the estimator takes the current as perfectly known in time, and its
position std is far too small on dives with a tide (95 % coverage ~0.45 on paper_like).
A constant added to every b_k and taken from every u_o[j] changes no data row: the
zero-mean prior of b sets that split, so the profile (the part of the current constant
over the dive) carries up to ~sigma_b of level uncertainty that the GPS cannot remove.
Rows (each divided by its sigma; w(z) are linear-interpolation weights in depth):
    process     x_{k+1} - F(dt) x_k = w_k,  x = [p, v], F = [[1, dt], [0, 1]],
                Cov(w_k) = q [[dt^3/3, dt^2/2], [dt^2/2, dt]] (the exact discretisation
                of white acceleration noise of spectral density q = acceleration_psd),
                whitened by the Cholesky factor of Cov(w_k)^-1;
    anomaly     (b_{k+1} - phi b_k) / (sigma_b sqrt(1 - phi^2)) = 0, phi = exp(-dt / tau):
                the exact discretisation of a first-order Gauss-Markov (Ornstein-
                Uhlenbeck) process of stationary std sigma_b = current_anomaly_std_m_s
                and correlation time tau = current_anomaly_time_s;
    ADCP        sum_j w_j(z_c) u_o[j] + b_k - v_k = u_a(z_c, t_k), sigma = adcp_cell_noise
                (each valid cell c of the ensemble at node k);
    TTW         v_k - sum_j w_j(z_g) u_o[j] - b_k - a u_p,model(t_k) = 0,
                sigma = ttw_model_error
                (the correct sign: u_g - u_o(z_g) = u_p; the paper prints this row with
                the sign of the TTW term flipped). z_g: last depth sample at or before t_k;
    surface     v_k - sum_j w_j(z_g) u_o[j] - b_k [- w] = 0,  sigma = surface_drift_noise, at the
                GPS-fix nodes and the filling nodes while the glider is at the surface
                (`at_surface`): there the flight model does not apply (Seaglider files
                have no TTW at the surface), and without this row the surface intervals
                between the fixes and the dive would absorb the GPS displacement freely.
                Nodes of TTW samples get the TTW row instead (near the surface the glider
                may still be flying). Filling nodes under water (a flight-model gap, e.g.
                at the bottom turn) get the same row with sigma = ttw_gap_std_m_s (a
                glider's speed): without it the loose process model would let the velocity
                wander through a long gap. The nodes of an unrecorded ascent or descent
                (`DiveRecord.unrecorded_spans`) get it with sigma = speed x sqrt(n)
                (`observations.unrecorded_ttw_sigma`: only the span's mean TTW is
                bounded, by a glider's speed), and at the span's fix the glider is at 0 m;
    GPS         p_k = position of the fix in the local tangent plane at the datum,
                sigma = gps_position_std_m, or the fix's horizontal_std_m when that is 0.
Priors (also rows; they make the problem well posed without changing it much):
    first node  p_0 = 0 +- initial_position_std_m (huge: only matters without GPS),
                v_0 = 0 +- initial_velocity_std_m_s, b_0 = 0 +- sigma_b (stationary);
    profile     u_o[j+1] - u_o[j] = 0 +- profile_difference_m_s (first differences, per
                bin) and u_o[j] = mean_j +- std_j: by default 0 +- profile_prior_std_m_s,
                or a prior profile (e.g. the previous dive's) interpolated onto the grid
                with its own per-bin variance plus a depth-coherent variance of
                prior_drift_m_s_per_sqrt_h^2 per hour of age (prior time to first node,
                plus prior_lead_s): dense rows over the prior's bins;
    TTW scale   a = 1 +- ttw_scale_prior_std (on each of Re a, Im a): a flight model 1.5x
                too slow is well inside the prior, and the ADCP cells next to the glider
                (which see -a u_p) pin a, so the scale error does not leak into u_o.
Robust option (`robust`): Huber IRLS on the ADCP rows, weights from least_squares.huber_weights
on the whitened complex residual; the other rows keep weight 1.
Input rules (the same in the sliding window): cells deeper than the last depth node are
dropped (counted), an ensemble without a usable cell makes no node, a TTW sample before
the first depth sample is skipped, a GPS fix is skipped while the last depth before it
(if at most STALE_DEPTH_S old) is below SUBMERGED_DEPTH_M.
Output: profile bins informed by neither an ADCP cell nor a prior profile are NaN (they
are extrapolations of the first differences). Variances are those of the stated noise
levels, not rescaled by the fit; `diagnostics["chi2_per_dof"]` reports the fit, chi2 /
(2 rows - 2 unknowns) over real components like the inverse's variance factor (the
defaults are calibrated on the simulator: 95 % intervals cover the truth ~90-99 %, with
the scenarios' own time-varying currents; sigma_b = 0.02 m/s, tau = 1 h: bench/
bench_sliding_window.py --calibration). The output track's TTW velocity is
v - u_o(z_g) - b; the profile is u_o (the part of the current constant over the dive).
Without GPS the level of u_o and u_g (a common constant) and the positions are set by the
priors only: the solution says so (status NO_GPS, position std ~ initial_position_std_m).

Solve (`least_squares`, docs/method.md section 4): the rows are assembled once in COO
(complex); only a's column has complex coefficients, so east and north share one real
design and a is the solver's complex cross unknown. The chain is the
states in time order (block tridiagonal in blocks of ns), the dense block the profile.
Variances come from the same factors: the profile from the dense block, the track at up
to `position_std_max_points` nodes (refined around the fixes) and interpolated in time
between them, as the global inverse does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..config import ConfigBase, setting
from ..dive import SUBMERGED_DEPTH_M
from ..errors import ValidationError
from ..types import CurrentProfile
from . import grids


@dataclass(frozen=True)
class StateSpaceConfig(ConfigBase):
    """Noise levels and grids of the state-space model (the only copy of the defaults)."""

    adcp_cell_noise_m_s: float = setting(
        0.02, "one-sigma noise of an ADCP cell velocity, each horizontal component (the "
             "inverse's; with the Huber loss 0.025 over-covers the simulator's 95 % "
             "profile intervals, 0.994 on realtime_subset, and the CV on the real dives is "
             "the same: docs/method.md section 13)", "m/s")
    gps_position_std_m: float = setting(
        0.0, "one-sigma GPS position error per component; 0 = use each fix's "
             "horizontal_std_m", "m")
    acceleration_psd_m2_s3: float = setting(
        1e-3, "spectral density q of the white acceleration driving the constant-velocity "
              "model (velocity variance grows by q per second). Chosen by leave-one-"
              "mission-out CV on the shared real dives, which favours stiffer values on "
              "every fold (a held-out ensemble's glider velocity is predicted from its "
              "neighbours), within what the simulator allows: the glider's velocity jumps "
              "by ~0.3 m/s within a minute at the surface and the bottom turn, and 1e-4 "
              "smooths those jumps (profile RMSE on paper_like 0.026 at 1e-2, 0.028 at "
              "1e-3, 0.033 at 1e-4; docs/method.md section 13)", "m^2/s^3")
    ttw_model_error_m_s: float = setting(
        0.04, "one-sigma error of the scaled flight-model TTW velocity, per component", "m/s")
    surface_drift_noise_m_s: float = setting(
        0.05, "one-sigma error of 'at the surface the glider drifts with the current at "
              "its depth' (windage, Stokes drift), applied at every time node while the "
              "glider is at the surface", "m/s")
    ttw_gap_std_m_s: float = setting(
        0.3, "at filling nodes under water (no TTW sample: a flight-model gap) the glider "
             "moves through the water by 0 +- this (a glider's horizontal speed), so a "
             "long gap cannot let the velocity wander off", "m/s")
    profile_difference_m_s: float = setting(
        0.02, "one-sigma change of the current between adjacent depth bins", "m/s per bin")
    profile_prior_std_m_s: float = setting(
        1.0, "weak prior on every profile bin (0 +- this) when no prior profile is given",
        "m/s")
    depth_bin_m: float = setting(5.0, "spacing of the profile's depth nodes", "m")
    max_depth_m: float = setting(
        0.0, "deepest profile node; 0 = from the data (deepest cell or glider depth)", "m")
    time_step_s: float = setting(
        20.0, "longest interval between time nodes: longer gaps get filling nodes", "s")
    ttw_scale_prior_std: float = setting(
        0.5, "prior width of the complex TTW scale a around 1 (each of Re a, Im a)", "")
    ttw_scale_per_leg: bool = setting(
        False, "one complex TTW scale for the descent and another for the ascent (split "
               "at the deepest point): a flight model whose error depends on the pitch "
               "(batch only; the sliding window keeps one scale)")
    descent_ascent_profiles: bool = setting(
        True, "a profile for the descent and another for the ascent (split at the "
               "deepest point), tied like the two-profile inverse's: equal within "
               "leg_bottom_match_range_m of the bottom, their difference a random walk up "
               "from there reaching leg_difference_m_s at the top (batch only). Chosen "
               "by leave-one-mission-out CV on the shared real dives (every fold chooses "
               "it) and by the per-leg profile RMSE on the simulator: docs/method.md "
               "section 13")
    leg_difference_m_s: float = setting(
        0.1, "two profiles: prior std of descent minus ascent at the top of the dive "
             "(the two-profile inverse's profile_difference_m_s)", "m/s")
    leg_bottom_match_m_s: float = setting(
        0.005, "two profiles: std of descent minus ascent near the deepest glider depth",
        "m/s")
    leg_bottom_match_range_m: float = setting(
        20.0, "two profiles: depth range above the deepest glider depth where they agree",
        "m")
    initial_position_std_m: float = setting(
        1.0e4, "prior on the first node's position (0 +- this): a placeholder that only "
               "matters when no GPS fix anchors the track", "m")
    initial_velocity_std_m_s: float = setting(
        2.0, "prior on the first node's over-ground velocity (0 +- this)", "m/s")
    robust: bool = setting(
        True, "Huber loss on the ADCP rows by iteratively reweighted least squares, as "
              "the inverse (chosen by leave-one-mission-out CV; docs/method.md section "
              "13). Batch only: the sliding window stays plain least squares, so it equals "
              "the batch with robust off")
    huber_threshold: float = setting(
        2.5, "Huber threshold on |whitened ADCP residual| (east + i north): beyond it a "
             "cell's weight falls as threshold / |r|", "")
    robust_max_iterations: int = setting(10, "IRLS iteration limit (solves per dive)")
    prior_drift_m_s_per_sqrt_h: float = setting(
        0.03, "growth of a prior profile's uncertainty with its age (a depth-coherent "
              "random walk): variance += this^2 per hour", "m/s/sqrt(h)")
    current_anomaly_std_m_s: float = setting(
        0.02, "stationary std of the depth-uniform current anomaly b(t) (per component): "
              "the time variation of the current during a dive that a single profile "
              "u_o(z) cannot hold (internal tides, inertial motions: 5-10 cm/s). 0 = off "
              "(a current constant in time, the paper's model). Calibrated on the "
              "simulator: bench/bench_sliding_window.py --calibration", "m/s")
    current_anomaly_time_s: float = setting(
        3600.0, "correlation time tau of b(t) (first-order Gauss-Markov: b_{k+1} = "
                "exp(-dt/tau) b_k + w)", "s")
    position_std_max_points: int = setting(
        64, "compute the position std exactly at at most this many evenly spread nodes "
            "(refined around the GPS fixes) and interpolate it linearly between them "
            "(0 = every node)")
    surface_layer_std_m_s: float = setting(
        0.0, "prior std of the surface-layer velocity w (per component): the glider at the "
             "surface drifts with u_o(0) + w (windage, Stokes drift, a surface layer the "
             "deeper water does not share); 0 = no such unknown (the drift is u_o(0))",
        "m/s")
    prior_lead_s: float = setting(
        3600.0, "added to a prior profile's age: it must hold over the coming dive, whose "
                "middle is ~1 h after its start for a 2-4 h dive", "s")

    def __post_init__(self):
        self.check_positive("adcp_cell_noise_m_s", "acceleration_psd_m2_s3",
                            "surface_drift_noise_m_s", "ttw_gap_std_m_s",
                            "ttw_model_error_m_s", "profile_difference_m_s",
                            "profile_prior_std_m_s", "depth_bin_m", "time_step_s",
                            "ttw_scale_prior_std", "initial_position_std_m",
                            "initial_velocity_std_m_s", "current_anomaly_time_s")
        self.check_positive("gps_position_std_m", "max_depth_m", "prior_drift_m_s_per_sqrt_h",
                            "prior_lead_s", "current_anomaly_std_m_s", allow_zero=True)
        self.check_positive("huber_threshold")
        self.check("robust", isinstance(self.robust, bool), "must be true or false")
        self.check("ttw_scale_per_leg", isinstance(self.ttw_scale_per_leg, bool),
                   "must be true or false")
        self.check("descent_ascent_profiles", isinstance(self.descent_ascent_profiles, bool),
                   "must be true or false")
        self.check_positive("leg_difference_m_s", "leg_bottom_match_m_s",
                            "leg_bottom_match_range_m")
        self.check_integer("position_std_max_points")
        self.check_integer("robust_max_iterations", minimum=1)
        if self.max_depth_m:
            self.check("max_depth_m", self.max_depth_m >= self.depth_bin_m,
                       "must be 0 (from the data) or at least one depth bin")




# --- model pieces shared by the batch and the sliding window ---------------------


def profile_unknowns(config: StateSpaceConfig, n_depth_nodes: int) -> int:
    """Unknowns of the dense block: u_o on the depth nodes, a (column J), with the
    surface layer on w (column J + 1), with a scale per leg the ascent's a, then with
    descent and ascent profiles the ascent's u_o (`ascent_profile_column`; u_o above
    is then the descent's)."""
    return ascent_profile_column(config, n_depth_nodes) \
        + n_depth_nodes * bool(getattr(config, "descent_ascent_profiles", False))


def ascent_profile_column(config: StateSpaceConfig, n_depth_nodes: int) -> int:
    """First dense column of the ascent's profile (with `descent_ascent_profiles`)."""
    return n_depth_nodes + (config.surface_layer_std_m_s > 0) + n_scales(config)


def on_ascent_profile(block: RowBlock, ascent_rows, n_depth_nodes: int,
                      first_column: int) -> RowBlock:
    """`block` with the profile terms (columns < J) of its rows where `ascent_rows`
    (bool per row) moved to the ascent's profile, starting at `first_column`."""
    ascent = np.broadcast_to(np.asarray(ascent_rows, bool), (block.n_rows,))
    move = ascent[block.p_row] & (block.p_col < n_depth_nodes)
    return RowBlock(block.n_rows, block.s_row, block.s_col, block.s_val, block.p_row,
                    np.where(move, block.p_col + first_column, block.p_col), block.p_val,
                    block.rhs)


def leg_tie_rows(config: StateSpaceConfig, depth_nodes, max_depth_m: float) -> RowBlock:
    """Descent minus ascent, d = u_o - u_o^asc (the two-profile inverse's rows 5): 0 +-
    leg_bottom_match_m_s at the nodes within leg_bottom_match_range_m of the deepest
    glider depth (or of the grid's last node, if shallower); a random walk up from
    there, d(z_{j+1}) - d(z_j) = 0 +- leg_difference_m_s sqrt(dz / H)."""
    nj = depth_nodes.size
    a0 = ascent_profile_column(config, nj)
    dz = config.depth_bin_m
    # (a grid shallower than the dive, `max_depth_m` set: the legs agree at its bottom)
    deepest = min(max_depth_m, float(depth_nodes[-1]))
    bottom = np.flatnonzero((depth_nodes >= deepest - config.leg_bottom_match_range_m)
                            & (depth_nodes <= deepest + dz))
    sm = config.leg_bottom_match_m_s
    nb = bottom.size
    r = np.arange(nb)
    rows, cols, vals = [r, r], [bottom, a0 + bottom], [np.full(nb, 1 / sm), np.full(nb, -1 / sm)]
    step = config.leg_difference_m_s * math.sqrt(dz / max(max_depth_m, dz))
    j = np.arange(nj - 1)
    r = nb + j
    rows += [r, r, r, r]
    cols += [j, a0 + j, j + 1, a0 + j + 1]
    vals += [np.full(nj - 1, 1 / step), np.full(nj - 1, -1 / step),
             np.full(nj - 1, -1 / step), np.full(nj - 1, 1 / step)]
    return _block(nb + nj - 1, p=(np.concatenate(rows), np.concatenate(cols),
                                  np.concatenate(vals)))


def state_size(config: StateSpaceConfig) -> int:
    """Complex unknowns per time node: [p, v] (2), plus b with the current anomaly on (3)."""
    return 3 if config.current_anomaly_std_m_s > 0 else 2


def next_node_times(last_time_s: float | None, time_s: float, time_step_s: float) -> list[float]:
    """Node times to append so that an epoch at `time_s` gets a node after `last_time_s`.

    Returns [] when `time_s` equals the last node (the epoch reuses it), otherwise any
    filling nodes (evenly spaced, at most `time_step_s` apart) followed by `time_s`.
    The caller guarantees time_s >= last_time_s.
    """
    if last_time_s is None:
        return [time_s]
    if time_s == last_time_s:
        return []
    # The batch's rule (`node_times`) on the two epochs: one implementation, so the
    # window and the batch get the same nodes by construction.
    return node_times(np.array([last_time_s, time_s]), time_step_s)[1:].tolist()


def node_times(epochs_s: np.ndarray, time_step_s: float) -> np.ndarray:
    """All node times of sorted unique `epochs_s`: what `next_node_times` appends epoch by
    epoch, in one vectorised pass (the same floating-point operations, so the batch and
    the sliding window get identical nodes)."""
    e = np.asarray(epochs_s, dtype=float)
    if e.size < 2:
        return e.copy()
    gap = np.diff(e)
    n = np.ceil(gap / time_step_s).astype(np.int64)
    interval = np.repeat(np.arange(gap.size), n)          # interval of each later node
    j = np.arange(interval.size) - np.repeat(np.cumsum(n) - n, n) + 1   # 1..n_i
    t = e[interval] + gap[interval] * (j / n[interval])
    last = j == n[interval]
    t[last] = e[1:]                                       # the epoch itself, exactly
    return np.concatenate([e[:1], t])


def profile_depth_nodes(config: StateSpaceConfig, deepest_m: float = 0.0) -> np.ndarray:
    """Depth nodes 0, bin, 2 bin, ... to max_depth_m (or to `deepest_m` when auto)."""
    top = config.max_depth_m if config.max_depth_m else max(deepest_m, config.depth_bin_m)
    return grids.depth_grid(0.0, top, config.depth_bin_m)


@dataclass
class RowBlock:
    """Whitened complex rows: state part (COO over ns*node + {0: p, 1: v, 2: b}, ns =
    `state_size`), profile part (COO over the dense block of `profile_unknowns`: j =
    0..J-1 for u_o, J for a, ...) and right-hand side."""

    n_rows: int
    s_row: np.ndarray
    s_col: np.ndarray
    s_val: np.ndarray
    p_row: np.ndarray
    p_col: np.ndarray
    p_val: np.ndarray
    rhs: np.ndarray


def _block(n_rows, s=((), (), ()), p=((), (), ()), rhs=None) -> RowBlock:
    f = lambda x, dt: np.asarray(x, dtype=dt).ravel()  # noqa: E731
    return RowBlock(n_rows, f(s[0], np.int64), f(s[1], np.int64), f(s[2], complex),
                    f(p[0], np.int64), f(p[1], np.int64), f(p[2], complex),
                    np.zeros(n_rows, complex) if rhs is None else f(rhs, complex))


def process_rows(node0, node1, dt_s, q: float, ns: int = 2,
                 anomaly: tuple[float, float] | None = None) -> RowBlock:
    """Two rows per interval tying node0 to the next node node1, dt_s apart (module
    docstring, process); arrays with one entry per interval. With ns = 3 and
    `anomaly` = (sigma_b, tau) a third row per interval: the Gauss-Markov step of b."""
    node0 = np.atleast_1d(np.asarray(node0, np.int64))
    node1 = np.atleast_1d(np.asarray(node1, np.int64))
    dt = np.atleast_1d(np.asarray(dt_s, float))
    u11 = np.sqrt(12.0 / (q * dt ** 3))
    u12 = (-6.0 / (q * dt ** 2)) / u11
    u22 = 1.0 / np.sqrt(q * dt)
    # U = [[u11, u12], [0, u22]] is the Cholesky factor of Cov(w)^-1 (U^T U = Cov^-1),
    # in closed form for the 2x2 constant-velocity covariance.
    n = node0.size
    m = 3 if anomaly is not None else 2          # rows per interval
    r0 = m * np.arange(n)
    p0, v0, p1, v1 = ns * node0, ns * node0 + 1, ns * node1, ns * node1 + 1
    rows = [r0, r0, r0, r0, r0 + 1, r0 + 1]
    cols = [p0, v0, p1, v1, v0, v1]
    vals = [-u11, -u11 * dt - u12, u11, u12, -u22, u22]
    if anomaly is not None:
        # OU exact discretisation: b1 = phi b0 + w, Var(w) = sigma_b^2 (1 - phi^2).
        sigma_b, tau = anomaly
        phi = np.exp(-dt / tau)
        sw = sigma_b * np.sqrt(-np.expm1(-2.0 * dt / tau))
        rows += [r0 + 2, r0 + 2]
        cols += [ns * node0 + 2, ns * node1 + 2]
        vals += [-phi / sw, 1.0 / sw]
    return _block(m * n, s=(np.concatenate(rows), np.concatenate(cols),
                            np.concatenate(vals)))


def _velocity_cols(node, ns: int, sign_v: float, sigma) -> tuple:
    """State part of a row in v_node (coefficient sign_v / sigma) and, with ns = 3, in
    b_node (-sign_v / sigma): the rows see the glider's velocity relative to the local
    water, v - b, or its negative."""
    r = np.arange(node.size)
    c = np.full(node.size, sign_v / sigma)
    if ns == 2:
        return r, ns * node + 1, c
    return (np.concatenate([r, r]), np.concatenate([ns * node + 1, ns * node + 2]),
            np.concatenate([c, -c]))


def adcp_rows(cell_node, cell_depth_m, cell_velocity, depth_nodes, sigma: float,
              ns: int = 2) -> RowBlock:
    """One row per cell: (w(z_c) . u_o + b_node - v_node) / sigma = u_a / sigma."""
    z = np.atleast_1d(np.asarray(cell_depth_m, dtype=float))
    node = np.atleast_1d(np.asarray(cell_node, np.int64))
    i, w = grids.interpolation_weights(depth_nodes, z)
    n = z.size
    r = np.arange(n)
    s = _velocity_cols(node, ns, -1.0, sigma)
    p = (np.concatenate([r, r]), np.concatenate([i, i + 1]),
         np.concatenate([(1.0 - w) / sigma, w / sigma]))
    return _block(n, s=s, p=p, rhs=np.asarray(cell_velocity) / sigma)


def ttw_rows(node, glider_depth_m, ttw_model, depth_nodes, sigma: float,
             ns: int = 2, surface_layer: bool = False, scale_offset=0) -> RowBlock:
    """(v_node - w(z_g) . u_o - b_node - a u_p,model [- w_s]) / sigma = 0, one row per TTW
    sample; with `surface_layer` the samples at the surface (z_g <= SUBMERGED_DEPTH_M,
    where the model says 0 and the glider drifts) also see w_s, as the surface rows.
    `scale_offset` (per row, 0 or 1 with a scale per leg) picks the scale a: the descent's
    (or the dive's) at column J, the ascent's after w (`scale_columns`)."""
    node = np.atleast_1d(np.asarray(node, np.int64))
    z_g = np.atleast_1d(np.asarray(glider_depth_m, float))
    i, w = grids.interpolation_weights(depth_nodes, z_g)
    n = node.size
    r = np.arange(n)
    offset = np.broadcast_to(np.asarray(scale_offset, np.int64), (n,))
    scale = depth_nodes.size + offset * (1 + int(surface_layer))  # a's column (see above)
    rows, cols = [r, r, r], [i, i + 1, scale]
    vals = [-(1.0 - w) / sigma, -w / sigma, -np.atleast_1d(np.asarray(ttw_model, complex)) / sigma]
    if surface_layer:
        top = np.flatnonzero(np.broadcast_to(z_g, (n,)) <= SUBMERGED_DEPTH_M)
        rows.append(top)
        cols.append(np.full(top.size, depth_nodes.size + 1))
        vals.append(np.full(top.size, -1.0 / sigma))
    p = (np.concatenate(rows), np.concatenate(cols), np.concatenate(vals))
    return _block(n, s=_velocity_cols(node, ns, 1.0, sigma), p=p)


def surface_drift_rows(node, glider_depth_m, depth_nodes, sigma: float,
                       ns: int = 2, surface_layer: bool = False) -> RowBlock:
    """(v_node - w(z_g) . u_o - b_node [- w_s]) / sigma = 0: at the surface the glider drifts
    with the current (the flight model does not apply there; a TTW sample, if any, adds
    its row), plus the surface-layer velocity w_s (column J + 1) when `surface_layer`."""
    node = np.atleast_1d(np.asarray(node, np.int64))
    i, w = grids.interpolation_weights(depth_nodes, np.atleast_1d(glider_depth_m))
    r = np.arange(node.size)
    rows, cols, vals = [r, r], [i, i + 1], [-(1.0 - w) / sigma, -w / sigma]
    if surface_layer:
        rows.append(r)
        cols.append(np.full(node.size, depth_nodes.size + 1))
        vals.append(np.full(node.size, -1.0 / sigma))
    p = (np.concatenate(rows), np.concatenate(cols), np.concatenate(vals))
    return _block(node.size, s=_velocity_cols(node, ns, 1.0, sigma), p=p)


def at_surface(depth_before_m: float | None) -> bool:
    """The glider is at the surface when the last depth sample *before* the time is at
    most SUBMERGED_DEPTH_M deep (or there is none yet). Strictly before, because a depth
    sample stamped with the same time as a GPS fix arrives after it (DiveRecord order)."""
    return depth_before_m is None or depth_before_m <= SUBMERGED_DEPTH_M


#: A depth sample older than this (s) says nothing about whether a GPS fix was taken at
#: the surface (Seaglider files end their depth record before the post-dive fixes).
STALE_DEPTH_S = 60.0


def gps_usable(depth_before_m: float | None, depth_age_s: float) -> bool:
    """A fix is used unless the last depth sample before it, taken at most STALE_DEPTH_S
    earlier, is deeper than SUBMERGED_DEPTH_M (a fix cannot come from under water)."""
    return depth_before_m is None or depth_age_s > STALE_DEPTH_S \
        or depth_before_m <= SUBMERGED_DEPTH_M


def gps_rows(node, position, sigma, ns: int = 2) -> RowBlock:
    """p_node / sigma = fix position / sigma, one row per fix."""
    node = np.atleast_1d(np.asarray(node, np.int64))
    sig = np.broadcast_to(np.asarray(sigma, float), node.shape)
    r = np.arange(node.size)
    return _block(node.size, s=(r, ns * node, 1.0 / sig),
                  rhs=np.atleast_1d(np.asarray(position, complex)) / sig)


def anomaly_process(config: StateSpaceConfig) -> tuple[float, float] | None:
    """(sigma_b, tau) of the current anomaly's Gauss-Markov process, None when off."""
    if state_size(config) == 2:
        return None
    return config.current_anomaly_std_m_s, config.current_anomaly_time_s


def first_node_rows(config: StateSpaceConfig, node: int = 0) -> RowBlock:
    """Priors on the first node's position, velocity and (when on) current anomaly, the
    latter its stationary distribution 0 +- sigma_b (module docstring)."""
    ns = state_size(config)
    sig = [config.initial_position_std_m, config.initial_velocity_std_m_s,
           config.current_anomaly_std_m_s][:ns]
    return _block(ns, s=(range(ns), [ns * node + c for c in range(ns)],
                         [1.0 / s for s in sig]))


@dataclass(frozen=True, eq=False)
class ProfilePrior:
    """Gaussian prior of the profile on the depth nodes (see `prior_profile_moments`):
    per-node mean (complex) and std, plus a depth-coherent variance `common_var` shared
    by the nodes where `has` (a prior profile) is True."""

    mean: np.ndarray
    std: np.ndarray
    common_var: float
    has: np.ndarray


def scalar_prior_rows(column: int, mean: complex, std: float) -> RowBlock:
    """One prior row on a dense-block unknown: (x - mean) / std = 0 (the TTW scale a at
    column J, the surface layer w at J + 1)."""
    return _block(1, p=([0], [column], [1.0 / std]), rhs=[mean / std])


def n_scales(config: StateSpaceConfig) -> int:
    """TTW-scale unknowns after the profile nodes: one per leg or one for the dive."""
    return 2 if getattr(config, "ttw_scale_per_leg", False) else 1


def scale_columns(config: StateSpaceConfig, n_depth_nodes: int) -> np.ndarray:
    """Columns of the TTW scales among the profile unknowns [u_o (J), a (J), w (J + 1,
    with the surface layer), the ascent's a (last, with a scale per leg)]."""
    first = [n_depth_nodes]
    if n_scales(config) == 2:
        first.append(n_depth_nodes + 1 + (config.surface_layer_std_m_s > 0))
    return np.array(first, np.int64)


def profile_prior_rows(config: StateSpaceConfig, prior: ProfilePrior,
                       with_scale: bool = True) -> RowBlock:
    """Rows of the profile prior, the first differences and (optionally) the TTW-scale
    prior. Nodes of a prior profile share the common variance: their covariance is
    diag(std^2) + common_var 1 1^T, whitened by the inverse of its Cholesky factor
    (dense rows over those nodes); the other nodes get one row each."""
    mean, std = prior.mean, prior.std
    nj = mean.size
    lone = np.flatnonzero(~prior.has) if prior.common_var > 0 else np.arange(nj)
    rows, cols, vals, rhs = [np.arange(lone.size)], [lone], [1.0 / std[lone]], \
        [mean[lone] / std[lone]]
    n = lone.size
    if prior.common_var > 0 and prior.has.any():
        idx = np.flatnonzero(prior.has)
        cov = np.diag(std[idx] ** 2) + prior.common_var
        w = sla.solve_triangular(np.linalg.cholesky(cov), np.eye(idx.size), lower=True)
        r, c = np.tril_indices(idx.size)
        rows.append(n + r)
        cols.append(idx[c])
        vals.append(w[r, c])
        rhs.append(w @ mean[idx])
        n += idx.size
    profile_block = stack_row_blocks([
        _block(n, p=(np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)),
               rhs=np.concatenate(rhs)),
        profile_difference_rows(config, nj)])
    if not with_scale:
        return profile_block
    blocks = [profile_block] + [scalar_prior_rows(int(c), 1.0, config.ttw_scale_prior_std)
                                for c in scale_columns(config, nj)]
    if config.surface_layer_std_m_s > 0:
        blocks.append(scalar_prior_rows(nj + 1, 0.0, config.surface_layer_std_m_s))
    return stack_row_blocks(blocks)


def profile_difference_rows(config: StateSpaceConfig, n_depth_nodes: int) -> RowBlock:
    """(u_o[j+1] - u_o[j]) / profile_difference_m_s = 0, every pair of depth nodes."""
    d = np.arange(n_depth_nodes - 1)
    sd = config.profile_difference_m_s
    return _block(d.size, p=(np.concatenate([d, d]), np.concatenate([d, d + 1]),
                             np.concatenate([np.full(d.size, -1.0 / sd),
                                             np.full(d.size, 1.0 / sd)])))


def stack_row_blocks(blocks) -> RowBlock:
    """The row blocks one below the other (one block of their rows)."""
    offsets = np.cumsum([0] + [b.n_rows for b in blocks])
    cat = lambda name, shift: np.concatenate(  # noqa: E731
        [getattr(b, name) + (o if shift else 0) for b, o in zip(blocks, offsets)])
    return RowBlock(int(offsets[-1]), cat("s_row", True), cat("s_col", False),
                    cat("s_val", False), cat("p_row", True), cat("p_col", False),
                    cat("p_val", False), cat("rhs", False))


def prior_profile_moments(config: StateSpaceConfig, depth_nodes, prior: CurrentProfile | None,
                          at_time_s: float, level_var: float | None = None) -> ProfilePrior:
    """The prior on `depth_nodes` from an optional prior profile.

    A prior profile is interpolated linearly between its finite bins (no extrapolation
    beyond them: those nodes get the default 0 +- profile_prior_std_m_s); its own per-
    component variance (mean of east and north) stays per node. Its age -- from
    prior.time_s to at_time_s, plus prior_lead_s because it must hold over the coming
    dive, not just at its start -- adds a depth-coherent variance prior_drift^2 per hour
    (the current changes between dives mostly as a whole: tides, inertial motions,
    eddies; independent per-node inflation would let the depth average stay certain).
    `level_var` (m^2/s^2, a forecast's): that depth-coherent variance instead.
    """
    nj = depth_nodes.size
    mean = np.zeros(nj, complex)
    std = np.full(nj, config.profile_prior_std_m_s)
    has = np.zeros(nj, bool)
    if prior is None:
        return ProfilePrior(mean, std, 0.0, has)
    if not isinstance(prior, CurrentProfile):
        raise ValidationError("prior", f"expected a CurrentProfile, got {type(prior).__name__}")
    ok = (np.isfinite(prior.velocity_east_m_s) & np.isfinite(prior.velocity_north_m_s)
          & np.isfinite(prior.std_east_m_s) & np.isfinite(prior.std_north_m_s))
    if not ok.any():
        return ProfilePrior(mean, std, 0.0, has)
    z = prior.depth_m[ok]
    inside = (depth_nodes >= z[0]) & (depth_nodes <= z[-1])
    var = 0.5 * (prior.std_east_m_s[ok] ** 2 + prior.std_north_m_s[ok] ** 2)
    # A prior with zero std would be an equality; keep a floor far below any real error.
    std[inside] = np.sqrt(np.maximum(np.interp(depth_nodes[inside], z, var), 1e-8))
    mean[inside] = (np.interp(depth_nodes[inside], z, prior.velocity_east_m_s[ok])
                    + 1j * np.interp(depth_nodes[inside], z, prior.velocity_north_m_s[ok]))
    has[inside] = True
    if level_var is None:
        age_h = (max(0.0, at_time_s - prior.time_s) + config.prior_lead_s) / 3600.0
        level_var = config.prior_drift_m_s_per_sqrt_h ** 2 * age_h
    return ProfilePrior(mean, std, float(level_var), has)


def adcp_bin_counts(depth_nodes, cell_depth_m) -> np.ndarray:
    """ADCP cells informing each depth node (a cell counts for both of its nodes)."""
    i, w = grids.interpolation_weights(depth_nodes, cell_depth_m)
    counts = np.zeros(depth_nodes.size, np.int64)
    np.add.at(counts, i, (w < 1.0).astype(np.int64))
    np.add.at(counts, i + 1, (w > 0.0).astype(np.int64))
    return counts
