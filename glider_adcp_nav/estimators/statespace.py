"""State-space joint inversion of one dive (paper section IV): the batch solve.

The model -- unknowns, rows, priors, noise settings -- is `state_space_model`, shared
with the sliding window (docs/method.md section 5). This module assembles a whole dive's
rows from a `DiveRecord`, solves them as one sparse least-squares problem (`least_squares`,
method.md section 4; Huber IRLS on the ADCP rows with `robust`), and returns the track,
the profile, the TTW scale and their variances as a `DiveSolution`; `filtering_estimate`
is the causal (data up to t) counterpart used to check the window.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from ..dive import SUBMERGED_DEPTH_M, DiveRecord
from ..errors import EstimationError, ValidationError
from ..geodesy import LocalTangentPlane
from ..types import CurrentProfile
from . import grids
from .least_squares import (
    LeastSquaresProblem,
    Partition,
    evenly_spaced_nodes,
    huber_weights,
    separate_nodes,
    solve_least_squares,
    split_complex_design,
)
from .observations import (
    beyond_unrecorded_fix,
    glider_depth_m,
    unrecorded_span_index,
    unrecorded_ttw_sigma,
)
from .result import DiveSolution, SolutionStatus, Track
from .state_space_model import (
    StateSpaceConfig,
    adcp_bin_counts,
    adcp_rows,
    anomaly_process,
    ascent_profile_column,
    first_node_rows,
    gps_rows,
    gps_usable,
    leg_tie_rows,
    n_scales,
    node_times,
    on_ascent_profile,
    prior_profile_moments,
    process_rows,
    profile_depth_nodes,
    profile_prior_rows,
    profile_unknowns,
    scale_columns,
    state_size,
    surface_drift_rows,
    ttw_rows,
)

#: Time nodes per independent part of the chain (`solve_state_space`): one separator node
#: every PART_NODES joins the dense block (bench/bench_estimators.py).
PART_NODES = 320

#: The robust fit's IRLS stops when no ADCP cell's Huber weight changes by more than this
#: (or after robust_max_iterations). Against the IRLS run to 1e-9 on the 13 shared real
#: dives: within 0.03 std (profile and track) in 3-8 solves; 1e-3 took 4-10 (often the
#: limit) for 0.006 std, 0.05 moves profiles by up to 0.1 std (bench/bench_postdive.py
#: --irls). Each solve is a fresh factorisation (the weights change the normal matrix),
#: so a warm start would not save work.
IRLS_WEIGHT_TOL = 1e-2


@dataclass
class _Assembly:
    node_time_s: np.ndarray
    depth_nodes: np.ndarray
    blocks: list
    adcp_block: int | None     # index of the ADCP rows in `blocks`
    n_obs_cells: int
    n_ensembles: int
    bin_counts: np.ndarray
    prior_has: np.ndarray
    plane: LocalTangentPlane | None
    n_gps: int
    dropped: dict
    gps_time_s: np.ndarray
    adcp_ensemble: np.ndarray  # the record's ensemble index of each ADCP row
    leg_bin_counts: tuple = ()  # with descent and ascent profiles: the counts per leg
    descent_end_s: float = math.nan  # ... and the descent's last ensemble (its stamp)


def _latest_at_or_before(times: np.ndarray, values: np.ndarray, t):
    i = np.searchsorted(times, t, side="right") - 1
    return i, np.asarray(values)[np.maximum(i, 0)]


def _surface_mask(record: DiveRecord, t) -> np.ndarray:
    """`at_surface` at each time of `t` (depth strictly before it)."""
    t = np.asarray(t, dtype=float)
    i = np.searchsorted(record.depth_time_s, t, side="left") - 1
    z = record.depth_m[np.maximum(i, 0)] if record.depth_m.size else np.zeros(t.shape)
    return (i < 0) | (z <= SUBMERGED_DEPTH_M)


def _assemble(record: DiveRecord, config: StateSpaceConfig, prior, datum) -> _Assembly:
    deepest = record.max_depth_m
    if record.ensembles and np.isfinite(record.cell_depth_m).any():
        deepest = max(deepest, float(np.nanmax(record.cell_depth_m)))
    nodes_z = profile_depth_nodes(config, deepest)
    dropped = {"cells_below_grid": 0, "ttw_before_first_depth": 0, "gps_while_submerged": 0,
               "ensembles_without_cells": 0}

    # Datum: the given one, else the pre-dive fix, else the first fix.
    plane = None
    if datum is not None:
        plane = LocalTangentPlane(float(datum[0]), float(datum[1]))
    elif record.gps_fixes:
        try:
            anchor = record.pre_dive_fix
        except ValidationError:  # never submerged
            anchor = None
        anchor = anchor or record.gps_fixes[0]
        plane = LocalTangentPlane(anchor.latitude_deg, anchor.longitude_deg)

    # Usable epochs of each stream (the same rules as the sliding window).
    ens_t = record.ensemble_time_s
    cell_ok = (np.isfinite(record.cell_velocity_east_m_s)
               & np.isfinite(record.cell_velocity_north_m_s))
    in_grid = cell_ok & (np.nan_to_num(record.cell_depth_m, nan=np.inf) <= nodes_z[-1])
    dropped["cells_below_grid"] = int(np.sum(cell_ok & ~in_grid))
    ens_keep = in_grid.any(axis=1) if ens_t.size else np.zeros(0, bool)
    dropped["ensembles_without_cells"] = int(np.sum(~ens_keep))
    ttw_t = record.ttw_time_s
    ttw_depth_idx, ttw_z = _latest_at_or_before(record.depth_time_s, record.depth_m, ttw_t)
    ttw_keep = ttw_depth_idx >= 0
    dropped["ttw_before_first_depth"] = int(np.sum(~ttw_keep))
    # a TTW sample of an unrecorded span has no depth for its u_o(z): its node takes the
    # span's row (its mean TTW unknown to a glider's speed), as in the inverse
    in_span = ttw_keep & (unrecorded_span_index(record, ttw_t) >= 0)
    dropped["ttw_in_unrecorded_span"] = int(np.sum(in_span))
    ttw_keep &= ~in_span
    ttw_z = np.where(beyond_unrecorded_fix(record, ttw_t), 0.0, ttw_z)  # at the surface
    gps_t = np.array([f.time_s for f in record.gps_fixes], float)
    i = np.searchsorted(record.depth_time_s, gps_t, side="left") - 1
    gps_keep = np.array([gps_usable(None if k < 0 else float(record.depth_m[k]),
                                    0.0 if k < 0 else float(t - record.depth_time_s[k]))
                         for k, t in zip(i, gps_t)], bool)
    dropped["gps_while_submerged"] = int(np.sum(~gps_keep))

    epochs = np.unique(np.concatenate([ens_t[ens_keep], ttw_t[ttw_keep], gps_t[gps_keep]]))
    if epochs.size == 0:
        raise EstimationError("the record has no usable ADCP ensemble, TTW sample or GPS fix")
    epochs = np.unique(grids.merge_close_times(epochs))  # close stamps share a node
    node_t = node_times(epochs, config.time_step_s)
    node_of = lambda t: np.searchsorted(node_t, t, side="right") - 1  # noqa: E731

    ns = state_size(config)
    legs = config.descent_ascent_profiles
    a0 = ascent_profile_column(config, nodes_z.size)
    bottom = record.bottom_time_s if legs else math.inf

    def leg_rows(block, nodes):
        """The rows of `nodes` (one per row) after the bottom moved onto the ascent's
        profile: split by the node's time, as the track's TTW velocity is (a sample
        merged into the node just before the bottom stays on the descent)."""
        if not legs:
            return block
        return on_ascent_profile(block, grids.split_descent_ascent(node_t[nodes], bottom),
                                 nodes_z.size, a0)

    blocks = [first_node_rows(config)]
    if node_t.size > 1:
        blocks.append(process_rows(np.arange(node_t.size - 1), np.arange(1, node_t.size),
                                   np.diff(node_t), config.acceleration_psd_m2_s3, ns,
                                   anomaly_process(config)))
    # Surface-drift rows at the nodes not measured by the flight model: GPS-fix nodes
    # and filling nodes at the surface (a node of a TTW sample has the TTW row instead,
    # also while the glider still flies in the top metres).
    # Filling nodes under water get the weak "flying at a glider's speed" row, and the
    # nodes of an unrecorded ascent or descent without a TTW sample one whose sigma says
    # only that the span's mean TTW is within a glider's speed
    # (`observations.unrecorded_ttw_sigma`). At and beyond such a span's fix the glider
    # is at the surface, at 0 m.
    filler = ~np.isin(node_t, epochs)
    span = unrecorded_span_index(record, node_t)
    beyond = beyond_unrecorded_fix(record, node_t)
    at_top = (_surface_mask(record, node_t) | beyond) & (span < 0)
    gps_node = np.zeros(node_t.size, bool)
    gps_node[node_of(gps_t[gps_keep])] = True
    ttw_node = np.zeros(node_t.size, bool)
    ttw_node[node_of(ttw_t[ttw_keep])] = True
    surface = np.flatnonzero(at_top & (filler | gps_node))
    gap = np.flatnonzero(filler & ~at_top & (span < 0))
    unrecorded = np.flatnonzero((span >= 0) & ~ttw_node)
    unrecorded_sigma = unrecorded_ttw_sigma(record, np.where(ttw_node, -1, span))
    for nodes, sigma, layer in ((surface, config.surface_drift_noise_m_s,
                                 config.surface_layer_std_m_s > 0),
                                (gap, config.ttw_gap_std_m_s, False),
                                (unrecorded, unrecorded_sigma[unrecorded], False)):
        if nodes.size:
            i = np.searchsorted(record.depth_time_s, node_t[nodes], side="left") - 1
            # (before the first depth sample: the surface, or an unrecorded descent's
            # recorded end)
            z = np.where(i < 0, np.where(span[nodes] >= 0, record.depth_m[0], 0.0),
                         record.depth_m[np.maximum(i, 0)])
            z = np.where(beyond[nodes], 0.0, z)
            blocks.append(leg_rows(surface_drift_rows(nodes, z, nodes_z, sigma, ns, layer),
                                   nodes))
    adcp_block = None
    counts = np.zeros(nodes_z.size, np.int64)
    leg_counts = (counts, counts) if legs else ()
    descent_end_s = bottom
    n_cells = 0
    ens_idx = np.zeros(0, np.int64)
    if ens_keep.any():
        ens_idx, cell_idx = np.nonzero(in_grid & ens_keep[:, None])
        z = record.cell_depth_m[ens_idx, cell_idx]
        ua = record.cell_velocity_east_m_s[ens_idx, cell_idx] \
            + 1j * record.cell_velocity_north_m_s[ens_idx, cell_idx]
        adcp_block = len(blocks)
        cell_node = node_of(ens_t[ens_idx])
        blocks.append(leg_rows(adcp_rows(cell_node, z, ua, nodes_z,
                                         config.adcp_cell_noise_m_s, ns), cell_node))
        counts = adcp_bin_counts(nodes_z, z)
        n_cells = z.size
        if legs:
            rising = grids.split_descent_ascent(node_t[cell_node], bottom)
            leg_counts = (adcp_bin_counts(nodes_z, z[~rising]),
                          adcp_bin_counts(nodes_z, z[rising]))
            descent_end_s = float(np.max(ens_t[ens_idx][~rising], initial=bottom))
    if ttw_keep.any():
        up = record.ttw_velocity_east_m_s + 1j * record.ttw_velocity_north_m_s
        leg = 0
        if config.ttw_scale_per_leg:
            leg = grids.split_descent_ascent(ttw_t[ttw_keep], record.bottom_time_s)
        ttw_node = node_of(ttw_t[ttw_keep])
        blocks.append(leg_rows(ttw_rows(ttw_node, ttw_z[ttw_keep], up[ttw_keep], nodes_z,
                                        config.ttw_model_error_m_s, ns,
                                        config.surface_layer_std_m_s > 0, leg), ttw_node))
    if gps_keep.any():
        fixes = [f for f, k in zip(record.gps_fixes, gps_keep) if k]
        east, north = plane.to_enu(np.array([f.latitude_deg for f in fixes]),
                                   np.array([f.longitude_deg for f in fixes]))
        sigma = np.array([config.gps_position_std_m or f.horizontal_std_m for f in fixes])
        blocks.append(gps_rows(node_of(gps_t[gps_keep]), east + 1j * north, sigma, ns))
    profile_prior = prior_profile_moments(config, nodes_z, prior, float(node_t[0]))
    blocks.append(profile_prior_rows(config, profile_prior))
    if legs:
        # The ascent: the default weak prior and first differences (regularisation), and
        # its tie to the descent. A prior profile's information enters once, on the
        # descent (the leg next to the dive it comes from): on both legs it would count
        # twice where they are tied.
        default = prior_profile_moments(config, nodes_z, None, float(node_t[0]))
        blocks.append(on_ascent_profile(profile_prior_rows(config, default, False),
                                        True, nodes_z.size, a0))
        blocks.append(leg_tie_rows(config, nodes_z, record.max_depth_m))
    return _Assembly(node_t, nodes_z, blocks, adcp_block, n_cells, int(ens_keep.sum()),
                     counts, profile_prior.has, plane, int(gps_keep.sum()), dropped,
                     gps_t[gps_keep], ens_idx, leg_counts, descent_end_s)


def _stack_blocks(blocks, n_states: int, n_profile: int, ns: int = 2):
    """COO of all row blocks over [ns*n_states state unknowns, n_profile profile unknowns]."""
    rows, cols, vals, rhs = [], [], [], []
    offset = 0
    starts = []
    for b in blocks:
        starts.append(offset)
        rows += [b.s_row + offset, b.p_row + offset]
        cols += [b.s_col, b.p_col + ns * n_states]
        vals += [b.s_val, b.p_val]
        rhs.append(b.rhs)
        offset += b.n_rows
    a = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(offset, ns * n_states + n_profile)).tocsr()
    return a, np.concatenate(rhs), np.array(starts)


@dataclass(frozen=True, eq=False)
class StateSpaceSystem:
    """The assembled least-squares problem: minimise |design x - data|^2 (rows already
    whitened), x = [p_0, v_0 (, b_0), ..., u_o[0..J-1], a, (w), (the ascent's a),
    (the ascent's u_o[0..J-1])] (complex; `profile_unknowns` lists the dense block).

    For inspection and tests (e.g. a dense solve of a tiny problem); `solve_state_space`
    builds it once and solves it without forming anything dense of full size.
    """

    design: sp.csr_matrix
    data: np.ndarray
    node_time_s: np.ndarray
    depth_nodes: np.ndarray

    @property
    def n_nodes(self) -> int:
        return int(self.node_time_s.size)


def state_space_system(record: DiveRecord, config: StateSpaceConfig | None = None,
                       prior: CurrentProfile | None = None, *,
                       datum: tuple[float, float] | None = None) -> StateSpaceSystem:
    """Assemble the rows of `solve_state_space` (same arguments) without solving."""
    config = _check_inputs(record, config)
    asm = _assemble(record, config, prior, datum)
    a, d, _ = _stack_blocks(asm.blocks, asm.node_time_s.size,
                            profile_unknowns(config, asm.depth_nodes.size), state_size(config))
    return StateSpaceSystem(a, d, asm.node_time_s, asm.depth_nodes)


def _check_inputs(record, config) -> StateSpaceConfig:
    config = StateSpaceConfig() if config is None else config
    if not isinstance(config, StateSpaceConfig):
        raise ValidationError("config", f"expected a StateSpaceConfig, got {type(config).__name__}")
    if not isinstance(record, DiveRecord):
        raise ValidationError("record", f"expected a DiveRecord, got {type(record).__name__}")
    return config


def solve_state_space(record: DiveRecord, config: StateSpaceConfig | None = None,
                      prior: CurrentProfile | None = None, *,
                      datum: tuple[float, float] | None = None) -> DiveSolution:
    """Joint state-space inversion of one dive (module docstring): method "statespace".

    Args:
        record: the dive.
        config: noise levels and grids (defaults: `StateSpaceConfig()`).
        prior: optional prior profile (e.g. the previous dive's post-dive profile),
            replacing the weak default prior where it has finite bins.
        datum: (latitude_deg, longitude_deg) of the east/north origin; default the
            pre-dive GPS fix, else the first fix.

    Returns a DiveSolution with the "descent" and "ascent" profiles (one "combined"
    with `descent_ascent_profiles` off), the track at the time nodes
    (positions, OTG velocity, TTW velocity = u_g - u_o(z_g) from the solution), the TTW
    scale |a| and heading offset arg(a). Status NO_GPS when no fix anchors the track
    (positions are relative to the first node), NO_POST_DIVE_FIX when the dive's end is
    not fixed, TOO_FEW_ENSEMBLES when no ADCP cell was usable (profile NaN).
    """
    started = time.perf_counter()
    config = _check_inputs(record, config)
    asm = _assemble(record, config, prior, datum)
    nodes_z = asm.depth_nodes
    k = asm.node_time_s.size
    nj = nodes_z.size
    n_prof = profile_unknowns(config, nj)
    n_per = state_size(config)
    a, d, problem, adcp_rows_ = _problem(asm, config)
    n_state = n_per * k
    problem, sol, row_weight, iterations = _fit(problem, a, d, adcp_rows_, config)
    x = _full_solution(sol, a.shape[1], n_state + scale_columns(config, nj))
    # (circular noise: east and north variances are equal; the east ones are used)
    # (shared numbering, the scales taken out: u_o, w with the surface layer, then the
    # ascent's u_o with descent and ascent profiles)
    var_profile = sol.variance(n_state + np.arange(n_prof - n_scales(config)))[:, 0]
    legs = config.descent_ascent_profiles
    a0 = ascent_profile_column(config, nj)
    # (a fix may share the node just before it: samples close in time share a node)
    fix_nodes = np.searchsorted(asm.node_time_s, asm.gps_time_s, "right") - 1
    exact = grids.exact_std_nodes(k, fix_nodes, config.position_std_max_points)
    var_pos = sol.variance(n_per * exact)[:, 0]
    pos_std = grids.interpolate_std(asm.node_time_s, exact, np.sqrt(np.maximum(var_pos,
                                                                               0.0)))

    x_states = x[:n_per * k]
    pos, vel = x_states[0::n_per], x_states[1::n_per]
    # The water the glider flies through moves at u_o(z_g) + b: TTW = v - u_o(z_g) - b.
    anomaly = x_states[2::n_per] if n_per == 3 else np.zeros(k, complex)
    q = n_scales(config)
    u_o = x[n_per * k:n_per * k + nj]
    u_asc = x[n_per * k + a0:n_per * k + a0 + nj] if legs else u_o
    scales = x[n_per * k + scale_columns(config, nj)]
    # the reported scale: the legs' scales weighted by their TTW samples
    leg_weight = np.array([1.0]) if q == 1 else np.array(
        [np.sum(record.ttw_time_s <= record.bottom_time_s),
         np.sum(record.ttw_time_s > record.bottom_time_s)], float)
    scale = complex(leg_weight @ scales / max(leg_weight.sum(), 1.0))
    glider_z = glider_depth_m(record, asm.node_time_s)
    rising = grids.split_descent_ascent(asm.node_time_s, record.bottom_time_s) if legs \
        else np.zeros(k, bool)
    water = np.where(rising, _at_depth(nodes_z, u_asc, glider_z),
                     _at_depth(nodes_z, u_o, glider_z))
    ttw = vel - anomaly - water
    track = Track(time_s=asm.node_time_s, glider_depth_m=glider_z,
                  east_m=pos.real, north_m=pos.imag, east_std_m=pos_std, north_std_m=pos_std,
                  velocity_otg_east_m_s=vel.real, velocity_otg_north_m_s=vel.imag,
                  velocity_ttw_east_m_s=ttw.real, velocity_ttw_north_m_s=ttw.imag)

    def leg_profile(u, var, counts, label, time_s=float(asm.node_time_s[-1])):
        nan = np.where((counts > 0) | asm.prior_has, 1.0, np.nan)
        std = np.sqrt(np.maximum(var, 0.0))
        return CurrentProfile(
            time_s=time_s, depth_m=nodes_z,
            velocity_east_m_s=u.real * nan, velocity_north_m_s=u.imag * nan,
            std_east_m_s=std * nan, std_north_m_s=std * nan, observation_count=counts,
            label=label)

    if legs:
        asc = nj + (config.surface_layer_std_m_s > 0)  # (shared numbering, see above)
        # (each stamped at its leg's end: the descent's last ensemble, or the bottom)
        profiles = (leg_profile(u_o, var_profile[:nj], asm.leg_bin_counts[0], "descent",
                                asm.descent_end_s),
                    leg_profile(u_asc, var_profile[asc:asc + nj], asm.leg_bin_counts[1],
                                "ascent"))
    else:
        profiles = (leg_profile(u_o, var_profile[:nj], asm.bin_counts, "combined"),)

    residual = a @ x - d
    adcp_res = residual[adcp_rows_]
    adcp_rms = float(np.sqrt(np.mean(np.abs(adcp_res) ** 2) / 2.0)) * config.adcp_cell_noise_m_s \
        if adcp_res.size else math.nan
    dof = 2 * (a.shape[0] - a.shape[1])
    status = SolutionStatus.OK
    if asm.n_gps == 0:
        status = SolutionStatus.NO_GPS
    elif asm.n_obs_cells == 0:
        status = SolutionStatus.TOO_FEW_ENSEMBLES
    else:
        # The dive is closed only by a fix *used* after the glider surfaced (a fix
        # while the depth record says submerged is skipped, so it does not count).
        try:
            end = record.submerged_interval_s[1]
            closed = bool(np.any(asm.gps_time_s >= end))
        except ValidationError:  # never submerged: nothing to close
            closed = False
        if not closed:
            status = SolutionStatus.NO_POST_DIVE_FIX
    if asm.n_obs_cells == 0:
        nan = np.full(nodes_z.size, np.nan)
        profiles = tuple(CurrentProfile(time_s=p.time_s, depth_m=nodes_z,
                                        velocity_east_m_s=nan, velocity_north_m_s=nan,
                                        std_east_m_s=nan, std_north_m_s=nan,
                                        observation_count=p.observation_count,
                                        label=p.label) for p in profiles)
    diagnostics = {"n_time_nodes": float(k), "n_depth_nodes": float(nodes_z.size),
                   "n_gps_fixes_used": float(asm.n_gps),
                   # (real components: a whitened complex row has E|r|^2 = 2, as the
                   # inverse's variance_factor counts them)
                   "chi2_per_dof": float(np.sum(np.abs(residual) ** 2) / max(dof, 1)),
                   "ttw_scale_std": float(math.sqrt(max(sol.cross_covariance[0, 0], 0.0))),
                   "ttw_scale_re": scale.real, "ttw_scale_im": scale.imag,
                   **({"ttw_scale_descent": float(abs(scales[0])),
                       "ttw_scale_ascent": float(abs(scales[1]))} if q == 2 else {}),
                   "robust_iterations": float(iterations if config.robust else 0),
                   "adcp_cells_downweighted": float(np.sum(row_weight[adcp_rows_] < 1.0)),
                   **{k2: float(v) for k2, v in asm.dropped.items()}}
    if config.surface_layer_std_m_s > 0:  # the surface layer w and its std
        layer = complex(x[n_per * k + nj + 1])
        diagnostics.update(surface_layer_east_m_s=layer.real,
                           surface_layer_north_m_s=layer.imag,
                           surface_layer_std_m_s=float(math.sqrt(max(var_profile[nj],
                                                                     0.0))))
    return DiveSolution(
        method="statespace", profiles=profiles, track=track,
        datum_latitude_deg=asm.plane.datum_latitude_deg if asm.plane else math.nan,
        datum_longitude_deg=asm.plane.datum_longitude_deg if asm.plane else math.nan,
        # (the heading offset is the model's direction minus the true one)
        ttw_scale=abs(scale), ttw_heading_offset_rad=-math.atan2(scale.imag, scale.real),
        adcp_residual_rms_m_s=adcp_rms, n_ensembles=asm.n_ensembles,
        n_observations=asm.n_obs_cells, solve_seconds=time.perf_counter() - started,
        status=status, settings=config.to_dict(), diagnostics=diagnostics)


def _at_depth(depth_nodes, u, z) -> np.ndarray:
    """The piecewise-linear profile `u` (complex) at depths z."""
    return np.interp(z, depth_nodes, u.real) + 1j * np.interp(z, depth_nodes, u.imag)


def _problem(asm: _Assembly, config: StateSpaceConfig):
    """(complex whitened design, data, the LeastSquaresProblem, slice of the ADCP rows)."""
    k = asm.node_time_s.size
    nj = asm.depth_nodes.size
    n_prof = profile_unknowns(config, nj)
    n_per = state_size(config)
    a, d, starts = _stack_blocks(asm.blocks, k, n_prof, n_per)
    n_state = n_per * k
    # The TTW scales alone have complex coefficients: the solver's cross unknowns; the
    # shared unknowns are [states, u_o, w (with the surface layer)].
    cross_columns = n_state + scale_columns(config, nj)
    shared, data, cross = split_complex_design(a, d, cross_columns)
    # Process rows link consecutive nodes only: one separator node cuts the chain.
    partition = separate_nodes(Partition(np.arange(n_state),
                                         np.arange(n_state, n_state + n_prof
                                                   - cross_columns.size)),
                               n_per, evenly_spaced_nodes(k, PART_NODES))
    problem = LeastSquaresProblem(shared, np.ones(a.shape[0]), data, partition, cross)
    adcp_rows_ = slice(0, 0)
    if asm.adcp_block is not None:
        first = starts[asm.adcp_block]
        adcp_rows_ = slice(first, first + asm.blocks[asm.adcp_block].n_rows)
    return a, d, problem, adcp_rows_


def _full_solution(sol, n_unknowns: int, cross_columns) -> np.ndarray:
    """The complex solution over every column of the design: the shared unknowns in their
    order, the cross unknowns (TTW scales) at `cross_columns`."""
    x = np.empty(n_unknowns, complex)
    shared = np.ones(n_unknowns, bool)
    shared[cross_columns] = False
    x[shared] = sol.complex_unknowns
    x[cross_columns] = sol.complex_cross
    return x


def _fit(problem, a, d, adcp_rows_, config: StateSpaceConfig):
    """(problem with the final row sigmas, solution, row weights, iterations): the fit,
    by Huber IRLS on the ADCP rows when `robust` (the rows are whitened: sigma 1)."""
    row_weight = np.ones(a.shape[0])
    iterations = 0
    while True:
        fitted = replace(problem, sigma=1.0 / np.sqrt(row_weight))
        sol = solve_least_squares(fitted)
        iterations += 1
        if not config.robust or iterations >= config.robust_max_iterations:
            return fitted, sol, row_weight, iterations
        residual = problem.residuals(sol)[adcp_rows_]       # whitened: sigma 1
        new_w = huber_weights(residual[:, 0] + 1j * residual[:, 1], config.huber_threshold)
        change = float(np.max(np.abs(new_w - row_weight[adcp_rows_]), initial=0.0))
        if change < IRLS_WEIGHT_TOL:    # (the weights returned are those of `sol`)
            return fitted, sol, row_weight, iterations
        row_weight[adcp_rows_] = new_w


def fitted_state_space_problem(record: DiveRecord, config: StateSpaceConfig | None = None,
                               prior: CurrentProfile | None = None):
    """(problem with the final IRLS sigmas, slice of its ADCP rows, the ensemble index
    of each ADCP row): the fit as `solve_state_space` makes it, for cross validation
    (`cross_validation`). The rows are whitened: residual * adcp_cell_noise_m_s is m/s."""
    config = _check_inputs(record, config)
    asm = _assemble(record, config, prior, None)
    a, d, problem, adcp_rows_ = _problem(asm, config)
    return _fit(problem, a, d, adcp_rows_, config)[0], adcp_rows_, asm.adcp_ensemble


def truncate_record(record: DiveRecord, end_time_s: float) -> DiveRecord:
    """The record with only the samples at or before `end_time_s` (for filtering)."""
    keep = lambda items: tuple(s for s in items if s.time_s <= end_time_s)  # noqa: E731
    depths = keep(record.depths)
    if not depths:
        raise EstimationError(f"no depth sample at or before {end_time_s!r} s")
    return DiveRecord(ensembles=keep(record.ensembles), depths=depths,
                      attitudes=keep(record.attitudes), ttw=keep(record.ttw),
                      gps_fixes=keep(record.gps_fixes), metadata=record.metadata)


def filtering_estimate(record: DiveRecord, end_time_s: float,
                       config: StateSpaceConfig | None = None,
                       prior: CurrentProfile | None = None, *,
                       datum: tuple[float, float] | None = None) -> DiveSolution:
    """The batch solution given only the data up to `end_time_s`: its last track node is
    the filtering estimate of the state at the newest epoch (what a causal estimator
    can know at that time)."""
    return solve_state_space(truncate_record(record, end_time_s), config, prior, datum=datum)
