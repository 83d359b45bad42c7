"""Sliding-window (fixed-lag) estimator: the state-space model of `statespace`, run causally.

The model -- unknowns, rows, priors and noise levels -- is exactly that of
`glider_adcp_nav.estimators.statespace` (read its docstring); the row builders are the
same functions, so the window and the batch solve one problem.

Unknowns held (complex, east + i north):
    the profile u_o on the fixed depth nodes 0 .. max_depth_m (bounded), the TTW scale a,
    and the states [p_k, v_k] -- plus the current anomaly b_k when
    current_anomaly_std_m_s > 0 -- of the newest `max_window_states` time nodes (at most
    `window_s` apart from oldest to newest). b is marginalised with its node like p and
    v (its Gauss-Markov rows tie consecutive nodes only), so the exactness below holds
    with it too.

Information form. One dense Hermitian information matrix Lambda and vector eta over
[profile + a | window slots] of fixed size (J + 1 + ns (max_window_states + 1)), ns = 2
or 3 unknowns per node: memory
and work per update do not grow with the dive or the mission. Each accepted sample adds
its whitened rows H (from the shared builders): Lambda += H^H H, eta += H^H b. A time node
leaving the window is marginalised *exactly* by the Schur complement
    Lambda_kk <- Lambda_kk - Lambda_ko Lambda_oo^-1 Lambda_ok,
    eta_k <- eta_k - Lambda_ko Lambda_oo^-1 eta_o
over the unknowns it is coupled to (the next state and the profile + a), which become
the Gaussian prior of what stays. `estimate()` solves the window with the same
solver as the batch (`least_squares`: banded chain of window states, dense [oldest state,
profile] block, a as the cross unknowns); since the model is linear, the newest state and
the profile equal the batch solution given the same data (the filtering estimate), and
with a window covering the dive the final estimate equals `solve_state_space`.
Work per update: O(window x J) for the chain plus O(J_a^3) for the dense block, where
J_a is the number of depth nodes down to the deepest one any data row or prior touched
(the untouched nodes below are eliminated exactly first: they couple to the rest only
through one first difference), and O(J^2) per marginalised state.

Dives and priors. `set_prior_profile(profile)` replaces the profile unknowns: the old
profile is marginalised out (exactly, after the window is marginalised down to its
newest state, so that the chain of states stays banded), the new one starts from the
given profile, interpolated onto the depth nodes, with a depth-coherent variance of
prior_drift_m_s_per_sqrt_h^2 per hour of age, the age running from profile.time_s to the
newest node (or, before any data, to the first node: as `solve_state_space(record,
prior=...)` does) plus prior_lead_s.
`reset_dive()` does the same with the window's own current profile.

Position anchoring. Until a GPS fix is accepted the position is only the first-node
placeholder prior (0 +- initial_position_std_m): `GliderState.position_anchored` is False
and the position covariance is that huge placeholder. The datum is the first accepted
fix unless `set_datum` is called.

Input checks (never an exception): every `add_*` returns an `AddOutcome` with a
`Rejection` reason when the sample is not used (wrong type, out of order, duplicate time,
no valid cell, all cells below the depth grid, TTW before any depth, implausible speed,
implausible depth rate, GPS fix while submerged, implausible GPS jump); `rejections`
counts them. No clock (times are the samples' own), no logging, no ROS types.
"""

from __future__ import annotations

import enum
import math
import time
from collections import Counter, deque
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..config import setting
from ..dive import SUBMERGED_DEPTH_M
from ..errors import EstimationError, ValidationError
from ..geodesy import LocalTangentPlane
from ..types import (AdcpEnsemble, Attitude, CurrentProfile, DepthSample, GliderState, GpsFix,
                     TtwSample)
from . import grids
from .statespace import (RowBlock, StateSpaceConfig, adcp_bin_counts, adcp_rows,
                         anomaly_process, at_surface, first_node_rows, gps_rows, gps_usable,
                         next_node_times, prior_profile_moments, process_rows,
                         profile_depth_nodes, profile_prior_rows, state_size,
                         surface_drift_rows, ttw_rows)
from .least_squares import NormalEquations, solve_normal_equations

#: Depth samples remembered for "the last depth before t" (bounded memory). Samples
#: older than the one before the newest node are pruned, so this only binds when more
#: than this many depth samples arrive between two epochs.
_DEPTH_HISTORY = 4096


@dataclass(frozen=True)
class SlidingWindowConfig(StateSpaceConfig):
    """The state-space model settings (inherited: one copy of each default) plus the
    window and the input plausibility limits."""

    max_depth_m: float = setting(
        1000.0, "deepest profile node of the window (a fixed, bounded depth grid; cells "
                "below it are dropped)", "m")
    # Two priors matter more onboard than after the dive: under water no GPS fixes the
    # level of the current, only the prior and the pre-dive surface drift (which carries
    # windage and a surface layer the deep water does not share) do. Both defaults were
    # chosen on surfacing errors over simulated missions and the shared real dives
    # (docs/method.md, "Onboard priors"); the batch keeps its own, GPS-anchored ones.
    profile_prior_std_m_s: float = setting(
        0.3, "prior on every profile bin (0 +- this) when no prior profile is given; with "
             "the first differences it is a current of ~0.08 m/s std correlated over "
             "~150 m, which keeps the first dive's level from following the surface drift "
             "alone", "m/s")
    prior_drift_m_s_per_sqrt_h: float = setting(
        0.01, "growth of a prior profile's (the previous dive's) uncertainty with its age, "
              "depth-coherent: variance += this^2 per hour. Onboard the previous dive's "
              "GPS-anchored profile is a better guide to the level under water than the "
              "surface drift, so it is trusted more than in the batch", "m/s/sqrt(h)")
    window_s: float = setting(
        300.0, "longest time span of the states kept in the window (older ones are "
               "marginalised)", "s")
    max_window_states: int = setting(
        64, "most time nodes kept in the window (bounds memory and work: the information "
            "matrix holds (J + 1 + 2 (this + 1))^2 complex numbers, J depth nodes)")
    max_ttw_speed_m_s: float = setting(
        2.0, "TTW samples faster than this are rejected as implausible", "m/s")
    max_vertical_speed_m_s: float = setting(
        2.0, "depth samples implying a faster vertical speed are rejected", "m/s")
    max_gps_speed_m_s: float = setting(
        5.0, "GPS fixes implying a faster drift from the previous fix (beyond 3 sigma of "
             "both fixes) are rejected", "m/s")

    def model_config(self) -> StateSpaceConfig:
        """The shared model settings as a StateSpaceConfig (for the batch solve of the
        same model, e.g. the post-dive smoother on the window's depth grid)."""
        return StateSpaceConfig(**{f.name: getattr(self, f.name)
                                   for f in StateSpaceConfig.fields()})

    def __post_init__(self):
        super().__post_init__()
        self.check("ttw_scale_per_leg", not self.ttw_scale_per_leg,
                   "the sliding window estimates one TTW scale (a leg's scale is not "
                   "known before its end)")
        self.check("max_depth_m", self.max_depth_m > 0,
                   "the window needs a fixed depth grid: give a depth > 0")
        self.check_positive("window_s", "max_ttw_speed_m_s", "max_vertical_speed_m_s",
                            "max_gps_speed_m_s")
        self.check("robust", self.robust is False,
                   "the sliding window is plain least squares (robust is batch only)")
        self.check_integer("max_window_states", minimum=1)


class Rejection(str, enum.Enum):
    """Why a sample was not used (the node counts these in diagnostics)."""

    WRONG_TYPE = "wrong_type"
    OUT_OF_ORDER = "out_of_order"
    DUPLICATE = "duplicate"
    NO_VALID_CELLS = "no_valid_cells"
    BELOW_DEPTH_GRID = "below_depth_grid"
    NO_DEPTH_YET = "no_depth_yet"
    IMPLAUSIBLE_SPEED = "implausible_speed"
    IMPLAUSIBLE_DEPTH_RATE = "implausible_depth_rate"
    GPS_WHILE_SUBMERGED = "gps_while_submerged"
    IMPLAUSIBLE_GPS_JUMP = "implausible_gps_jump"


@dataclass(frozen=True)
class AddOutcome:
    """Result of an `add_*` call: accepted, or the rejection reason with a readable detail."""

    accepted: bool
    reason: Rejection | None = None
    detail: str = ""
    cells_dropped: int = 0

    def __bool__(self) -> bool:
        return self.accepted


_ACCEPTED = AddOutcome(True)


@dataclass(frozen=True)
class InnovationStats:
    """Innovations of the newest measurements against the previous estimate (computed
    for an ensemble or fix only when `estimate()` was called since the previous one).

    Attributes:
        n_adcp: ensembles whose innovation was computed.
        last_adcp_rms_m_s: RMS per component of (measured - predicted) cell velocities of
            the last ensemble, m/s.
        mean_adcp_normalised_sq: running mean of (rms / adcp_cell_noise)^2 (about 1 or
            less when the noise levels are right).
        n_gps: fixes whose innovation was computed.
        last_gps_innovation_m: distance of the last fix from the predicted position, m.
    """

    n_adcp: int = 0
    last_adcp_rms_m_s: float = math.nan
    mean_adcp_normalised_sq: float = math.nan
    n_gps: int = 0
    last_gps_innovation_m: float = math.nan


@dataclass(frozen=True, eq=False)
class WindowEstimate:
    """What `SlidingWindowEstimator.estimate()` returns.

    Attributes:
        state: the newest state (position, OTG velocity, 4x4 covariance, anchoring;
            depth = the last depth sample at or before it, 0 before the first one).
        profile: the current profile on the window's depth nodes (label "window"; NaN
            where neither ADCP cells nor a prior inform a bin).
        ttw_scale, ttw_heading_offset_rad, ttw_scale_std: |a|, -arg(a) (model minus true
            direction, as DiveSolution) and the std of a.
        innovation_stats: see InnovationStats.
        n_states: time nodes in the window now.
        window_time_s, window_east_m, window_north_m: smoothed positions of the window's
            nodes (oldest first).
        update_seconds: time spent in this solve (diagnostics only; not a clock input).
    """

    state: GliderState
    profile: CurrentProfile
    ttw_scale: float
    ttw_heading_offset_rad: float
    ttw_scale_std: float
    innovation_stats: InnovationStats
    n_states: int
    window_time_s: np.ndarray
    window_east_m: np.ndarray
    window_north_m: np.ndarray
    update_seconds: float


class SlidingWindowEstimator:
    """The causal state-space estimator (module docstring)."""

    def __init__(self, config: SlidingWindowConfig | None = None):
        config = SlidingWindowConfig() if config is None else config
        if not isinstance(config, SlidingWindowConfig):
            raise ValidationError("config", "expected a SlidingWindowConfig, got "
                                            f"{type(config).__name__}")
        self.config = config
        self.depth_nodes = profile_depth_nodes(config)
        self._nj = self.depth_nodes.size
        self._np = self._nj + 1                      # profile + a
        self._n_slots = config.max_window_states + 1
        self._ns = state_size(config)                # [p, v] or [p, v, b] per node
        self._anomaly = anomaly_process(config)
        n = self._np + self._ns * self._n_slots
        self._info = np.zeros((n, n), complex)
        self._eta = np.zeros(n, complex)
        self.rejections: Counter = Counter()
        self._datum: LocalTangentPlane | None = None
        self.reset()

    # --- public API ---------------------------------------------------------------------
    def reset(self) -> None:
        """Forget everything except the configuration (and a datum set by `set_datum`)."""
        self._info[:] = 0.0
        self._eta[:] = 0.0
        self._slots: deque[tuple[int, float]] = deque()
        self._free = list(range(self._n_slots - 1, -1, -1))
        self._started = False
        self._pending_prior: CurrentProfile | None = None
        self._prior_has = np.zeros(self._nj, bool)
        self._counts = np.zeros(self._nj, np.int64)
        self._deepest_bin = -1
        self._depths: deque[tuple[float, float]] = deque(maxlen=_DEPTH_HISTORY)
        self._last = {"ensemble": None, "ttw": None, "gps": None, "depth": None,
                      "attitude": None}
        self._last_fix: GpsFix | None = None
        self._attitude: Attitude | None = None
        self._anchored = False
        self._cache: WindowEstimate | None = None
        self._cache_x = None                         # (profile complex, a, p, v, t)
        self._innov = InnovationStats()
        if not getattr(self, "_datum_fixed", False):
            self._datum = None

    def set_datum(self, latitude_deg: float, longitude_deg: float) -> None:
        """Fix the east/north origin (before any GPS fix is added)."""
        if self._anchored:
            raise EstimationError("the datum cannot change after GPS fixes were used")
        self._datum = LocalTangentPlane(float(latitude_deg), float(longitude_deg))
        self._datum_fixed = True

    @property
    def n_states(self) -> int:
        return len(self._slots)

    @property
    def position_anchored(self) -> bool:
        return self._anchored

    def add_depth(self, sample: DepthSample) -> AddOutcome:
        bad = self._check_stream("depth", sample, DepthSample)
        if bad is not None:
            return bad
        if self._depths:
            t0, z0 = self._depths[-1]
            rate = abs(sample.depth_m - z0) / (sample.time_s - t0)
            if rate > self.config.max_vertical_speed_m_s:
                return self._reject(Rejection.IMPLAUSIBLE_DEPTH_RATE,
                                    f"depth {sample.depth_m:.1f} m implies {rate:.2f} m/s")
        self._depths.append((sample.time_s, sample.depth_m))
        self._last["depth"] = sample.time_s
        return _ACCEPTED

    def add_attitude(self, sample: Attitude) -> AddOutcome:
        """Attitude is not used by the model (ADCP and TTW come in ENU); the latest one is
        reported with the state."""
        bad = self._check_stream("attitude", sample, Attitude)
        if bad is not None:
            return bad
        self._attitude = sample
        self._last["attitude"] = sample.time_s
        return _ACCEPTED

    def add_ttw(self, sample: TtwSample) -> AddOutcome:
        bad = self._check_stream("ttw", sample, TtwSample, epoch=True)
        if bad is not None:
            return bad
        speed = math.hypot(sample.velocity_east_m_s, sample.velocity_north_m_s)
        if speed > self.config.max_ttw_speed_m_s:
            return self._reject(Rejection.IMPLAUSIBLE_SPEED, f"TTW speed {speed:.2f} m/s")
        z = self._depth_at(sample.time_s)
        if z is None:
            return self._reject(Rejection.NO_DEPTH_YET, "no depth sample at or before it")
        slot = self._node_at(sample.time_s)
        self._add_rows(ttw_rows(slot, z, complex(sample.velocity_east_m_s,
                                                 sample.velocity_north_m_s),
                                self.depth_nodes, self.config.ttw_model_error_m_s, self._ns))
        self._last["ttw"] = sample.time_s
        return _ACCEPTED

    def add_ensemble(self, ensemble: AdcpEnsemble) -> AddOutcome:
        bad = self._check_stream("ensemble", ensemble, AdcpEnsemble, epoch=True)
        if bad is not None:
            return bad
        valid = ensemble.valid
        if not valid.any():
            return self._reject(Rejection.NO_VALID_CELLS, "every cell is NaN")
        ok = valid & (ensemble.cell_depth_m <= self.depth_nodes[-1])
        dropped = int(np.sum(valid & ~ok))
        if not ok.any():
            return self._reject(Rejection.BELOW_DEPTH_GRID,
                                f"all cells deeper than {self.depth_nodes[-1]:.0f} m")
        z = ensemble.cell_depth_m[ok]
        ua = ensemble.velocity_east_m_s[ok] + 1j * ensemble.velocity_north_m_s[ok]
        self._innovate_adcp(ensemble.time_s, z, ua)
        slot = self._node_at(ensemble.time_s)
        self._add_rows(adcp_rows(np.full(z.size, slot), z, ua, self.depth_nodes,
                                 self.config.adcp_cell_noise_m_s, self._ns))
        self._counts += adcp_bin_counts(self.depth_nodes, z)
        self._last["ensemble"] = ensemble.time_s
        return AddOutcome(True, cells_dropped=dropped)

    def add_gps_fix(self, fix: GpsFix) -> AddOutcome:
        bad = self._check_stream("gps", fix, GpsFix, epoch=True)
        if bad is not None:
            return bad
        before = self._depth_sample_before(fix.time_s)
        if before is not None and not gps_usable(before[1], fix.time_s - before[0]):
            return self._reject(Rejection.GPS_WHILE_SUBMERGED,
                                f"glider deeper than {SUBMERGED_DEPTH_M} m")
        sigma = self.config.gps_position_std_m or fix.horizontal_std_m
        plane = self._datum or LocalTangentPlane(fix.latitude_deg, fix.longitude_deg)
        east, north = plane.to_enu(fix.latitude_deg, fix.longitude_deg)
        if self._last_fix is not None:
            pe, pn = plane.to_enu(self._last_fix.latitude_deg, self._last_fix.longitude_deg)
            prev_sigma = self.config.gps_position_std_m or self._last_fix.horizontal_std_m
            jump = math.hypot(float(east - pe), float(north - pn))
            allowed = self.config.max_gps_speed_m_s * (fix.time_s - self._last_fix.time_s) \
                + 3.0 * (sigma + prev_sigma)
            if jump > allowed:
                return self._reject(Rejection.IMPLAUSIBLE_GPS_JUMP,
                                    f"{jump:.0f} m from the previous fix")
        self._datum = plane
        position = complex(float(east), float(north))
        self._innovate_gps(fix.time_s, position)
        slot = self._node_at(fix.time_s, gps=True)
        self._add_rows(gps_rows([slot], position, sigma, self._ns))
        self._anchored = True
        self._last_fix = fix
        self._last["gps"] = fix.time_s
        return _ACCEPTED

    def set_prior_profile(self, profile: CurrentProfile, time_s: float | None = None) -> None:
        """Start the profile from `profile` (e.g. the previous dive's post-dive profile).

        The window is first marginalised down to its newest state, then the current
        profile unknowns are marginalised out (both exactly) and replaced; the TTW scale
        and the newest state keep what they know. The prior's variance is inflated to
        `time_s` (default: the newest node; before any data: the first node to come).
        """
        if not isinstance(profile, CurrentProfile):
            raise ValidationError("profile", "expected a CurrentProfile, got "
                                             f"{type(profile).__name__}")
        if not self._started:
            self._pending_prior = profile
            return
        at = self._slots[-1][1] if time_s is None else float(time_s)
        self._replace_profile(profile, at)

    def reset_dive(self) -> None:
        """Start a new dive's profile from the window's current profile (as a prior,
        inflated with time like any prior). States and TTW scale carry on."""
        if not self._started:
            return
        current = self.estimate().profile
        prior = CurrentProfile(time_s=current.time_s, depth_m=current.depth_m,
                               velocity_east_m_s=current.velocity_east_m_s,
                               velocity_north_m_s=current.velocity_north_m_s,
                               std_east_m_s=current.std_east_m_s,
                               std_north_m_s=current.std_north_m_s,
                               observation_count=current.observation_count, label="prior")
        self._replace_profile(prior, self._slots[-1][1])

    def estimate(self) -> WindowEstimate:
        """The newest state, the profile, the TTW scale (solved if anything changed)."""
        if self._cache is not None:
            return self._cache
        if not self._slots:
            raise EstimationError("no estimate yet: no ADCP ensemble, TTW sample or GPS fix "
                                  "has been accepted")
        started = time.perf_counter()
        order = [s for s, _ in self._slots]
        ns = self._ns
        sidx = lambda s: [self._np + ns * s + c for c in range(ns)]  # noqa: E731
        nj = self._nj
        info, eta = self._info, self._eta
        n_act, tail = self._profile_tail()
        dense_idx = np.array(sidx(order[0]) + list(range(n_act)))
        chain_idx = np.array([i for s in order[1:] for i in sidx(s)], dtype=np.int64)
        n_c = chain_idx.size
        normal = NormalEquations.from_complex_information(info, eta, chain_idx, dense_idx,
                                                          [nj])
        if tail is not None:  # the eliminated deep bins' Schur term on the last active one
            link, col0, y_eta = tail
            last = ns - 1 + n_act
            normal.dense[last, last] -= abs(link) ** 2 * col0[0].real
            normal.rhs[n_c + last] -= [(link * y_eta[0]).real, (link * y_eta[0]).imag]
        sol = solve_normal_equations(normal)
        x = sol.complex_unknowns                     # [chain states, oldest state, profile]
        newest = np.array([n_c - ns, n_c - ns + 1]) if n_c else n_c + np.arange(2)
        p, v = x[newest]
        b = x[newest[0] + 2] if ns == 3 else 0j
        cov = sol.covariance(newest)[np.ix_([0, 2, 1, 3], [0, 2, 1, 3])]   # [p_e, p_n, v_e, v_n]
        profile_at = n_c + ns + np.arange(n_act)
        u_o = np.empty(nj, complex)
        u_o[:n_act] = x[profile_at]
        prof_std = np.full(nj, np.nan)
        # (circular noise: east and north variances are equal; the east ones are used)
        prof_std[:n_act] = np.sqrt(np.maximum(sol.variance(profile_at)[:, 0], 0.0))
        if tail is not None:  # back-substitute the eliminated bins (for predictions)
            link, col0, y_eta = tail
            u_o[n_act:] = y_eta - col0 * np.conj(link) * u_o[n_act - 1]
        a = complex(sol.complex_cross[0])
        known = np.where((self._counts > 0) | self._prior_has, 1.0, np.nan)
        t_new = self._slots[-1][1]
        z = self._depth_at(t_new)
        positions = np.concatenate([x[n_c:n_c + 1], x[0:n_c:ns]])
        try:  # the types validate the values: an absurd estimate is an error, not clipped
            profile = CurrentProfile(time_s=t_new, depth_m=self.depth_nodes,
                                     velocity_east_m_s=u_o.real * known,
                                     velocity_north_m_s=u_o.imag * known,
                                     std_east_m_s=prof_std * known,
                                     std_north_m_s=prof_std * known,
                                     observation_count=self._counts.copy(), label="window")
            state = GliderState(
                time_s=t_new, east_m=p.real, north_m=p.imag,
                depth_m=0.0 if z is None else z,
                velocity_east_m_s=v.real, velocity_north_m_s=v.imag,
                covariance=0.5 * (cov + cov.T), position_anchored=self._anchored,
                datum_latitude_deg=self._datum.datum_latitude_deg if self._datum else math.nan,
                datum_longitude_deg=self._datum.datum_longitude_deg if self._datum else math.nan,
                attitude=self._attitude)
        except ValidationError as exc:
            raise EstimationError(f"the window estimate is not plausible ({exc}): check the "
                                  "inputs and noise settings") from exc
        self._cache_x = (u_o, a, p, v, b, t_new)
        self._cache = WindowEstimate(
            state=state, profile=profile, ttw_scale=abs(a),
            ttw_heading_offset_rad=-math.atan2(a.imag, a.real),  # model minus true (result.py)
            ttw_scale_std=float(math.sqrt(max(sol.cross_covariance[0, 0], 0.0))),
            innovation_stats=self._innov, n_states=len(order),
            window_time_s=np.array([t for _, t in self._slots]),
            window_east_m=positions.real.copy(), window_north_m=positions.imag.copy(),
            update_seconds=time.perf_counter() - started)
        return self._cache

    # --- internals ------------------------------------------------------------------------
    def _profile_tail(self):
        """(n_active, tail): the deep profile nodes below every informed one (no cell, no
        prior) are eliminated exactly before the dense solve, when they couple to the
        rest only through the first difference to the last active node -- the dense
        block then shrinks from J to n_active nodes (a shallow dive on a deep grid).
        tail = (link, first column of Lambda_TT^-1, Lambda_TT^-1 eta_T), or None."""
        nj, info = self._nj, self._info
        has = np.flatnonzero(self._prior_has)
        deepest = max(self._deepest_bin, int(has[-1]) if has.size else -1)
        n_act = max(deepest + 2, 2)
        if n_act >= nj - 1:
            return nj, None
        t = slice(n_act, nj)
        rows = info[t]
        block = rows[:, t]
        if (np.any(rows[:, :n_act - 1]) or np.any(rows[:, nj:])
                or np.any(np.triu(block, 2)) or np.any(block.imag)):
            return nj, None  # coupled to more than the link: solve it all
        m = nj - n_act
        ab = np.zeros((2, m))
        ab[0, 1:] = np.diagonal(block, 1).real
        ab[1] = np.diagonal(block).real
        rhs = np.zeros((m, 2), complex)
        rhs[0, 0] = 1.0
        rhs[:, 1] = self._eta[t]
        x = sla.solveh_banded(ab, rhs, check_finite=False)
        return n_act, (info[n_act - 1, n_act], x[:, 0], x[:, 1])

    def _reject(self, reason: Rejection, detail: str) -> AddOutcome:
        self.rejections[reason.value] += 1
        return AddOutcome(False, reason, detail)

    def _check_stream(self, stream: str, sample, kind: type,
                      epoch: bool = False) -> AddOutcome | None:
        """The rejection every add_* shares: `sample` not of `kind`, a repeated or earlier
        time in `stream`, or (for samples that make rows, `epoch`) a time before the
        newest state; None when the sample may be used.
        (AddOutcome is falsy when rejected: compare with None, not truthiness.)"""
        if not isinstance(sample, kind):
            return self._reject(Rejection.WRONG_TYPE, f"expected {kind.__name__}, got "
                                                      f"{type(sample).__name__}")
        t = sample.time_s
        last = self._last[stream]
        if last is not None and t == last:
            return self._reject(Rejection.DUPLICATE, f"{stream} time {t!r} repeats the last")
        if last is not None and t < last:
            return self._reject(Rejection.OUT_OF_ORDER, f"{stream} time {t!r} s is before "
                                                        f"the last one ({last!r} s)")
        if epoch and self._slots and t < self._slots[-1][1]:
            return self._reject(Rejection.OUT_OF_ORDER, f"time {t!r} s is before the newest "
                                                        f"state ({self._slots[-1][1]!r} s)")
        return None

    def _depth_sample_before(self, t: float) -> tuple[float, float] | None:
        for td, z in reversed(self._depths):
            if td < t:
                return td, z
        return None

    def _depth_before(self, t: float) -> float | None:
        before = self._depth_sample_before(t)
        return None if before is None else before[1]

    def _prune_depths(self, t: float) -> None:
        """Keep the depth samples from the last one before t on (t: the newest node)."""
        d = self._depths
        while len(d) > 1 and d[1][0] < t:
            d.popleft()

    def _depth_at(self, t: float) -> float | None:
        for td, z in reversed(self._depths):
            if td <= t:
                return z
        return None

    def _add_rows(self, block: RowBlock, structural: bool = False) -> None:
        """Lambda += H^H H, eta += H^H b for the whitened rows of `block` (state columns
        ns * slot + {0: p, 1: v, 2: b}, profile columns j, a at J). `structural`: the profile prior
        rows, which touch every node without carrying data."""
        cols = np.concatenate([self._np + block.s_col, block.p_col])
        rows = np.concatenate([block.s_row, block.p_row])
        vals = np.concatenate([block.s_val, block.p_val])
        if structural is False and block.p_col.size:
            # Deepest profile node any data row touches (see _profile_tail).
            bins = block.p_col[block.p_col < self._nj]
            if bins.size:
                self._deepest_bin = max(self._deepest_bin, int(bins.max()))
        uniq, local = np.unique(cols, return_inverse=True)
        h = np.zeros((block.n_rows, uniq.size), complex)
        np.add.at(h, (rows, local), vals)
        hh = h.conj().T
        self._info[np.ix_(uniq, uniq)] += hh @ h
        self._eta[uniq] += hh @ block.rhs
        self._cache = None

    def _start(self) -> None:
        """First node: the profile prior (pending or default) and the TTW-scale prior."""
        self._started = True
        t0 = self._slots[0][1]
        prior = prior_profile_moments(self.config, self.depth_nodes, self._pending_prior, t0)
        self._add_rows(profile_prior_rows(self.config, prior, with_scale=True),
                       structural=True)
        self._prior_has = prior.has
        self._pending_prior = None

    def _node_at(self, t: float, gps: bool = False) -> int:
        """Slot of the node at time t, creating filling nodes and the node as needed.
        Filling nodes, and the node of a GPS fix (`gps`), get the surface-drift row when
        the glider is at the surface, filling nodes under water the weak TTW-gap row
        (the rules of `solve_state_space`)."""
        last = self._slots[-1][1] if self._slots else None
        times = next_node_times(last, t, self.config.time_step_s)
        for n_new, tn in enumerate(times):
            if not self._free:
                self._marginalise_oldest()
            slot = self._free.pop()
            if self._slots:
                prev_slot, prev_t = self._slots[-1]
                self._slots.append((slot, tn))
                self._add_rows(process_rows([prev_slot], [slot], [tn - prev_t],
                                            self.config.acceleration_psd_m2_s3, self._ns,
                                            self._anomaly))
            else:
                self._slots.append((slot, tn))
                self._add_rows(first_node_rows(self.config, slot))
                if not self._started:
                    self._start()
            z = self._depth_before(tn)
            filler = n_new < len(times) - 1
            top = at_surface(z)
            if filler or (gps and top):
                sigma = self.config.surface_drift_noise_m_s if top \
                    else self.config.ttw_gap_std_m_s
                self._add_rows(surface_drift_rows([self._slots[-1][0]],
                                                  0.0 if z is None else z, self.depth_nodes,
                                                  sigma, self._ns))
            while len(self._slots) > self.config.max_window_states or (
                    len(self._slots) > 1 and tn - self._slots[0][1] > self.config.window_s):
                self._marginalise_oldest()
        self._prune_depths(self._slots[-1][1])
        return self._slots[-1][0]

    def _marginalise(self, out_idx: np.ndarray, keep_idx: np.ndarray) -> None:
        """Schur complement of the unknowns `out_idx` into `keep_idx` (all they couple to)."""
        info, eta = self._info, self._eta
        l_oo = info[np.ix_(out_idx, out_idx)]
        l_ko = info[np.ix_(keep_idx, out_idx)]
        try:
            c = np.linalg.cholesky(l_oo)
        except np.linalg.LinAlgError as exc:
            raise EstimationError("marginalisation of a window state failed: its "
                                  "information is not positive definite") from exc
        g = np.linalg.solve(c, l_ko.conj().T)                     # C^-1 L_ok
        ge = np.linalg.solve(c, eta[out_idx])
        info[np.ix_(keep_idx, keep_idx)] -= g.conj().T @ g
        eta[keep_idx] -= g.conj().T @ ge
        self._clear(out_idx)

    def _clear(self, idx) -> None:
        self._info[idx, :] = 0.0
        self._info[:, idx] = 0.0
        self._eta[idx] = 0.0
        self._cache = None

    def _marginalise_oldest(self) -> None:
        """The oldest state is coupled only to the next state and to [profile, a] (its
        rows involve one node or two consecutive ones): a rank-ns Schur update of that
        block, done on contiguous views (the profile block is [0, n_p))."""
        slot, _t = self._slots.popleft()
        self._free.append(slot)
        info, eta, n_p, ns = self._info, self._eta, self._np, self._ns
        o = slice(n_p + ns * slot, n_p + ns * slot + ns)
        try:
            c = np.linalg.cholesky(info[o, o])
        except np.linalg.LinAlgError as exc:
            raise EstimationError("marginalisation of a window state failed: its "
                                  "information is not positive definite") from exc
        g_p = np.linalg.solve(c, info[o, :n_p])                   # C^-1 L_op
        ge = np.linalg.solve(c, eta[o])
        info[:n_p, :n_p] -= g_p.conj().T @ g_p
        eta[:n_p] -= g_p.conj().T @ ge
        if self._slots:
            nxt = self._slots[0][0]
            n = slice(n_p + ns * nxt, n_p + ns * nxt + ns)
            g_n = np.linalg.solve(c, info[o, n])
            cross = g_p.conj().T @ g_n                            # (n_p, ns)
            info[:n_p, n] -= cross
            info[n, :n_p] -= cross.conj().T
            info[n, n] -= g_n.conj().T @ g_n
            eta[n] -= g_n.conj().T @ ge
        self._clear(o)

    def _replace_profile(self, profile: CurrentProfile, at_time_s: float) -> None:
        # Marginalising the profile couples every state that saw it with every other;
        # first marginalise the window down to its newest state so the chain stays a
        # chain (both steps exact; only the smoothed window track is given up).
        while len(self._slots) > 1:
            self._marginalise_oldest()
        prof = np.arange(self._nj)
        rest = np.array([self._nj] + [self._np + self._ns * s + c for s, _ in self._slots
                                      for c in range(self._ns)])
        self._marginalise(prof, rest)
        prior = prior_profile_moments(self.config, self.depth_nodes, profile, at_time_s)
        self._add_rows(profile_prior_rows(self.config, prior, with_scale=False),
                       structural=True)
        self._prior_has = prior.has
        self._counts[:] = 0
        # The newest state keeps (marginal) couplings to the old profile's nodes only
        # through a; the new profile nodes are touched by nothing but the prior yet.
        self._deepest_bin = -1

    def _prediction(self, t: float):
        """The last estimate propagated to t, used once: an innovation is only computed
        against an estimate made after the previous ensemble or fix (not a stale one)."""
        if self._cache_x is None:
            return None
        u_o, a, p, v, b, t0 = self._cache_x
        self._cache_x = None
        if self._anomaly is not None:
            b = b * math.exp(-(t - t0) / self._anomaly[1])  # the anomaly's expected decay
        return u_o, p + v * (t - t0), v, b

    def _innovate_adcp(self, t: float, z, ua) -> None:
        pred = self._prediction(t)
        if pred is None:
            return
        u_o, _p, v, b = pred
        i, w = grids.interpolation_weights(self.depth_nodes, z)
        r = ua - ((1 - w) * u_o[i] + w * u_o[i + 1] + b - v)
        rms = float(np.sqrt(np.mean(np.abs(r) ** 2) / 2.0))
        s = self._innov
        n = s.n_adcp + 1
        nsq = (rms / self.config.adcp_cell_noise_m_s) ** 2
        mean = nsq if s.n_adcp == 0 else \
            s.mean_adcp_normalised_sq + (nsq - s.mean_adcp_normalised_sq) / n
        self._innov = InnovationStats(n, rms, mean, s.n_gps, s.last_gps_innovation_m)

    def _innovate_gps(self, t: float, position: complex) -> None:
        pred = self._prediction(t)
        if pred is None:
            return
        s = self._innov
        self._innov = InnovationStats(s.n_adcp, s.last_adcp_rms_m_s, s.mean_adcp_normalised_sq,
                                      s.n_gps + 1, float(abs(position - pred[1])))
