"""Sliding-window (fixed-lag) estimator: the state-space model, run causally.

The model -- unknowns, rows, priors and noise levels -- is exactly that of
`state_space_model` (read its docstring), which the batch `statespace` solves too; the
row builders are the same functions, so the window and the batch solve one problem.
docs/method.md section 6 is the reference: the fixed-size information form [profile, a
(, w) | window states], exact Schur marginalisation of the oldest state, `estimate()`
with the batch's solver (equal to the batch on the same data), priors and hand-over
between dives (`set_prior_profile`, `hand_over`, `reset_dive`), the surface layer,
`move_datum`, position anchoring (the first accepted fix, unless `set_datum`).

Input checks (never an exception): every `add_*` returns an `AddOutcome` with a
`Rejection` reason when the sample is not used (wrong type, out of order, duplicate time,
no valid cell, all cells below the depth grid, TTW before any depth, and the shared
plausibility rules of `glider_adcp_nav.input_checks`); `rejections` counts them.
Samples within `grids.CLOSE_STAMP_S` after the newest node share it (as in the batch).
A sample whose rows make a marginalisation fail, or a failed `estimate()`, rolls the
window back to the state of the last good estimate (`rollbacks`). A gap between epochs
longer than `max_gap_s` (or fixes overruling the datum) restarts the state from the
current profile as a prior (`restarts`). `state_arrays()` / `from_state_arrays()` give
the whole state as plain arrays (checkpoints). No clock (times are the samples' own),
no logging, no ROS types. Settings and result types: `window_types`.
"""

from __future__ import annotations

import itertools
import math
import time
from collections import Counter, deque

import numpy as np

from ..errors import EstimationError, ValidationError
from ..geodesy import LocalTangentPlane
from ..input_checks import (
    InputGate,
    Rejection,
    SurfacingPrediction,
    Verdict,
    check_handover_scalars,
    check_prior,
    fix_std_m,
)
from ..types import (
    AdcpEnsemble,
    Attitude,
    CurrentProfile,
    DepthSample,
    GliderState,
    GpsFix,
    TtwSample,
)
from . import forecast, grids, information_form, window_state
from .least_squares import NormalEquations, solve_normal_equations
from .state_space_model import (
    RowBlock,
    adcp_bin_counts,
    adcp_rows,
    anomaly_process,
    at_surface,
    first_node_rows,
    gps_rows,
    next_node_times,
    prior_profile_moments,
    process_rows,
    profile_depth_nodes,
    profile_prior_rows,
    profile_unknowns,
    scalar_prior_rows,
    state_size,
    surface_drift_rows,
    ttw_rows,
)
from .window_types import AddOutcome, InnovationStats, SlidingWindowConfig, WindowEstimate

__all__ = ["AddOutcome", "Rejection", "SlidingWindowConfig", "SlidingWindowEstimator",
           "WindowEstimate"]

#: Depth samples remembered for "the last depth before t" (bounded memory). Samples
#: older than the one before the newest node are pruned, so this only binds when more
#: than this many depth samples arrive between two epochs.
_DEPTH_HISTORY = 4096
#: Accepted fix times remembered (a prior must be stamped at one) and accepted priors
#: (the recent post-dive history a new prior must agree with).
_FIX_HISTORY = 64
_PRIOR_HISTORY = 3
_ACCEPTED = AddOutcome(True)


class SlidingWindowEstimator:
    """The causal state-space estimator (module docstring)."""

    #: Attributes that are configuration, grids or caches, not state (neither rolled
    #: back nor checkpointed); every other attribute is (window_state.snapshot).
    _CONSTANT = frozenset({"config", "depth_nodes", "_nj", "_np", "_n_slots", "_ns",
                           "_anomaly", "rejections", "rollbacks", "restarts", "_last_good",
                           "_since_good", "_tail", "_snapshot_tail"})

    def __init__(self, config: SlidingWindowConfig | None = None):
        config = SlidingWindowConfig() if config is None else config
        if not isinstance(config, SlidingWindowConfig):
            raise ValidationError("config", "expected a SlidingWindowConfig, got "
                                            f"{type(config).__name__}")
        self.config = config
        self.depth_nodes = profile_depth_nodes(config)
        self._nj = self.depth_nodes.size
        self._np = profile_unknowns(config, self._nj)  # profile, a [, w]
        self._layer = self._np > self._nj + 1
        self._n_slots = config.max_window_states + 1
        self._ns = state_size(config)                # [p, v] or [p, v, b] per node
        self._anomaly = anomaly_process(config)
        n = self._np + self._ns * self._n_slots
        self._info = np.zeros((n, n), complex)
        self._eta = np.zeros(n, complex)
        self._tail = information_form.KeptTail(self._nj)  # the deep nodes: _profile_tail
        self._snapshot_tail = None  # the kept tail's value at the last good snapshot
        self.rejections: Counter = Counter()
        # "sample" / "estimate": what failed; "samples_lost": accepted samples given up
        self.rollbacks: Counter = Counter()
        self.restarts: Counter = Counter()           # by why: "gap", "reanchor"
        self._datum: LocalTangentPlane | None = None
        self._datum_fixed = False
        self._gate = InputGate(config, config.gps_position_std_m)
        self._last_good: dict | None = None          # at the last good estimate
        self._since_good = 0                         # samples accepted since then
        self.reset()

    # --- public API ---------------------------------------------------------------------
    def reset(self) -> None:
        """Forget everything except the configuration (and a datum set by `set_datum`)."""
        self._clear_state()
        self._levels = forecast.LevelHistory()     # the hand-overs' (kept by a restart)
        self.last_forecast: forecast.LevelForecast | None = None
        self._gate.reset()
        self._last_good = None

    def _clear_state(self) -> None:
        """The estimation state from scratch (the input gate's order is kept)."""
        self._info[:] = 0.0
        self._eta[:] = 0.0
        self._tail.drop()
        self._slots: deque[tuple[int, float]] = deque()
        self._free = list(range(self._n_slots - 1, -1, -1))
        self._started = False
        self._pending_prior: CurrentProfile | None = None
        self._pending_scalars: dict = {}
        self._pending_level_var: float | None = None
        self._prior_has = np.zeros(self._nj, bool)
        self._counts = np.zeros(self._nj, np.int64)
        self._deepest_bin = -1
        self._depths: deque[tuple[float, float]] = deque(maxlen=_DEPTH_HISTORY)
        self._fix_times: deque[float] = deque(maxlen=_FIX_HISTORY)
        self._priors: deque[CurrentProfile] = deque(maxlen=_PRIOR_HISTORY)
        self._attitude: Attitude | None = None
        self._anchored = False
        self._cache: WindowEstimate | None = None
        self._cache_x = None                         # (profile complex, a, p, v, b, t)
        self._innov = InnovationStats()
        if not self._datum_fixed:
            self._datum = None

    def set_datum(self, latitude_deg: float, longitude_deg: float) -> None:
        """Fix the east/north origin (before any GPS fix is added). Fixes farther than
        max_datum_distance_m from it are then rejected (`far_from_datum`)."""
        if self._anchored:
            raise EstimationError("the datum cannot change after GPS fixes were used")
        self._datum = LocalTangentPlane(float(latitude_deg), float(longitude_deg))
        self._datum_fixed = True
        self._gate.datum = (float(latitude_deg), float(longitude_deg))

    @property
    def levels(self) -> forecast.LevelHistory:
        """The hand-overs' profiles the across-dive level model holds."""
        return self._levels

    @property
    def n_states(self) -> int:
        return len(self._slots)

    @property
    def position_anchored(self) -> bool:
        return self._anchored

    @property
    def newest_time_s(self) -> float | None:
        """Time of the newest node (None before any)."""
        return self._slots[-1][1] if self._slots else None

    def add_depth(self, sample: DepthSample) -> AddOutcome:
        verdict = self._check_stream("depths", sample, DepthSample)
        if verdict is not None:
            return verdict
        self._depths.append((sample.time_s, sample.depth_m))
        self._gate.accept("depths", sample)
        self._since_good += 1
        return _ACCEPTED

    def add_attitude(self, sample: Attitude) -> AddOutcome:
        """Attitude is not used by the model (ADCP and TTW come in ENU); the latest one is
        reported with the state."""
        verdict = self._check_stream("attitudes", sample, Attitude)
        if verdict is not None:
            return verdict
        self._attitude = sample
        self._gate.accept("attitudes", sample)
        self._since_good += 1
        return _ACCEPTED

    def add_ttw(self, sample: TtwSample) -> AddOutcome:
        verdict = self._check_stream("ttw", sample, TtwSample, epoch=True)
        if verdict is not None:
            return verdict
        z = self._depth_at(sample.time_s)
        if z is None:
            return self._reject(Rejection.NO_DEPTH_YET, "no depth sample at or before it")

        def rows():
            slot = self._node_at(sample.time_s)
            self._add_rows(ttw_rows(slot, z, complex(sample.velocity_east_m_s,
                                                     sample.velocity_north_m_s),
                                    self.depth_nodes, self.config.ttw_model_error_m_s,
                                    self._ns, self._layer))
        return self._apply("ttw", sample, rows)

    def add_ensemble(self, ensemble: AdcpEnsemble) -> AddOutcome:
        verdict = self._check_stream("ensembles", ensemble, AdcpEnsemble, epoch=True)
        if verdict is not None:
            return verdict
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

        def rows():
            self._innovate_adcp(ensemble.time_s, z, ua)
            slot = self._node_at(ensemble.time_s)
            self._add_rows(adcp_rows(np.full(z.size, slot), z, ua, self.depth_nodes,
                                     self.config.adcp_cell_noise_m_s, self._ns))
            self._counts += adcp_bin_counts(self.depth_nodes, z)
        outcome = self._apply("ensembles", ensemble, rows)
        return AddOutcome(True, cells_dropped=dropped) if outcome else outcome

    def add_gps_fix(self, fix: GpsFix) -> AddOutcome:
        if not isinstance(fix, GpsFix):
            return self._check_stream("gps_fixes", fix, GpsFix)
        if self._slots and fix.time_s < self._slots[-1][1]:
            return self._check_stream("gps_fixes", fix, GpsFix, epoch=True)
        verdict = self._gate.check("gps_fixes", fix)
        if verdict.reason is not None:
            return self._reject(verdict.reason, verdict.detail)
        if verdict.reanchor:
            # The fixes that followed overrule the datum / reference fix: the positions
            # so far hang on a wrong fix, so start them again from this one.
            self._restart("reanchor", drop_datum=True)
        sigma = fix_std_m(fix, self.config.gps_position_std_m)
        plane = self._datum or LocalTangentPlane(fix.latitude_deg, fix.longitude_deg)
        east, north = plane.to_enu(fix.latitude_deg, fix.longitude_deg)
        position = complex(float(east), float(north))

        def rows():
            self._datum = plane
            self._innovate_gps(fix.time_s, position)
            slot = self._node_at(fix.time_s, gps=True)
            self._add_rows(gps_rows([slot], position, sigma, self._ns))
            self._anchored = True
            self._fix_times.append(fix.time_s)
        return self._apply("gps_fixes", fix, rows, verdict)

    def check_prior_profile(self, profile: CurrentProfile) -> Verdict:
        """`input_checks.check_prior` of `profile` against this window: stamped at one of
        its accepted fixes, agreeing with the recent accepted priors (else with the
        window's own profile)."""
        if not isinstance(profile, CurrentProfile):
            return Verdict(Rejection.WRONG_TYPE, f"expected a CurrentProfile, got "
                                                 f"{type(profile).__name__}")
        refs = list(self._priors)
        if not refs and self._slots:
            try:
                refs = [self.estimate().profile]
            except EstimationError:
                refs = []
        return check_prior(self.config, profile, self._fix_times, refs)

    def set_prior_profile(self, profile: CurrentProfile, time_s: float | None = None) -> None:
        """Start the profile from `profile` (e.g. the previous dive's post-dive profile).

        The window is first marginalised down to its newest state, then the current
        profile unknowns are marginalised out (both exactly) and replaced; the TTW scale
        and the newest state keep what they know. The prior's variance is inflated to
        `time_s` (default: the newest node; before any data: the first node to come).
        Unchecked: a node taking priors from the graph calls `check_prior_profile` first.
        Raises EstimationError (the window rolled back) if the replacement fails."""
        if not isinstance(profile, CurrentProfile):
            raise ValidationError("profile", "expected a CurrentProfile, got "
                                             f"{type(profile).__name__}")
        self._priors.append(profile)
        self.last_forecast = None   # a plain prior: its level's change is reported again
        if not self._started:
            self._pending_prior = profile
            self._pending_level_var = None
            return
        at = self._slots[-1][1] if time_s is None else float(time_s)
        self._guarded(lambda: self._replace_profile(profile, at))

    def hand_over(self, handover) -> None:
        """Start the next dive from a post-dive `prior.Handover`: its profile, and its
        TTW scale and surface layer where it has them (each std inflated in quadrature
        by the dive-to-dive change settings), replacing what the window knew of them
        (exactly, as `set_prior_profile`; a short dive's has no scale)."""
        cfg = self.config
        scalars = {}
        if handover.ttw_scale is not None:
            scalars[self._nj] = (handover.ttw_scale,
                                 math.hypot(handover.ttw_scale_std, cfg.ttw_scale_change_std))
        if self._layer and handover.surface_layer is not None:
            scalars[self._nj + 1] = (handover.surface_layer, math.hypot(
                handover.surface_layer_std_m_s, cfg.surface_layer_change_m_s))
        if not isinstance(handover.profile, CurrentProfile) \
                or self._levels.older_than_newest(handover.profile):
            raise ValidationError("handover.profile", "expected a CurrentProfile no older "
                                                      "than the last hand-over")
        # A forecast_model's level for the next dive (its variance then in the prior).
        self._levels = self._levels.with_profile(handover.profile)
        f = self.last_forecast = self._levels.forecast(cfg.forecast_settings())
        profile = handover.profile if f is None else \
            forecast.shifted_profile(handover.profile, f.level - f.newest_level)
        level_var = None if f is None else f.variance_m2_s2
        self._priors.append(profile)
        if not self._started:
            self._pending_prior = profile
            self._pending_scalars = scalars
            self._pending_level_var = level_var
            return
        self._guarded(lambda: self._replace_profile(profile, self._slots[-1][1], scalars,
                                                    level_var))

    def check_handover(self, handover) -> Verdict:
        """`check_prior_profile` of the hand-over's profile, then
        `input_checks.check_handover_scalars` of its scalars (a node taking hand-overs
        from the graph calls this before `hand_over`)."""
        verdict = self.check_prior_profile(handover.profile)
        if verdict.reason is not None:
            return verdict
        if self._levels.older_than_newest(handover.profile):
            return Verdict(Rejection.PRIOR_TIME_UNMATCHED, f"prior at "
                           f"{handover.profile.time_s:.1f} s is older than the last hand-over")
        return check_handover_scalars(self.config, handover.scalars)

    def move_datum(self, latitude_deg: float, longitude_deg: float) -> None:
        """Re-anchor the map frame at (latitude_deg, longitude_deg), e.g. each dive's
        surfacing fix, so positions stay within a dive of the datum where the tangent
        plane is exact to well under a metre (docs/method.md §6, "Datum"). Every state
        position shifts by the new origin's offset: the information matrix is
        unchanged and eta -= Lambda x_shift (an exact translation of the Gaussian).
        Before a fix anchored the position the datum is only replaced (the placeholder
        position prior stays centred on it)."""
        new = LocalTangentPlane(float(latitude_deg), float(longitude_deg))
        if self._gate.datum is not None:
            # The datum a far-away fix is judged against moves with the map frame: a
            # season's mission travels far beyond max_datum_distance_m of its start.
            self._gate.datum = (new.datum_latitude_deg, new.datum_longitude_deg)
        if self._datum is None or not self._anchored:
            self._datum = new
            return
        east, north = self._datum.to_enu(new.datum_latitude_deg, new.datum_longitude_deg)
        offset = complex(float(east), float(north))
        shift = np.zeros(self._eta.size, complex)
        for slot, _t in self._slots:
            shift[self._np + self._ns * slot] = offset
        self._eta -= self._info @ shift
        self._tail.drop()
        self._datum = new
        self._cache = None
        self._cache_x = None

    def reset_dive(self) -> None:
        """Start a new dive's profile from the window's current profile (as a prior,
        inflated with time like any prior). States and TTW scale carry on."""
        if not self._started:
            return
        prior, self.last_forecast = self._profile_as_prior(), None
        self._guarded(lambda: self._replace_profile(prior, self._slots[-1][1]))

    def _profile_as_prior(self) -> CurrentProfile:
        current = self.estimate().profile
        return CurrentProfile(time_s=current.time_s, depth_m=current.depth_m,
                              velocity_east_m_s=current.velocity_east_m_s,
                              velocity_north_m_s=current.velocity_north_m_s,
                              std_east_m_s=current.std_east_m_s,
                              std_north_m_s=current.std_north_m_s,
                              observation_count=current.observation_count, label="prior")

    # --- state as values ----------------------------------------------------------------
    def state_arrays(self) -> dict[str, np.ndarray]:
        """The whole state (information matrix and vector, node times and slots, prior,
        input-gate state, counters) as plain arrays, for a checkpoint
        (`window_state.checkpoint`); `from_state_arrays` rebuilds the estimator."""
        return window_state.checkpoint(
            self, self._CONSTANT - {"rejections", "rollbacks", "restarts"}, self.config)

    @classmethod
    def from_state_arrays(cls, arrays, config: SlidingWindowConfig | None = None):
        """The estimator `state_arrays` saved (`window_state.from_checkpoint`: `config`,
        default the saved one, must equal it; DataFileError on a foreign state)."""
        est = window_state.from_checkpoint(cls, arrays, SlidingWindowConfig, cls._CONSTANT,
                                           config)
        est._gate.config, est._last_good = est.config, None
        return est

    def estimate(self) -> WindowEstimate:
        """The newest state, the profile, the TTW scale (solved if anything changed).

        If the solve fails the window rolls back to the state of the last good estimate
        (the samples since are given up, counted in `rollbacks["estimate"]`) and
        EstimationError is raised; the next samples build on that state."""
        if self._cache is not None:
            return self._cache
        if not self._slots:
            raise EstimationError("no estimate yet: no ADCP ensemble, TTW sample or GPS fix "
                                  "has been accepted")
        try:
            estimate = self._solve()
        except (EstimationError, np.linalg.LinAlgError) as exc:
            when = self._roll_back("estimate")
            raise EstimationError(f"the window solve failed ({exc}); {when}") from exc
        # While the same cached tail stands, no change has reached its rows and columns
        # since the last snapshot (KeptTail.touch): they need no copy (two thirds of the
        # information on a shallow dive).
        kept = self._tail.value
        same_tail = kept is not None and kept is self._snapshot_tail
        self._last_good = window_state.snapshot(
            self, self._CONSTANT, self._last_good,
            unchanged={"_info": slice(kept[0], self._nj)} if same_tail else None)
        self._snapshot_tail, self._since_good = kept, 0
        return estimate

    def predict(self, time_s: float) -> WindowEstimate:
        """The estimate at `time_s` (after the newest node) with no data since: the
        window's own model carried there -- filling nodes with the surface-drift row
        while the glider is at the surface (it drifts with u_o(0) + w, no TTW), the weak
        TTW-gap row under water -- solved, then the window put back as it was. At a
        surfacing this is the onboard position before the fix (the newest state's
        velocity still holds the flight model's last TTW, which stops at the surface;
        docs/method.md §6, "Missions"). Raises EstimationError as `estimate`."""
        time_s = float(time_s)
        if not self._slots or time_s <= self._slots[-1][1] \
                or time_s - self._slots[-1][1] > self.config.max_gap_s:
            return self.estimate()
        self.estimate()  # the last good state is the one to return to
        saved = window_state.snapshot(self, self._CONSTANT)
        try:
            self._node_at(time_s, gps=True)
            return self._solve()
        except np.linalg.LinAlgError as exc:
            raise EstimationError(f"the window prediction failed ({exc})") from exc
        finally:
            window_state.restore(self, saved)
            self._tail.drop()

    def _roll_back(self, what: str) -> str:
        """Back to the last good estimate's state (or, before one, a clean state), counted."""
        self.rollbacks[what] += 1
        self.rollbacks["samples_lost"] += self._since_good
        self._since_good = 0
        if self._last_good is not None:
            window_state.restore(self, self._last_good)
            self._tail.drop()
            return f"rolled back to {self._slots[-1][1]:.3f} s"
        self._clear_state()
        return "restarted"

    def _solve(self) -> WindowEstimate:
        started = time.perf_counter()
        order = np.fromiter((s for s, _ in self._slots), np.int64, len(self._slots))
        ns = self._ns
        nj = self._nj
        info, eta = self._info, self._eta
        n_act, tail = self._profile_tail()
        state_idx = self._np + ns * order[:, None] + np.arange(ns)   # (node, component)
        # [oldest state, active profile nodes, w]; a (column nj) is the cross unknown.
        dense_idx = np.concatenate([state_idx[0], np.arange(n_act),
                                    np.arange(nj + 1, self._np)])
        chain_idx = state_idx[1:].ravel()
        n_c = chain_idx.size
        # The states form one block-tridiagonal chain by construction (process rows tie
        # consecutive nodes; a marginalised state fills in only the next one).
        normal = NormalEquations.from_complex_information(info, eta, chain_idx, dense_idx,
                                                          [nj], chain_bandwidth=2 * ns - 1,
                                                          connected_chain=True)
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
        t_new = self._slots[-1][1]
        cov = cov + self._unestimated_level_covariance(t_new)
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
            update_seconds=time.perf_counter() - started, ttw_scale_complex=a,
            surface_layer_m_s=complex(x[n_c + ns + n_act]) if self._layer else None)
        return self._cache

    # --- internals ------------------------------------------------------------------------
    def _unestimated_level_covariance(self, t: float):
        """What the level's change since the last hand-over adds to the reported
        covariance of the state at t (a consider term: the estimate does not move;
        `forecast.walk_rate_in_effect`); 0 before a fix anchored the position."""
        rate = forecast.walk_rate_in_effect(self._levels, self.last_forecast, self.config)
        if not (rate > 0 and self._anchored and self._fix_times):
            return 0.0
        t_fix, level_s = self._fix_times[-1], self._levels.profiles[-1].time_s
        return forecast.unestimated_level_covariance(rate, t_fix - level_s, t - t_fix)

    def _profile_tail(self):
        """(n_active, tail): the deep profile nodes below every informed one (no cell, no
        prior) are eliminated exactly before the dense solve, when they couple to the
        rest only through the first difference to the last active node -- the dense
        block then shrinks from J to n_active nodes (a shallow dive on a deep grid).
        tail = (link, first column of Lambda_TT^-1, Lambda_TT^-1 eta_T), or None."""
        nj = self._nj
        has = np.flatnonzero(self._prior_has)
        deepest = max(self._deepest_bin, int(has[-1]) if has.size else -1)
        n_act = max(deepest + 2, 2)
        if n_act >= nj - 1:
            return nj, None
        kept = self._tail.get(self._info, self._eta, n_act)
        return (nj, None) if kept is None else kept

    def _reject(self, reason: Rejection, detail: str) -> AddOutcome:
        self.rejections[reason.value] += 1
        return AddOutcome(False, reason, detail)

    def _check_stream(self, stream: str, sample, kind: type,
                      epoch: bool = False) -> AddOutcome | None:
        """The rejection every add_* shares: `sample` not of `kind`, a time before the
        newest state (samples that make rows, `epoch`), and the shared rules of
        `InputGate` (order, duplicates, plausibility); None when the sample may be used.
        (AddOutcome is falsy when rejected: compare with None, not truthiness.)"""
        if not isinstance(sample, kind):
            return self._reject(Rejection.WRONG_TYPE, f"expected {kind.__name__}, got "
                                                      f"{type(sample).__name__}")
        t = sample.time_s
        if epoch and self._slots and t < self._slots[-1][1]:
            return self._reject(Rejection.OUT_OF_ORDER, f"time {t!r} s is before the newest "
                                                        f"state ({self._slots[-1][1]!r} s)")
        verdict = self._gate.check(stream, sample)
        if verdict.reason is not None:
            return self._reject(verdict.reason, verdict.detail)
        return None

    def _apply(self, stream: str, sample, rows, verdict: Verdict | None = None) -> AddOutcome:
        """Run `rows()` (the sample's node and rows); if that fails numerically, roll back
        (`_guarded`) and reject the sample (`solve_failed`)."""
        try:
            self._guarded(rows)
        except EstimationError as exc:
            return self._reject(Rejection.SOLVE_FAILED, str(exc))
        self._gate.accept(stream, sample, verdict or Verdict())
        self._since_good += 1
        return _ACCEPTED

    def _guarded(self, change) -> None:
        """Run `change()`; on a numerical failure roll back to the last good estimate
        (`rollbacks["sample"]`) and raise EstimationError."""
        try:
            change()
        except (EstimationError, np.linalg.LinAlgError) as exc:
            when = self._roll_back("sample")
            raise EstimationError(f"window update failed ({exc}); {when}") from exc

    def _restart(self, why: str, drop_datum: bool = False) -> None:
        """Start the state again (counted in `restarts[why]`): the profile so far becomes
        the prior (inflated with the time to the next node), positions start unanchored;
        the datum is kept unless `drop_datum` (and it was not set by `set_datum`)."""
        try:
            prior = self._profile_as_prior() if self._slots else self._pending_prior
        except EstimationError:
            prior = None
        datum = self._datum
        self._clear_state()
        if not drop_datum and datum is not None:
            self._datum = datum
        self._pending_prior = prior
        self._last_good = None
        self.restarts[why] += 1

    def _depth_before(self, t: float) -> float | None:
        """The depth (m) of the newest depth sample before t (None: none)."""
        return next((z for td, z in reversed(self._depths) if td < t), None)

    def _prune_depths(self, t: float) -> None:
        """Keep the depth samples from the last one before t on (t: the newest node)."""
        d = self._depths
        while len(d) > 1 and d[1][0] < t:
            d.popleft()

    def _depth_at(self, t: float) -> float | None:
        """The depth (m) of the newest depth sample at or before t (None: none)."""
        return next((z for td, z in reversed(self._depths) if td <= t), None)

    def _add_rows(self, block: RowBlock, structural: bool = False) -> None:
        """Add the whitened rows of `block` (state columns ns * slot + {0: p, 1: v, 2: b},
        profile columns j, a at J). `structural`: the profile prior rows, which touch
        every node without carrying data."""
        if structural is False and block.p_col.size:
            # Deepest profile node any data row touches (see _profile_tail).
            bins = block.p_col[block.p_col < self._nj]
            if bins.size:
                self._deepest_bin = max(self._deepest_bin, int(bins.max()))
        self._tail.touch(information_form.add_rows(self._info, self._eta, block, self._np))
        self._cache = None

    def _start(self) -> None:
        """First node: the profile prior (pending or default) and the TTW-scale prior."""
        self._started = True
        t0 = self._slots[0][1]
        prior = prior_profile_moments(self.config, self.depth_nodes, self._pending_prior, t0,
                                      self._pending_level_var)
        self._add_rows(profile_prior_rows(self.config, prior, with_scale=False),
                       structural=True)
        scalars = {self._nj: (1.0, self.config.ttw_scale_prior_std)}
        if self._layer:
            scalars[self._nj + 1] = (0.0, self.config.surface_layer_std_m_s)
        scalars.update(self._pending_scalars)
        for column, (mean, std) in sorted(scalars.items()):
            self._add_rows(scalar_prior_rows(column, mean, std), structural=True)
        self._prior_has = prior.has
        self._pending_prior = None
        self._pending_scalars = {}
        self._pending_level_var = None

    def _node_at(self, t: float, gps: bool = False) -> int:
        """Slot of the node at time t, creating filling nodes and the node as needed.
        Filling nodes, and the node of a GPS fix (`gps`), get the surface-drift row when
        the glider is at the surface, filling nodes under water the weak TTW-gap row
        (the rules of `solve_state_space`)."""
        last = self._slots[-1][1] if self._slots else None
        if last is not None and t - last > self.config.max_gap_s:
            self._restart("gap")   # bounds the filling nodes (max_gap_s / time_step_s)
            last = None
        if grids.merged_node_time(last, t) == last:
            return self._slots[-1][0]   # a close stamp shares the newest node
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
                                                  sigma, self._ns, top and self._layer))
            while len(self._slots) > self.config.max_window_states or (
                    len(self._slots) > 1 and tn - self._slots[0][1] > self.config.window_s):
                self._marginalise_oldest()
        self._prune_depths(self._slots[-1][1])
        return self._slots[-1][0]

    def _marginalise(self, out_idx: np.ndarray, keep_idx: np.ndarray) -> None:
        self._tail.touch(information_form.marginalise(self._info, self._eta, out_idx, keep_idx))
        self._cache = None

    def _marginalise_oldest(self) -> None:
        """Marginalise the oldest state (`information_form.marginalise_oldest_state`) and
        release its slot; a failure leaves the window as it was."""
        n_p, ns = self._np, self._ns
        state = [slice(n_p + ns * slot, n_p + ns * slot + ns) for slot, _ in
                 itertools.islice(self._slots, 2)]
        self._tail.touch(information_form.marginalise_oldest_state(
            self._info, self._eta, state[0], state[1] if len(state) > 1 else None, n_p))
        self._free.append(self._slots.popleft()[0])
        self._cache = None

    def _replace_profile(self, profile: CurrentProfile, at_time_s: float,
                         scalars: dict | None = None, level_var: float | None = None) -> None:
        """Replace the profile (and the dense unknowns in `scalars`, {column: (mean,
        std)}) by a new prior; `level_var`: its depth-coherent variance (a forecast's)
        instead of the age inflation."""
        # Marginalising the profile couples every state that saw it with every other;
        # first marginalise the window down to its newest state so the chain stays a
        # chain (both steps exact; only the smoothed window track is given up).
        while len(self._slots) > 1:
            self._marginalise_oldest()
        scalars = scalars or {}
        out = np.array(list(range(self._nj)) + sorted(scalars))
        rest = np.array([c for c in range(self._nj, self._np) if c not in scalars]
                        + [self._np + self._ns * s + c for s, _ in self._slots
                           for c in range(self._ns)])
        self._marginalise(out, rest)
        if self._nj in scalars:
            self._tail.touch(information_form.keep_circular(self._info, self._eta, rest))
        prior = prior_profile_moments(self.config, self.depth_nodes, profile, at_time_s,
                                      level_var)
        self._add_rows(profile_prior_rows(self.config, prior, with_scale=False),
                       structural=True)
        for column, (mean, std) in sorted(scalars.items()):
            self._add_rows(scalar_prior_rows(column, mean, std), structural=True)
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
        self._innov = self._innov.with_ensemble(rms, self.config.adcp_cell_noise_m_s)

    def _innovate_gps(self, t: float, position: complex) -> None:
        pred = self._prediction(t)
        if pred is None:
            return
        self._innov = self._innov.with_fix(float(abs(position - pred[1])))


# What a checkpoint of the window may hold besides the package's types (state_arrays).
window_state.register(InputGate, SurfacingPrediction, InnovationStats, forecast.LevelHistory,
                      forecast.DiveProfile, forecast.LevelForecast)

