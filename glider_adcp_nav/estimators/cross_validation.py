"""Skill on real dives without ground truth: k-fold cross validation over whole ADCP
ensembles, and the ADCP noise floor it should be compared with (docs/method.md
section 13).

- `cv_adcp_rms`: the ensembles are dealt into `n_folds` folds in time order
  (ensemble i -> fold i mod n_folds); each fold's ADCP rows are removed (their sigma
  multiplied by HOLD_OUT) and the fit without them predicts their cells' relative
  velocity. The held-out residuals' RMS per component (m/s) is the CV ADCP RMS. The
  other rows keep the weights of the full fit (the Huber weights of its IRLS): one
  solve per fold, the same factorisation path as the estimator.
- `adcp_noise_floor`: the within-ensemble scatter of the cells, from second
  differences of neighbouring valid cells (var = 6 sigma^2 for independent errors; a
  linear shear cancels): what no estimator can beat. Neighbouring cells' errors are
  correlated a little (overlapping pulses), so the floor is, if anything, low.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..dive import DiveRecord
from .least_squares import LeastSquaresProblem, solve_least_squares

#: Factor on a held-out row's sigma: its weight (1e-12 of the others') is nil.
HOLD_OUT = 1.0e6

METHODS = ("inverse", "inverse2", "statespace")


def adcp_noise_floor(record: DiveRecord) -> float:
    """One-sigma cell noise per component (m/s) from second differences of neighbouring
    valid cells within each ensemble; NaN when no ensemble has three valid cells in a
    row."""
    u = record.cell_velocity_east_m_s + 1j * record.cell_velocity_north_m_s
    if u.ndim != 2 or u.shape[1] < 3:
        return math.nan
    d2 = u[:, 2:] - 2.0 * u[:, 1:-1] + u[:, :-2]
    d2 = d2[np.isfinite(d2)]
    if not d2.size:
        return math.nan
    # E|d2|^2 = 2 components * 6 sigma^2
    return float(np.sqrt(np.mean(np.abs(d2) ** 2) / 12.0))


def ensemble_folds(ensemble_of_row, n_folds: int) -> np.ndarray:
    """Fold of each row: its ensemble's rank in time order, mod n_folds."""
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


def cv_adcp_rms(method: str, record: DiveRecord, config=None, n_folds: int = 5) -> float:
    """The CV ADCP RMS (m/s per component) of estimator `method` with `config` on
    `record` (module docstring)."""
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
    if rows.size == 0:
        return math.nan
    r = held_out_residuals(problem, rows, ensemble_folds(ensemble, n_folds)) * units
    return float(np.sqrt(np.mean(r ** 2)))
