"""Figures of a post-dive solution (matplotlib, imported only when a figure is drawn).

`plot_solution` draws, side by side: east and north current against depth for each
profile with its 95 % band, and the track (north against east) with its 95 % band at a
few points, against the dead-reckoning baselines (and the truth when given).
"""

from __future__ import annotations

from pathlib import Path

from .errors import DataFileError

_COLOURS = {"descent": "tab:blue", "ascent": "tab:red", "combined": "tab:purple"}


def plot_solution(solution, path, *, baselines=None, truth=None, compare=None,
                  note: str = "") -> None:
    """Write a PNG of `solution` (a DiveSolution) to `path`.

    Args:
        baselines: optional mapping label -> Track (e.g. dead reckoning) drawn on the
            track panel.
        truth: optional DiveTruth: the true profiles and track are drawn in black.
        compare: optional second DiveSolution (the consistency check): its profiles and
            track are drawn dashed in brown.
        note: a line added to the title (e.g. the consistency figures).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .estimators.skill import Z95, true_positions

    fig, (ax_u, ax_v, ax_t) = plt.subplots(1, 3, figsize=(14, 6),
                                           gridspec_kw={"width_ratios": [1, 1, 1.4]})
    for prof in solution.profiles:
        colour = _COLOURS.get(prof.label, "tab:green")
        for ax, vel, std in ((ax_u, prof.velocity_east_m_s, prof.std_east_m_s),
                             (ax_v, prof.velocity_north_m_s, prof.std_north_m_s)):
            ax.fill_betweenx(prof.depth_m, vel - Z95 * std, vel + Z95 * std, color=colour,
                             alpha=0.25, linewidth=0)
            ax.plot(vel, prof.depth_m, color=colour, label=prof.label)
    for prof in (compare.profiles if compare is not None else ()):
        for ax, vel in ((ax_u, prof.velocity_east_m_s), (ax_v, prof.velocity_north_m_s)):
            ax.plot(vel, prof.depth_m, color="tab:brown", linestyle="--",
                    label=f"{compare.method} {prof.label}")
    if truth is not None:
        for leg, style in (("descent", "-"), ("ascent", "--")):
            ax_u.plot(getattr(truth, f"{leg}_velocity_east_m_s"), truth.profile_depth_m,
                      "k" + style, linewidth=0.8, label=f"true {leg}")
            ax_v.plot(getattr(truth, f"{leg}_velocity_north_m_s"), truth.profile_depth_m,
                      "k" + style, linewidth=0.8, label=f"true {leg}")
    for ax, name in ((ax_u, "east"), (ax_v, "north")):
        ax.invert_yaxis()
        ax.set_xlabel(f"{name} current (m/s)")
        ax.set_ylabel("depth (m)")
        ax.grid(alpha=0.3)
    ax_u.legend(loc="lower right", fontsize="small")

    track = solution.track
    ax_t.plot(track.east_m, track.north_m, color="tab:purple", label=solution.method)
    every = max(1, track.time_s.size // 12)
    for j in range(0, track.time_s.size, every):
        ax_t.add_patch(matplotlib.patches.Ellipse(
            (track.east_m[j], track.north_m[j]), 2 * Z95 * track.east_std_m[j],
            2 * Z95 * track.north_std_m[j], fill=False, color="tab:purple", alpha=0.5))
    for (label, base), colour in zip((baselines or {}).items(),
                                     ("tab:orange", "tab:green", "tab:gray")):
        ax_t.plot(base.east_m, base.north_m, color=colour, linestyle="--", label=label)
    if compare is not None:
        ax_t.plot(compare.track.east_m, compare.track.north_m, color="tab:brown",
                  linestyle="--", label=compare.method)
    if truth is not None:
        te, tn = true_positions(truth, truth.time_s, solution.datum_latitude_deg,
                                solution.datum_longitude_deg)
        ax_t.plot(te, tn, "k", linewidth=0.8, label="truth")
    ax_t.plot([0.0], [0.0], "k^", label="pre-dive fix")
    ax_t.set_xlabel("east of the pre-dive fix (m)")
    ax_t.set_ylabel("north (m)")
    ax_t.set_aspect("equal", adjustable="datalim")
    ax_t.grid(alpha=0.3)
    ax_t.legend(fontsize="small")
    fig.suptitle(f"{solution.method}: status {solution.status.value}, TTW scale "
                 f"{solution.ttw_scale:.3f}, ADCP residual "
                 f"{solution.adcp_residual_rms_m_s * 100:.1f} cm/s"
                 + (f"\n{note}" if note else ""))
    fig.tight_layout()
    path = Path(path)
    try:
        fig.savefig(path, dpi=110)
    except OSError as exc:
        raise DataFileError(path, f"cannot write the figure: {exc}") from exc
    finally:
        plt.close(fig)
