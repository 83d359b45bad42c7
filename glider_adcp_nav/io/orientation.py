"""Is the ADCP looking up or down? Two witnesses per dive and one rule per mission.

The basestation files do not record the orientation (docs/seaglider.md, "Orientation"):

- `cell_consistency_test` needs no surface: the same water seen from several glider
  depths agrees only when the cells are placed with the right geometry; a quick robust
  fit (ocean velocity per depth bin and leg, minus one glider velocity per ensemble) is
  made under both geometries and their residual scales compared.
- `infer_orientation` (the surface-echo test): cells that would lie above the sea
  surface are scrambled only if the instrument really looks up.
- `decide_orientation` combines them; `mission_orientations` makes one glider's dives
  agree: an undecided dive inherits its mission's orientation, a contradiction is an
  error naming the dives.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sparse
import scipy.sparse.linalg as sparse_linalg

from ..errors import DataFileError
from ..qc import AdcpQcConfig, qc_cells

#: Surface-echo test: the roughness ratio above which the instrument looks up, below
#: which it looks down (in between: undecided), and the evidence needed.
ORIENTATION_UP_RATIO = 3.0
ORIENTATION_DOWN_RATIO = 2.0
ORIENTATION_MIN_CELLS = 20

#: Cell-consistency test: depth bin of the quick fit (m), the residual-scale ratio
#: (wrong geometry / right geometry) needed to decide, and the degrees of freedom needed.
#: The bin (of 1, 2, 4 m) is chosen leaving one mission out: each pair of missions picks
#: 1 m, and the held-out dives' ratios are 1.21-1.87 on the right side (docs/seaglider.md,
#: `bench/bench_mission.py --orientation-cv`); the 1.1 margin was fixed beforehand.
CONSISTENCY_BIN_M = 1.0
CONSISTENCY_RATIO = 1.1
CONSISTENCY_MIN_DOF = 40
_HUBER_K = 1.5
_IRLS_PASSES = 4


@dataclass(frozen=True)
class OrientationDecision:
    """One dive's verdict: `up_looking` (None = undecided) and the evidence sentence."""

    up_looking: bool | None
    evidence: str

    @property
    def label(self) -> str:
        return {True: "up", False: "down", None: "undecided"}[self.up_looking]


def cell_depths_m(glider_depth_m, cell_range_m, pitch_deg, roll_deg, up_looking: bool):
    """(m, c) cell depths: glider depth -/+ range * cos(pitch) cos(roll) (up/down)."""
    tilt = np.cos(np.radians(pitch_deg)) * np.cos(np.radians(roll_deg))
    sign = 1.0 if up_looking else -1.0
    return (np.asarray(glider_depth_m, float)[:, None]
            - sign * np.asarray(cell_range_m, float)[None, :] * tilt[:, None])


def infer_orientation(glider_depth_m, cell_range_m, pitch_deg, roll_deg, vel_e, vel_n,
                      vel_u) -> tuple[bool | None, str]:
    """Surface-echo test: (up_looking or None if undecided, evidence sentence).

    Roughness of a cell = |its velocity minus the mean of its two neighbours| (3-D).
    Compares the median roughness of the cells that would lie above the surface (by
    more than 1 m) if the instrument looked up with that of the cells that would lie
    in the water (deeper than 1 m).
    """
    zup = cell_depths_m(glider_depth_m, cell_range_m, pitch_deg, roll_deg, True)

    def rough(x):
        out = np.full(x.shape, np.nan)
        out[:, 1:-1] = x[:, 1:-1] - 0.5 * (x[:, :-2] + x[:, 2:])
        return out

    r = np.sqrt(rough(vel_e) ** 2 + rough(vel_n) ** 2 + rough(vel_u) ** 2)
    above = r[(zup < -1.0) & np.isfinite(r)]
    water = r[(zup > 1.0) & np.isfinite(r)]
    if above.size < ORIENTATION_MIN_CELLS or water.size < ORIENTATION_MIN_CELLS:
        return None, (f"surface-echo test undecided: {above.size} cells would be above "
                      f"the surface (need {ORIENTATION_MIN_CELLS})")
    ratio = float(np.median(above) / max(np.median(water), 1e-6))
    text = (f"surface-echo test: roughness ratio {ratio:.2f} over {above.size} cells "
            f"(up if > {ORIENTATION_UP_RATIO}, down if < {ORIENTATION_DOWN_RATIO})")
    if ratio > ORIENTATION_UP_RATIO:
        return True, text
    if ratio < ORIENTATION_DOWN_RATIO:
        return False, text
    return None, text + ": undecided"


def _residual_scale(cell_depth, vel_e, vel_n, leg) -> tuple[float, int]:
    """Robust residual scale (m/s) and degrees of freedom of the fit
    cell velocity = ocean(leg, depth bin) - glider(ensemble), Huber-reweighted."""
    ok = np.isfinite(vel_e) & np.isfinite(vel_n) & np.isfinite(cell_depth)
    m, c = vel_e.shape
    ensemble = np.broadcast_to(np.arange(m)[:, None], (m, c))[ok]
    bins = np.floor(cell_depth[ok] / CONSISTENCY_BIN_M).astype(np.int64)
    bins -= bins.min(initial=0)
    leg_bins = np.broadcast_to(leg[:, None], (m, c))[ok] * (bins.max(initial=0) + 1) + bins
    _, ocean_col = np.unique(leg_bins, return_inverse=True)
    n, n_ocean = int(ok.sum()), int(ocean_col.max(initial=-1)) + 1
    _, ens_col = np.unique(ensemble, return_inverse=True)
    n_glider = int(ens_col.max(initial=-1)) + 1
    dof = n - n_ocean - n_glider + 1  # one velocity common to ocean and glider is free
    if dof < CONSISTENCY_MIN_DOF:
        return np.nan, dof
    rows = np.arange(n)
    design = sparse.csr_matrix(
        (np.r_[np.ones(n), -np.ones(n)], (np.r_[rows, rows],
                                          np.r_[ocean_col, n_ocean + ens_col])),
        shape=(n, n_ocean + n_glider))
    y = np.column_stack([vel_e[ok], vel_n[ok]])
    weight = np.ones(n)
    ridge = 1e-6 * sparse.identity(n_ocean + n_glider)  # fixes the free common velocity
    for _ in range(_IRLS_PASSES):
        normal = (design.T @ sparse.diags(weight) @ design + ridge).tocsc()
        x = sparse_linalg.splu(normal).solve(np.asarray(design.T @ (weight[:, None] * y)))
        residual = np.hypot(*(y - design @ x).T)
        scale = 1.4826 * float(np.median(residual))
        weight = np.minimum(1.0, _HUBER_K * scale / np.maximum(residual, 1e-12))
    return scale, dof


def cell_consistency_test(glider_depth_m, cell_range_m, pitch_deg, roll_deg, vel_e, vel_n,
                          qc: AdcpQcConfig | None = None) -> tuple[bool | None, str]:
    """Cell self-consistency: (up_looking or None if undecided, evidence sentence).

    Uses the cells that pass QC under both geometries and lie deeper than 1 m under
    the up-looking one (the same observations for both fits). Descent and ascent (split
    at the deepest ensemble) get separate ocean profiles.
    """
    qc = qc or AdcpQcConfig()
    zg = np.asarray(glider_depth_m, float)
    vel_e, vel_n = np.asarray(vel_e, float), np.asarray(vel_n, float)
    z_up = cell_depths_m(zg, cell_range_m, pitch_deg, roll_deg, True)
    z_down = cell_depths_m(zg, cell_range_m, pitch_deg, roll_deg, False)
    common = dict(cell_range_m=cell_range_m, velocity_east_m_s=vel_e,
                  velocity_north_m_s=vel_n, velocity_up_m_s=np.zeros_like(vel_e),
                  pitch_rad=np.radians(pitch_deg), roll_rad=np.radians(roll_deg),
                  glider_depth_m=zg, glider_up_velocity_m_s=np.full(zg.shape, np.nan))
    keep_up, _ = qc_cells(qc, cell_depth_m=z_up, up_looking=True, **common)
    keep_down, _ = qc_cells(qc, cell_depth_m=z_down, up_looking=False, **common)
    keep = keep_up & keep_down & (z_up > 1.0)
    ve, vn = np.where(keep, vel_e, np.nan), np.where(keep, vel_n, np.nan)
    leg = (np.arange(zg.size) > int(np.nanargmax(zg))).astype(np.int64) if zg.size else zg
    scale_up, dof = _residual_scale(z_up, ve, vn, leg)
    scale_down, _ = _residual_scale(z_down, ve, vn, leg)
    if not (np.isfinite(scale_up) and np.isfinite(scale_down)) or scale_up <= 0:
        return None, (f"cell-consistency test undecided: {dof} degrees of freedom "
                      f"(need {CONSISTENCY_MIN_DOF})")
    ratio = scale_down / scale_up
    text = (f"cell-consistency test: residual ratio down/up {ratio:.2f} over {int(keep.sum())} "
            f"cells (up if > {CONSISTENCY_RATIO}, down if < {1 / CONSISTENCY_RATIO:.2f})")
    if ratio > CONSISTENCY_RATIO:
        return True, text
    if ratio < 1.0 / CONSISTENCY_RATIO:
        return False, text
    return None, text + ": undecided"


def decide_orientation(glider_depth_m, cell_range_m, pitch_deg, roll_deg, vel_e, vel_n,
                       vel_u, qc: AdcpQcConfig | None = None) -> OrientationDecision:
    """Both witnesses: decided when at least one decides and none contradicts it."""
    cells = cell_consistency_test(glider_depth_m, cell_range_m, pitch_deg, roll_deg,
                                  vel_e, vel_n, qc)
    echo = infer_orientation(glider_depth_m, cell_range_m, pitch_deg, roll_deg, vel_e,
                             vel_n, vel_u)
    verdicts = {v for v, _ in (cells, echo) if v is not None}
    evidence = f"{cells[1]}; {echo[1]}"
    if len(verdicts) == 1:
        return OrientationDecision(verdicts.pop(), evidence)
    if verdicts:
        evidence += " (the two tests disagree)"
    return OrientationDecision(None, evidence)


def mission_orientations(decisions) -> dict[str, tuple[str, str]]:
    """One orientation per glider: {dive name: ("up"|"down", source sentence)}.

    `decisions`: iterable of (dive name, glider id, OrientationDecision). Dives decided
    on their own keep their evidence; undecided dives inherit the orientation of their
    glider's decided dives. Raises DataFileError naming the dives when one glider's
    dives disagree, or when none of a glider's dives is decided.
    """
    by_glider: dict[str, list] = {}
    for name, glider, decision in decisions:
        by_glider.setdefault(glider, []).append((str(name), decision))
    out = {}
    for glider, dives in by_glider.items():
        up = [n for n, d in dives if d.up_looking is True]
        down = [n for n, d in dives if d.up_looking is False]
        short = {n: Path(n).name for n, _ in dives}
        if up and down:
            raise DataFileError(Path(up[0]).parent, (
                f"glider {glider or '?'}: ADCP orientation contradicts itself: up on "
                f"{', '.join(short[n] for n in up)}, down on "
                f"{', '.join(short[n] for n in down)}; pass --adcp-orientation up|down"))
        if not (up or down):
            names = ", ".join(short[n] for n, _ in dives)
            raise DataFileError(names, (
                f"cannot tell whether the ADCP looks up or down on any dive of glider "
                f"{glider or '?'} ({dives[0][1].evidence}); pass --adcp-orientation "
                "up|down"))
        label, witnesses = ("up", up) if up else ("down", down)
        for name, decision in dives:
            if decision.up_looking is None:
                out[name] = (label, f"mission: as {len(witnesses)} other dive(s) of glider "
                                    f"{glider or '?'} "
                                    f"({', '.join(short[n] for n in witnesses[:3])}"
                                    f"{', ...' if len(witnesses) > 3 else ''}); "
                                    f"{decision.evidence}")
            else:
                out[name] = (label, decision.evidence)
    return out
