"""Plausibility checks on input samples, shared by the sliding window and the post-dive node.

One implementation of every rule that decides whether a well-formed sample may steer an
estimate (docs/reliability.md): per-stream time order, implausible TTW speed,
depth spikes (implausible vertical speed), GPS fixes taken under water, implausible GPS
jumps, surfacing fixes far from the dead-reckoned prediction, stamps ahead of the
receiving node's clock, and the sanity of a prior profile against the recent post-dive
history. `InputGate` holds the little state the rules need
(last time per stream, last accepted depth and fix) and never raises on a sample: it
returns a `Rejection` reason and a readable detail, which callers count.

The datum rule: the first fix is only provisionally right. A run of fixes rejected as
jumps that agree with each other and outnumber the fixes that agreed with the reference
means the reference was wrong (a 0 N 0 E fix from a stray publisher): the gate then
reports a re-anchor, and the caller restarts its position state from the new fix.

The surfacing rule (`SurfacingPrediction`): the first fix after a dive is compared with
the pre-dive fix + the flight model's TTW displacement + the previous dive's
dive-averaged current (DAC) x the dive's duration, the basestation's own dead
reckoning; both nodes see the same samples, so both reach the same verdict.
No clock, no logging, no ROS types.
"""

from __future__ import annotations

import cmath
import enum
import math
from dataclasses import dataclass

import numpy as np

from .config import ConfigBase, setting
from .dive import SUBMERGED_DEPTH_M
from .estimators.mission import END_OF_DIVE_DEPTH_M
from .estimators.state_space_model import gps_usable  # the batch's rule: one implementation
from .geodesy import LocalTangentPlane
from .types import CurrentProfile, DepthSample, GpsFix, TtwSample


class Rejection(str, enum.Enum):
    """Why a sample was not used (the nodes count these in diagnostics)."""

    WRONG_TYPE = "wrong_type"
    OUT_OF_ORDER = "out_of_order"
    DUPLICATE = "duplicate"
    FUTURE = "future"
    NO_VALID_CELLS = "no_valid_cells"
    BELOW_DEPTH_GRID = "below_depth_grid"
    NO_DEPTH_YET = "no_depth_yet"
    IMPLAUSIBLE_SPEED = "implausible_speed"
    IMPLAUSIBLE_DEPTH_RATE = "implausible_depth_rate"
    GPS_WHILE_SUBMERGED = "gps_while_submerged"
    IMPLAUSIBLE_GPS_JUMP = "implausible_gps_jump"
    FAR_FROM_DATUM = "far_from_datum"
    FIX_DISAGREES_WITH_PREDICTION = "fix_disagrees_with_prediction"
    SOLVE_FAILED = "solve_failed"
    PRIOR_TIME_UNMATCHED = "prior_time_unmatched"
    PRIOR_DISAGREES = "prior_disagrees"
    HANDOVER_IMPLAUSIBLE = "handover_implausible"


@dataclass(frozen=True)
class InputCheckConfig(ConfigBase):
    """The plausibility limits (one copy of each default: `SlidingWindowConfig` derives
    from this, the post-dive node declares it under ``checks.``)."""

    max_ttw_speed_m_s: float = setting(
        2.0, "TTW samples faster than this are rejected as implausible", "m/s")
    max_vertical_speed_m_s: float = setting(
        2.0, "depth samples implying a faster vertical speed are rejected", "m/s")
    max_gps_speed_m_s: float = setting(
        5.0, "GPS fixes implying a faster drift from the previous fix (beyond 3 sigma of "
             "both fixes) are rejected", "m/s")
    max_datum_distance_m: float = setting(
        200e3, "fixes farther than this from a datum set by parameter are rejected (a "
               "wrong datum, or a fix from elsewhere); the local tangent plane is only "
               "accurate to ~1e-4 relative within a few hundred km", "m")
    max_prior_disagreement_m_s: float = setting(
        0.25, "a prior profile whose depth-mean current differs from the recent "
              "post-dive history (the last accepted priors, else the window's own "
              "estimate) by more than this, beyond 3 sigma of both, is rejected", "m/s")
    prior_time_tolerance_s: float = setting(
        5.0, "a prior profile must be stamped within this of a GPS fix the estimator "
             "accepted (the post-dive node stamps it with the surfacing fix)", "s")
    max_handover_ttw_scale_ratio: float = setting(
        3.0, "a hand-over whose TTW scale |a| is outside [1/this, this] (a flight model "
             "this many times off in speed; real Seaglider dives reach ~1.6) is rejected "
             "with its profile")
    max_handover_ttw_heading_deg: float = setting(
        45.0, "a hand-over whose TTW scale turns the flight model's direction by more "
              "than this (|arg a|) is rejected with its profile", "deg")
    max_handover_surface_layer_m_s: float = setting(
        1.0, "a hand-over whose surface-layer velocity w (surface drift minus the "
             "submerged current) is faster than this is rejected with its profile", "m/s")
    surfacing_current_change_m_s: float = setting(
        0.21, "the first fix after a dive is rejected when it is farther from the "
             "dead-reckoned prediction (TTW + the previous dive's DAC) than this x the "
             "dive's duration + 3 sigma of both fixes: the change of the dive-averaged "
             "current from one dive to the next (cross-validated over the missions: "
             "docs/reliability.md)", "m/s")
    max_depth_mean_current_m_s: float = setting(
        1.5, "the same bound without a previous dive's DAC (the first dive, or after a "
             "dive more than 10 % without TTW samples): a current a glider cannot make "
             "way against", "m/s")

    def check_limits(self) -> None:
        self.check_positive("max_ttw_speed_m_s", "max_vertical_speed_m_s",
                            "max_gps_speed_m_s", "max_datum_distance_m",
                            "max_prior_disagreement_m_s", "prior_time_tolerance_s",
                            "max_handover_ttw_scale_ratio", "max_handover_ttw_heading_deg",
                            "max_handover_surface_layer_m_s", "surfacing_current_change_m_s",
                            "max_depth_mean_current_m_s")

    def __post_init__(self):
        self.check_limits()


def future_stamp(time_s: float, now_s: float, tolerance_s: float) -> str | None:
    """Detail of a `Rejection.FUTURE` when `time_s` is more than `tolerance_s` ahead of
    the receiver's clock `now_s` (None: fine, or no clock yet: now_s <= 0, as with
    use_sim_time before the first /clock)."""
    if now_s > 0 and time_s - now_s > tolerance_s:
        return f"stamp {time_s:.3f} s is {time_s - now_s:.0f} s ahead of the clock"
    return None


def fix_std_m(fix: GpsFix, override_m: float) -> float:
    return override_m if override_m > 0 else fix.horizontal_std_m


@dataclass(frozen=True)
class Verdict:
    """`InputGate.check` result: `reason` None = accept; `reanchor`: the accepted fix
    replaces a reference the following fixes disagree with (restart positions)."""

    reason: Rejection | None = None
    detail: str = ""
    reanchor: bool = False


_OK = Verdict()


#: TTW samples further apart than this (s) are not bridged by the dead reckoning (the
#: flight model's output stops at the surface and in data gaps: 0 there, as in
#: `baselines`).
MAX_TTW_GAP_S = 120.0
#: A dive whose submerged time is not covered by TTW samples for more than this fraction
#: (inputs lost or rejected) gives no DAC, and its fix gets the first dive's broad bound:
#: the dead reckoning is incomplete (a replay that lost 1300 `late` inputs of one dive
#: made the next dive's prediction 500 m wrong).
MAX_UNCOVERED_FRACTION = 0.1


class SurfacingPrediction:
    """Dead reckoning from the last accepted fix, for the surfacing rule (module
    docstring): the TTW displacement (m, complex ENU: the flight model's velocity held
    from each sample, while the glider is deeper than SUBMERGED_DEPTH_M), whether the
    glider went deeper than END_OF_DIVE_DEPTH_M since, and the last dive's DAC."""

    def __init__(self):
        self.ttw_displacement_m = 0j
        self.last_ttw: tuple[float, complex] | None = None   # (time s, m/s) held
        self.ttw_time_s: float | None = None                  # of the last TTW sample
        self.uncovered_s = 0.0        # submerged time since the fix without TTW samples
        self.dived = False
        self.submerged = False
        self.dive_current_m_s: complex | None = None          # the previous dive's DAC

    def observe_depth(self, time_s: float, depth_m: float) -> None:
        self._advance(time_s)
        self.submerged = depth_m > SUBMERGED_DEPTH_M
        self.dived = self.dived or depth_m > END_OF_DIVE_DEPTH_M

    def observe_ttw(self, sample: TtwSample) -> None:
        self._advance(sample.time_s)
        self.last_ttw = (sample.time_s,
                         complex(sample.velocity_east_m_s, sample.velocity_north_m_s))
        self.ttw_time_s = sample.time_s

    def _advance(self, time_s: float) -> None:
        if self.last_ttw is None:
            return
        t0, v = self.last_ttw
        if self.submerged:
            if time_s - self.ttw_time_s <= MAX_TTW_GAP_S:
                self.ttw_displacement_m += v * (time_s - t0)
            else:
                self.uncovered_s += time_s - t0
        self.last_ttw = (time_s, v)

    def _covered(self, duration_s: float) -> bool:
        return self.uncovered_s <= MAX_UNCOVERED_FRACTION * duration_s

    def check(self, config: InputCheckConfig, reference: GpsFix, fix: GpsFix,
              sigma_m: float) -> Verdict:
        """The verdict on `fix`, the first fix after a dive from `reference` (the last
        accepted fix); `sigma_m`: both fixes' position std summed."""
        error, allowed, _ = self.misfit_m(config, reference, fix, sigma_m)
        if error <= allowed:
            return _OK
        return Verdict(Rejection.FIX_DISAGREES_WITH_PREDICTION,
                       f"{error:.0f} m from the dead-reckoned surfacing position "
                       f"(allowed {allowed:.0f} m)")

    def misfit_m(self, config: InputCheckConfig, reference: GpsFix, fix: GpsFix,
                 sigma_m: float) -> tuple[float, float, complex]:
        """(|fix - prediction| m, the allowed distance m, the DAC the fix implies m/s)."""
        duration = fix.time_s - reference.time_s
        east, north = LocalTangentPlane(reference.latitude_deg,
                                        reference.longitude_deg).to_enu(fix.latitude_deg,
                                                                        fix.longitude_deg)
        drift = complex(float(east), float(north)) - self._displacement_to(fix.time_s)
        covered = self._covered(duration)
        implied = drift / duration if duration > 0 and covered else None
        current = self.dive_current_m_s
        if current is None or not covered:
            floor = config.max_depth_mean_current_m_s
            current = current or 0j
        else:
            floor = config.surfacing_current_change_m_s
        error = abs(drift - current * duration)
        return error, floor * duration + 3.0 * sigma_m, implied

    def _displacement_to(self, time_s: float) -> complex:
        if self.last_ttw is None:
            return self.ttw_displacement_m
        t0, v = self.last_ttw
        bridged = self.submerged and time_s - self.ttw_time_s <= MAX_TTW_GAP_S
        return self.ttw_displacement_m + (v * (time_s - t0) if bridged else 0j)

    def restart(self, time_s: float, dive_current_m_s: complex | None,
                ended_dive: bool = False) -> None:
        """From an accepted fix at `time_s` on; `ended_dive`: it ended a dive, whose DAC
        is `dive_current_m_s` (None: not known, the dead reckoning was incomplete)."""
        if ended_dive:
            self.dive_current_m_s = dive_current_m_s
        self.ttw_displacement_m = 0j
        self.uncovered_s = 0.0
        if self.last_ttw is not None:
            self.last_ttw = (time_s, self.last_ttw[1])
        self.dived = False


class InputGate:
    """Per-stream plausibility state (module docstring). Samples must come in time
    order across streams (the nodes' reorder buffer, `DiveRecord.iter_samples`)."""

    STREAMS = ("ensembles", "attitudes", "depths", "ttw", "gps_fixes")
    #: Not state (a checkpoint leaves it out; the owner re-attaches it).
    STATE_EXCLUDE = ("config",)

    def __init__(self, config: InputCheckConfig, gps_position_std_m: float = 0.0,
                 datum: tuple[float, float] | None = None):
        self.config = config
        self.gps_position_std_m = gps_position_std_m
        self.datum = datum
        self.reset()

    def reset(self) -> None:
        self.last_time = {s: None for s in self.STREAMS}
        self.last_depth: tuple[float, float] | None = None   # accepted (time s, depth m)
        self.last_fix: GpsFix | None = None                  # the jump reference
        self.fix_support = 0        # accepted fixes agreeing with the reference run
        self.jumped: list[GpsFix] = []                       # consecutive jump rejections
        self.surfacing = SurfacingPrediction()
        self.unpredicted: list[GpsFix] = []  # fixes rejected by the surfacing rule since

    def check(self, stream: str, sample) -> Verdict:
        """The verdict on `sample` of `stream`; on acceptance the gate's state advances
        (call only for samples the caller then uses, or `reject` undoes nothing)."""
        t = sample.time_s
        last = self.last_time[stream]
        if last is not None and t == last:
            return Verdict(Rejection.DUPLICATE, f"{stream} time {t!r} repeats the last")
        if last is not None and t < last:
            return Verdict(Rejection.OUT_OF_ORDER,
                           f"{stream} time {t!r} s is before the last one ({last!r} s)")
        verdict = getattr(self, f"_check_{stream}", lambda s: _OK)(sample)
        return verdict

    def accept(self, stream: str, sample, verdict: Verdict = _OK) -> None:
        """Record `sample` as used (after `check` accepted it and the caller used it)."""
        self.last_time[stream] = sample.time_s
        if stream == "depths":
            self.last_depth = (sample.time_s, sample.depth_m)
            self.surfacing.observe_depth(sample.time_s, sample.depth_m)
        elif stream == "ttw":
            self.surfacing.observe_ttw(sample)
        elif stream == "gps_fixes":
            current, ended = None, False
            if self.last_fix is not None and self.surfacing.dived and not verdict.reanchor:
                ended = True
                current = self.surfacing.misfit_m(self.config, self.last_fix, sample,
                                                  self.pair_std_m(self.last_fix, sample))[2]
            self.surfacing.restart(sample.time_s, current, ended)
            if verdict.reanchor or self.last_fix is None:
                self.fix_support = 0
            self.last_fix = sample
            self.fix_support += 1
            self.jumped = []
            self.unpredicted = []

    # --- rules -------------------------------------------------------------------------
    def _check_depths(self, sample: DepthSample) -> Verdict:
        if self.last_depth is not None:
            t0, z0 = self.last_depth
            rate = abs(sample.depth_m - z0) / (sample.time_s - t0)
            if rate > self.config.max_vertical_speed_m_s:
                return Verdict(Rejection.IMPLAUSIBLE_DEPTH_RATE,
                               f"depth {sample.depth_m:.1f} m implies {rate:.2f} m/s")
        return _OK

    def _check_ttw(self, sample: TtwSample) -> Verdict:
        speed = math.hypot(sample.velocity_east_m_s, sample.velocity_north_m_s)
        if speed > self.config.max_ttw_speed_m_s:
            return Verdict(Rejection.IMPLAUSIBLE_SPEED, f"TTW speed {speed:.2f} m/s")
        return _OK

    def _check_gps_fixes(self, fix: GpsFix) -> Verdict:
        if self.last_depth is not None:
            td, z = self.last_depth
            if not gps_usable(z, fix.time_s - td):
                return Verdict(Rejection.GPS_WHILE_SUBMERGED,
                               f"glider {z:.1f} m deep (deeper than {SUBMERGED_DEPTH_M} m)")
        if self.datum is not None:
            e, n = LocalTangentPlane(*self.datum).to_enu(fix.latitude_deg, fix.longitude_deg)
            far = math.hypot(float(e), float(n))
            if far > self.config.max_datum_distance_m:
                return Verdict(Rejection.FAR_FROM_DATUM, f"{far / 1e3:.0f} km from the datum")
        if self.last_fix is not None and self.surfacing.dived:
            verdict = self.surfacing.check(self.config, self.last_fix, fix,
                                           self.pair_std_m(self.last_fix, fix))
            if verdict.reason is not None:
                # Two such fixes that agree with each other: the prediction was wrong
                # (a current change beyond the bound), not the fixes.
                if not any(self._agrees(f, fix) for f in self.unpredicted):
                    self.unpredicted = self.unpredicted[-3:] + [fix]
                    return verdict
        if self.last_fix is None or self._agrees(self.last_fix, fix):
            return _OK
        # A jump: the new fix, or the reference, is wrong. The reference loses when the
        # rejected fixes since it agree with each other and outnumber its support.
        run = [f for f in self.jumped if self._agrees(f, fix)] + [fix]
        if len(run) > self.fix_support and len(run) >= 2:
            return Verdict(reanchor=True, detail=f"{len(run)} agreeing fixes overrule the "
                                                 f"reference of {self.fix_support}")
        self.jumped = run
        return Verdict(Rejection.IMPLAUSIBLE_GPS_JUMP,
                       f"{self._distance_m(self.last_fix, fix):.0f} m from the previous fix")

    def _distance_m(self, a: GpsFix, b: GpsFix) -> float:
        e, n = LocalTangentPlane(a.latitude_deg, a.longitude_deg).to_enu(b.latitude_deg,
                                                                           b.longitude_deg)
        return math.hypot(float(e), float(n))

    def pair_std_m(self, a: GpsFix, b: GpsFix) -> float:
        """The position std of two fixes summed (m; a bound on their difference's)."""
        return fix_std_m(a, self.gps_position_std_m) + fix_std_m(b, self.gps_position_std_m)

    def _agrees(self, a: GpsFix, b: GpsFix) -> bool:
        sigma = self.pair_std_m(a, b)
        allowed = self.config.max_gps_speed_m_s * abs(b.time_s - a.time_s) + 3.0 * sigma
        return self._distance_m(a, b) <= allowed


def depth_mean_current(profile: CurrentProfile) -> tuple[complex, float, np.ndarray]:
    """(depth-mean current east + i north m/s, its std m/s, mask of the bins used) over
    the finite bins of `profile` (std: bins taken as fully correlated, a bound)."""
    ok = np.isfinite(profile.velocity_east_m_s) & np.isfinite(profile.velocity_north_m_s)
    if not ok.any():
        return complex(math.nan, math.nan), math.nan, ok
    u = profile.velocity_east_m_s[ok] + 1j * profile.velocity_north_m_s[ok]
    std = np.hypot(np.nan_to_num(profile.std_east_m_s[ok], nan=0.0),
                   np.nan_to_num(profile.std_north_m_s[ok], nan=0.0))
    return complex(np.mean(u)), float(np.mean(std)), ok


def check_prior(config: InputCheckConfig, prior: CurrentProfile, fix_times_s,
                references) -> Verdict:
    """Whether a prior profile may start the next dive: stamped at (within
    `prior_time_tolerance_s`) one of the GPS fixes this estimator accepted
    (`fix_times_s`), and its depth-mean current within `max_prior_disagreement_m_s`
    (+ 3 sigma of both) of the median of `references` (recent accepted priors, or the
    estimator's own profile; none: nothing to compare with, accepted)."""
    times = np.asarray(list(fix_times_s), float)
    if not times.size or np.min(np.abs(times - prior.time_s)) > config.prior_time_tolerance_s:
        return Verdict(Rejection.PRIOR_TIME_UNMATCHED,
                       f"prior at {prior.time_s:.1f} s matches no accepted GPS fix")
    mean, std, _ = depth_mean_current(prior)
    if not math.isfinite(mean.real):
        return Verdict(Rejection.PRIOR_DISAGREES, "prior has no finite bin")
    refs = [depth_mean_current(r) for r in references]
    refs = [(m, s) for m, s, _ in refs if math.isfinite(m.real)]
    if not refs:
        return _OK
    ref = complex(np.median([m.real for m, _ in refs]), np.median([m.imag for m, _ in refs]))
    ref_std = float(np.median([s for _, s in refs]))
    diff = abs(mean - ref)
    allowed = config.max_prior_disagreement_m_s + 3.0 * math.hypot(std, ref_std)
    if diff > allowed:
        return Verdict(Rejection.PRIOR_DISAGREES,
                       f"depth-mean current differs by {diff:.3f} m/s from the recent "
                       f"history (allowed {allowed:.3f} m/s)")
    return _OK


def check_handover_scalars(config: InputCheckConfig, scalars) -> Verdict:
    """Whether the scalars of a hand-over (`prior.HandoverScalars`) may replace the
    window's TTW scale and surface layer: each value given is finite and within the
    `max_handover_*` limits with a finite positive std (a zero or NaN std would pin the
    window to it, or poison it), a short dive hands over no scale, and a level variance
    is finite and non-negative. The profile goes through `check_prior`."""
    def bad(detail):
        return Verdict(Rejection.HANDOVER_IMPLAUSIBLE, detail)

    # (a std wider than the value's whole allowed range says nothing, yet it would make
    # the window forget what it knows of the value)
    checks = (("TTW scale", scalars.ttw_scale, scalars.ttw_scale_std,
               config.max_handover_ttw_scale_ratio),
              ("surface layer", scalars.surface_layer, scalars.surface_layer_std_m_s,
               config.max_handover_surface_layer_m_s))
    for name, value, std, widest in checks:
        if value is None:
            continue
        if not (math.isfinite(value.real) and math.isfinite(value.imag)):
            return bad(f"{name} {value} is not finite")
        if not (math.isfinite(std) and 0 < std <= widest):
            return bad(f"{name} std {std} is not in (0, {widest:g}]")
    a, ratio = scalars.ttw_scale, config.max_handover_ttw_scale_ratio
    if a is not None and not 1.0 / ratio <= abs(a) <= ratio:
        return bad(f"TTW scale |a| = {abs(a):.3f} outside [{1 / ratio:.3f}, {ratio:g}]")
    if a is not None and abs(math.degrees(cmath.phase(a))) > config.max_handover_ttw_heading_deg:
        return bad(f"TTW scale turns the flight model by {math.degrees(cmath.phase(a)):.1f} "
                   f"deg (allowed {config.max_handover_ttw_heading_deg:g})")
    w = scalars.surface_layer
    if w is not None and abs(w) > config.max_handover_surface_layer_m_s:
        return bad(f"surface layer |w| = {abs(w):.3f} m/s (allowed "
                   f"{config.max_handover_surface_layer_m_s:g})")
    if scalars.short_dive and scalars.ttw_scale is not None:
        return bad("a short dive hands over no TTW scale")
    return _OK


def untrustworthy_solution(solution) -> str | None:
    """Why a post-dive `DiveSolution` must not be published as a good dive (None: it may):
    a data-quality status other than ok, a profile without one finite bin, or a
    non-finite position or TTW scale."""
    status = getattr(solution.status, "value", solution.status)
    if status != "ok":
        return f"{solution.method}: status {status}"
    for p in solution.profiles:
        if not np.isfinite(p.velocity_east_m_s).any():
            return f"{solution.method}: the {p.label} profile has no finite bin"
    track = solution.track
    if not (np.isfinite(track.east_m).all() and np.isfinite(track.north_m).all()):
        return f"{solution.method}: non-finite track positions"
    if not math.isfinite(solution.ttw_scale):
        return f"{solution.method}: non-finite TTW scale"
    return None
