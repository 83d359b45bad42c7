"""Skill on real dives without ground truth: k-fold cross validation over whole ADCP
ensembles, the ADCP noise floor it is compared with, and the per-dive choice of the
regularisation and TTW weights by that CV (docs/method.md section 13).

- `cross_validate`: the ensembles' time nodes are dealt into `n_folds` folds in time
  order (node i -> fold i mod n_folds); each fold's ADCP rows are removed (their sigma
  multiplied by HOLD_OUT) and the fit without them predicts their cells' relative
  velocity. The other rows keep the weights of the full fit (the Huber weights of its
  IRLS, which have seen the held-out cells: a small optimism): one solve per fold. The
  cells enter no other row, so nothing else of a held-out ensemble is seen (a test
  checks it). The held-out residuals split into each ensemble's mean
  (the glider velocity, which must be predicted from the neighbours) and the cells'
  deviations from it (the profile's shape at that time).
- `adcp_noise_floor` (`repeat_noise`): the cell noise from consecutive ensembles seeing
  the same water (cells at the same depth ~1 min apart, the change of the glider
  velocity removed); `within_ensemble_floor`: what the within-ensemble CV residual
  would be with that noise alone. The second differences of neighbouring cells
  (`second_difference_noise`, the earlier floor) miss the errors correlated along the
  beam and are low.
- `tune`: the candidate settings (`TUNE_GRID`) with the lowest CV ADCP RMS.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np

from ..dive import DiveRecord
from ..errors import EstimationError
from . import grids
from .least_squares import LeastSquaresProblem, solve_least_squares

#: Factor on a held-out row's sigma: its weight (1e-12 of the others') is nil.
HOLD_OUT = 1.0e6

METHODS = ("inverse", "inverse2", "statespace")

#: `tune`'s candidates per method: the profile regularisation and the TTW rows' sigma
#: (m/s), each around its default (x 1/4 .. x 4 for the smoothness, x 1/2 .. x 2 for the
#: TTW sigma); every combination is tried.
TUNE_GRID = {
    "inverse": {"ocean_smoothness_m_s": (0.00125, 0.005, 0.02),
                "ttw_noise_m_s": (0.01, 0.02, 0.04)},
    "statespace": {"profile_difference_m_s": (0.005, 0.02, 0.08),
                   "ttw_model_error_m_s": (0.02, 0.04, 0.08)},
}
TUNE_GRID["inverse2"] = TUNE_GRID["inverse"]


def second_difference_noise(record: DiveRecord) -> float:
    """One-sigma cell noise per component (m/s) from second differences of neighbouring
    valid cells within each ensemble, E|d2|^2 = 2 components x 6 sigma^2 for independent
    errors (a linear shear cancels); NaN without three valid cells in a row. On the
    shared dives the errors are correlated over several cells (the implied sigma falls
    with the order of the difference), so this is low: a diagnostic, not the floor."""
    u = record.cell_velocity_east_m_s + 1j * record.cell_velocity_north_m_s
    if u.ndim != 2 or u.shape[1] < 3:
        return math.nan
    d2 = u[:, 2:] - 2.0 * u[:, 1:-1] + u[:, :-2]
    d2 = d2[np.isfinite(d2)]
    return float(np.sqrt(np.mean(np.abs(d2) ** 2) / 12.0)) if d2.size else math.nan


#: `repeat_noise` pairs a cell of one ensemble with the next ensemble's cell at most
#: this far away in depth (m; a quarter of the usual 2 m cell): a shear of 0.01 1/s then
#: adds at most 5 mm/s.
REPEAT_MATCH_M = 0.5


def repeat_noise(record: DiveRecord) -> float:
    """One-sigma cell noise per component (m/s) from consecutive ensembles seeing the same
    water: each cell of ensemble e + 1 paired with the cell of ensemble e nearest in depth
    (within REPEAT_MATCH_M; consecutive in the record whatever the time between them, so
    also across a gap in the ensembles or the bottom turn), the pairs' differences minus
    their ensemble pair's mean (the change of the glider velocity), sigma^2 =
    E|d - mean d|^2 / (4 (1 - 1/n)) over pairs of ensembles with n >= 2 such cells. It
    holds every error a fresh ensemble brings (correlated along the beam or not) and the
    change of the water in ~1 min, so it is what the cells' deviations from their
    ensemble's mean can be predicted to from the neighbours: the floor of the
    within-ensemble CV residual. NaN without pairs."""
    u = record.cell_velocity_east_m_s + 1j * record.cell_velocity_north_m_s
    z = record.cell_depth_m
    if u.ndim != 2 or u.shape[0] < 2:
        return math.nan
    valid = np.isfinite(u) & np.isfinite(z)
    total, dof = 0.0, 0.0
    for e in range(u.shape[0] - 1):
        a_ok, b_ok = valid[e], valid[e + 1]
        if a_ok.sum() < 2 or b_ok.sum() < 2:
            continue
        za, ua = z[e][a_ok], u[e][a_ok]
        zb, ub = z[e + 1][b_ok], u[e + 1][b_ok]
        nearest = np.abs(zb[:, None] - za[None, :]).argmin(axis=1)
        match = np.abs(zb - za[nearest]) <= REPEAT_MATCH_M
        n = int(match.sum())
        if n < 2:
            continue
        d = ub[match] - ua[nearest[match]]
        total += float(np.sum(np.abs(d - d.mean()) ** 2))
        dof += n - 1.0
    return math.sqrt(total / (4.0 * dof)) if dof else math.nan


def adcp_noise_floor(record: DiveRecord) -> float:
    """The ADCP noise floor (m/s per component): `repeat_noise`."""
    return repeat_noise(record)


def within_ensemble_floor(record: DiveRecord, sigma_m_s: float | None = None) -> float:
    """RMS per component (m/s) of the cells' deviations from their ensemble's mean that
    independent cell errors of `sigma_m_s` (default `repeat_noise`) alone give: an
    ensemble of n valid cells keeps (n - 1) sigma^2 of its n sigma^2."""
    sigma = repeat_noise(record) if sigma_m_s is None else sigma_m_s
    n = np.isfinite(record.cell_velocity_east_m_s + 1j * record.cell_velocity_north_m_s
                    ).sum(axis=1).astype(float)
    n = n[n >= 1]
    if not n.size or not math.isfinite(sigma):
        return math.nan
    return float(sigma * math.sqrt((n - 1.0).sum() / n.sum()))


@dataclasses.dataclass(frozen=True)
class CrossValidation:
    """Held-out ADCP residuals of a dive (m/s per component, RMS over the cells): the
    total, the held-out ensembles' means and the cells' deviations from them."""

    rms_m_s: float
    ensemble_mean_rms_m_s: float
    within_ensemble_rms_m_s: float
    n_cells: int


def ensemble_folds(ensemble_of_row, n_folds: int) -> np.ndarray:
    """Fold of each row: its ensemble's (or time node's) rank in time order, mod n_folds."""
    _, rank = np.unique(np.asarray(ensemble_of_row), return_inverse=True)
    return rank % n_folds


def held_out_residuals(problem: LeastSquaresProblem, rows: np.ndarray, folds: np.ndarray,
                       solve=solve_least_squares) -> np.ndarray:
    """(len(rows), 2) residuals A x - d of `rows` (row indices of `problem`), each from
    the fit with its fold held out, in the problem's data units."""
    rows = np.asarray(rows, dtype=np.int64)
    out = np.full((rows.size, 2), math.nan)
    for f in np.unique(folds):
        held = rows[folds == f]
        sigma = problem.sigma.copy()
        sigma[held] *= HOLD_OUT
        fitted = dataclasses.replace(problem, sigma=sigma)
        out[folds == f] = fitted.residuals(solve(fitted))[held]
    return out


def held_out_adcp_residuals(method: str, record: DiveRecord, config=None,
                            n_folds: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """(time node s of each ADCP row, (rows, 2) held-out residuals model - cell in m/s,
    east and north) of estimator `method` with `config` on `record` (module docstring).
    The folds are dealt by time node, not by ensemble: ensembles stamped within
    grids.CLOSE_STAMP_S share a node (its glider velocity), so they are held out together
    (a near-duplicate left in would predict its twin)."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r} (known: {', '.join(METHODS)})")
    if not (isinstance(n_folds, int) and n_folds >= 2):
        raise ValueError(f"n_folds must be an integer >= 2, got {n_folds!r}")
    if method == "statespace":
        from .statespace import StateSpaceConfig, fitted_state_space_problem

        config = StateSpaceConfig() if config is None else config
        problem, adcp, ensemble = fitted_state_space_problem(record, config)
        units = config.adcp_cell_noise_m_s          # whitened rows
    else:
        from .inverse import fitted_inverse_system

        system, problem = fitted_inverse_system(record, config,
                                                two_profiles=method == "inverse2")
        adcp, ensemble, units = system.adcp_rows, system.inputs.cell_ensemble, 1.0
    rows = np.arange(adcp.start, adcp.stop)
    node_time_s = grids.merge_close_times(record.ensemble_time_s)[np.asarray(ensemble,
                                                                             np.int64)]
    if rows.size == 0:
        return node_time_s, np.zeros((0, 2))
    if np.unique(node_time_s).size < n_folds:   # not n_folds folds: no CV (NaN)
        return node_time_s, np.full((rows.size, 2), math.nan)
    r = held_out_residuals(problem, rows, ensemble_folds(node_time_s, n_folds)) * units
    return node_time_s, r


def cross_validate(method: str, record: DiveRecord, config=None,
                   n_folds: int = 5) -> CrossValidation:
    """`CrossValidation` of estimator `method` with `config` on `record`
    (`held_out_adcp_residuals`; the ensemble means are those of each time node); NaN
    with no ADCP row or fewer ensembles (time nodes) than folds. Raises EstimationError
    when the estimator cannot fit the dive at all (the inverse's too few ensembles)."""
    node_time_s, r = held_out_adcp_residuals(method, record, config, n_folds)
    if r.shape[0] == 0:
        return CrossValidation(math.nan, math.nan, math.nan, 0)
    _, which, count = np.unique(node_time_s, return_inverse=True, return_counts=True)
    mean = np.stack([np.bincount(which, weights=r[:, c]) / count for c in (0, 1)], axis=1)
    rms = lambda x: float(np.sqrt(np.mean(x ** 2)))  # noqa: E731
    return CrossValidation(rms(r), rms(mean[which]), rms(r - mean[which]), int(r.shape[0]))


def cv_adcp_rms(method: str, record: DiveRecord, config=None, n_folds: int = 5) -> float:
    """The CV ADCP RMS (m/s per component) of estimator `method` with `config` on
    `record` (`cross_validate`)."""
    return cross_validate(method, record, config, n_folds).rms_m_s


@dataclasses.dataclass(frozen=True)
class Tuning:
    """`tune`'s outcome: the chosen config, its CV ADCP RMS (m/s) and every candidate
    tried as (settings changed, CV ADCP RMS m/s)."""

    config: object
    cv_adcp_rms_m_s: float
    candidates: tuple


def tune(method: str, record: DiveRecord, config=None, n_folds: int = 5,
         grid: dict | None = None) -> Tuning:
    """The combination of `grid` (default `TUNE_GRID[method]`: setting -> candidate
    values) applied to `config` with the lowest CV ADCP RMS on `record`; a candidate
    whose CV is not finite (or that cannot be fitted) is never chosen, and with none
    finite `config` is kept (a dive with too few ensembles then solves as without
    tuning)."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r} (known: {', '.join(METHODS)})")
    if config is None:
        if method == "statespace":
            from .statespace import StateSpaceConfig as default
        else:
            from .inverse import InverseConfig as default
        config = default()
    grid = TUNE_GRID[method] if grid is None else grid
    names = list(grid)
    tried, best = [], (math.inf, config)
    for values in itertools.product(*(grid[n] for n in names)):
        changed = dict(zip(names, values))
        candidate = config.replace(**changed)
        try:
            score = cv_adcp_rms(method, record, candidate, n_folds)
        except EstimationError:     # too few ensembles or TTW samples to fit at all
            score = math.nan
        tried.append((changed, score))
        if math.isfinite(score) and score < best[0]:
            best = (score, candidate)
    score = best[0] if math.isfinite(best[0]) else math.nan
    return Tuning(best[1], score, tuple(tried))
