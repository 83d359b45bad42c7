"""Figures of post-dive solutions (matplotlib, imported only when a figure is drawn).

`plot_solution` draws, side by side: east and north current against depth for each
profile with its 95 % band, and the track (north against east) with its 95 % band at a
few points, against the dead-reckoning baselines (and the truth when given), with the
reference profiles (the file's APL-UW ones), the basestation DAC and the post-dive fix
when given. `plot_dive` adds those from what the reader loaded and titles the figure
with glider, dive and date. `plot_mission_section` draws u and v (time x depth) from a
mission file (`glider_adcp_nav.io.products.write_mission_netcdf`).
"""

from __future__ import annotations

import itertools
from pathlib import Path

from .errors import DataFileError

_COLOURS = {"descent": "tab:blue", "ascent": "tab:red", "combined": "tab:purple"}


def plot_solution(solution, path, *, baselines=None, truth=None, title=None,
                  references=None, dac_m_s=None, post_dive_fix_m=None) -> None:
    """Write a PNG of `solution` (a DiveSolution) to `path`.

    Args:
        baselines: optional mapping label -> Track (e.g. dead reckoning) drawn on the
            track panel.
        truth: optional DiveTruth: the true profiles and track are drawn in black.
        title: first line of the title (e.g. glider, dive and date).
        references: optional mapping label -> (depth_m, east_m_s, north_m_s) drawn
            dotted on the profile panels (e.g. the APL-UW profiles of the file).
        dac_m_s: optional mapping label -> (east, north) dive-averaged currents, drawn
            as vertical lines on the profile panels.
        post_dive_fix_m: optional (east, north) of the post-dive GPS fix, m from the
            datum, marked on the track panel.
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
    if truth is not None:
        for leg, style in (("descent", "-"), ("ascent", "--")):
            ax_u.plot(getattr(truth, f"{leg}_velocity_east_m_s"), truth.profile_depth_m,
                      "k" + style, linewidth=0.8, label=f"true {leg}")
            ax_v.plot(getattr(truth, f"{leg}_velocity_north_m_s"), truth.profile_depth_m,
                      "k" + style, linewidth=0.8, label=f"true {leg}")
    for (label, (z, east, north)), colour in zip((references or {}).items(),
                                                 ("0.35", "tab:olive", "tab:cyan")):
        ax_u.plot(east, z, ":", color=colour, label=label)
        ax_v.plot(north, z, ":", color=colour, label=label)
    styles = itertools.cycle(zip(("-.", (0, (1, 3)), "--"),
                                 ("tab:brown", "tab:gray", "tab:purple")))
    for (label, (east, north)), (style, color) in zip((dac_m_s or {}).items(), styles):
        ax_u.axvline(east, color=color, linestyle=style, linewidth=1, label=label)
        ax_v.axvline(north, color=color, linestyle=style, linewidth=1, label=label)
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
    if truth is not None:
        te, tn = true_positions(truth, truth.time_s, solution.datum_latitude_deg,
                                solution.datum_longitude_deg)
        ax_t.plot(te, tn, "k", linewidth=0.8, label="truth")
    ax_t.plot([0.0], [0.0], "k^", label="pre-dive fix")
    if post_dive_fix_m is not None:
        ax_t.plot([post_dive_fix_m[0]], [post_dive_fix_m[1]], "r*", markersize=12,
                  label="post-dive fix")
    ax_t.set_xlabel("east of the pre-dive fix (m)")
    ax_t.set_ylabel("north (m)")
    ax_t.set_aspect("equal", adjustable="datalim")
    ax_t.grid(alpha=0.3)
    ax_t.legend(fontsize="small")
    fig.suptitle((f"{title}\n" if title else "")
                 + f"{solution.method}: status {solution.status.value}, TTW scale "
                 f"{solution.ttw_scale:.3f}, ADCP residual "
                 f"{solution.adcp_residual_rms_m_s * 100:.1f} cm/s")
    fig.tight_layout()
    _save(fig, path)


def _save(fig, path) -> None:
    import matplotlib.pyplot as plt

    path = Path(path)
    try:
        fig.savefig(path, dpi=110)
    except OSError as exc:
        raise DataFileError(path, f"cannot write the figure: {exc}") from exc
    finally:
        plt.close(fig)


def dive_title(metadata, time_s) -> str:
    """"glider SG171 dive 100, 2024-05-01 12:00 UTC" from a record's metadata."""
    from datetime import datetime, timezone

    glider, dive = metadata.get("glider", ""), metadata.get("dive",
                                                            metadata.get("dive_number", ""))
    when = datetime.fromtimestamp(float(time_s), timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    who = " ".join(p for p in (f"glider SG{glider}" if glider else "",
                               f"dive {dive}" if dive else "") if p)
    name = metadata.get("source_file", "")
    return ", ".join(p for p in (who or name or "dive", when))


def plot_dive(solution, loaded, path, *, truth=None, compare=None, note: str = "") -> None:
    """`plot_solution` of a dive as read (`glider_adcp_nav.io.load.LoadedDive`): the
    dead-reckoning baselines, the file's APL-UW profiles, the basestation and GPS DACs
    and the post-dive fix when the input has them, and a title naming the dive.
    `compare`: a second DiveSolution (the consistency check) whose profiles and track
    are drawn too; `note`: a further title line (its figures)."""
    import math

    from .errors import GliderAdcpNavError
    from .estimators import baselines
    from .geodesy import LocalTangentPlane

    record = loaded.record
    tracks = {"dead reckoning (model TTW)": baselines.dead_reckon_model_only(record)}
    dacs, post_fix = {}, None
    pre, post = record.pre_dive_fix, record.post_dive_fix
    if pre is not None and post is not None:
        try:
            dac = baselines.dive_averaged_current(record)
        except GliderAdcpNavError:
            dac = None
        if dac is not None:
            tracks["dead reckoning + DAC"] = baselines.dead_reckon_with_dac(record, *dac)
            dacs["DAC (GPS - model TTW)"] = dac
        if math.isfinite(solution.datum_latitude_deg):
            plane = LocalTangentPlane(solution.datum_latitude_deg,
                                      solution.datum_longitude_deg)
            post_fix = plane.to_enu(post.latitude_deg, post.longitude_deg)
    from .estimators.consistency import dive_averaged_current

    try:  # the profiles' own: their ocean velocity at the glider, time mean under water
        own = dive_averaged_current(solution, record.submerged_interval_s)
    except GliderAdcpNavError:
        own = complex(math.nan, math.nan)
    if math.isfinite(own.real) and math.isfinite(own.imag):
        dacs[f"{solution.method} DAC"] = (own.real, own.imag)
    references = {}
    if compare is not None:
        tracks[compare.method] = compare.track
        for prof in compare.profiles:
            references[f"{compare.method} {prof.label}"] = (
                prof.depth_m, prof.velocity_east_m_s, prof.velocity_north_m_s)
    dive = loaded.seaglider
    if dive is not None:
        summary = dive.summary or {}
        bs = (summary.get("depth_avg_curr_east", math.nan),
              summary.get("depth_avg_curr_north", math.nan))
        if all(math.isfinite(v) for v in bs):
            dacs["basestation DAC"] = bs
        if dive.reference is not None:
            for leg in ("descent", "ascent"):
                references[f"APL-UW {leg}"] = dive.reference.profile(leg)
    plot_solution(solution, path, baselines=tracks, truth=truth,
                  title=dive_title(record.metadata, record.depth_time_s[0])
                  + (f"\n{note}" if note else ""),
                  references=references, dac_m_s=dacs, post_dive_fix_m=post_fix)


def section_columns(time_s, u, v):
    """(times s, u, v) of a mission section's columns, in time order: the profiles with
    a value (a dive's leg without data, stamped like its other leg, would take that
    leg's column), and in each long gap (between missions, a lost dive) two blank
    columns, one typical spacing after the profile before it and one before the profile
    after it, so that with "nearest" shading no profile is stretched over the gap.
    u, v: (profile, depth) m/s."""
    import numpy as np

    keep = np.isfinite(u).any(axis=1) | np.isfinite(v).any(axis=1)
    keep |= not keep.any()  # nothing to show: the blank columns, as they are
    order = np.flatnonzero(keep)[np.argsort(time_s[keep], kind="stable")]
    time_s, u, v = time_s[order], u[order], v[order]
    if time_s.size <= 2:
        return time_s, u, v
    spacing = np.median(np.diff(time_s))
    gaps = np.flatnonzero(np.diff(time_s) > 3 * spacing)
    at = np.repeat(gaps + 1, 2)
    blank = np.full((at.size, u.shape[1]), np.nan)
    edges = np.column_stack([time_s[gaps] + spacing, time_s[gaps + 1] - spacing]).ravel()
    return (np.insert(time_s, at, edges), np.insert(u, at, blank, axis=0),
            np.insert(v, at, blank, axis=0))


#: Profiles more than this apart (s) are drawn on separate time axes, side by side
#: (missions months apart would otherwise be hairlines on one axis).
SEGMENT_GAP_S = 86400.0


def mission_segments(time_s) -> list[slice]:
    """Slices of the time-sorted `time_s` separated by gaps over SEGMENT_GAP_S."""
    import numpy as np

    cuts = np.flatnonzero(np.diff(time_s) > SEGMENT_GAP_S) + 1
    bounds = np.r_[0, cuts, len(time_s)]
    return [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]


def plot_mission_section(mission_path, path) -> None:
    """u and v against time and depth from a mission file, one column per profile;
    segments a day or more apart (several missions) side by side on their own axes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.dates as mdates
    import matplotlib.pyplot as plt
    import netCDF4
    import numpy as np

    try:
        with netCDF4.Dataset(mission_path) as ds:
            depth = np.asarray(ds["depth"][:], float)
            time_s = np.ma.filled(ds["profile_time"][:].astype(float), np.nan)
            u = np.ma.filled(ds["u"][:].astype(float), np.nan)
            v = np.ma.filled(ds["v"][:].astype(float), np.nan)
            title = str(getattr(ds, "title", "mission"))
    except (OSError, IndexError) as exc:
        raise DataFileError(mission_path, f"cannot read the mission file: {exc}") from exc
    time_s, u, v = section_columns(time_s, u, v)
    segments = mission_segments(time_s)
    finite = np.abs(np.r_[u.ravel(), v.ravel()])
    finite = finite[np.isfinite(finite)]
    limit = float(np.percentile(finite, 98)) if finite.size else 0.1
    spans = [max(float(np.ptp(time_s[s])), 1.0) for s in segments]
    widths = [max(w, 0.2 * max(spans)) for w in spans]  # a short one stays readable
    fig, axes = plt.subplots(2, len(segments), figsize=(12, 7), sharey=True,
                             squeeze=False, width_ratios=widths)
    for row, (values, name) in enumerate(((u, "u (east)"), (v, "v (north)"))):
        for col, part in enumerate(segments):
            ax = axes[row, col]
            when = mdates.date2num(time_s[part].astype("datetime64[s]"))
            mesh = ax.pcolormesh(when, depth, values[part].T, shading="nearest",
                                 cmap="RdBu_r", vmin=-limit, vmax=limit)
            locator = mdates.AutoDateLocator(minticks=2, maxticks=4)
            ax.xaxis.set_major_locator(locator)
            ax.xaxis.set_major_formatter(mdates.ConciseDateFormatter(locator))
        axes[row, 0].set_ylabel("depth (m)")
        axes[row, 0].set_title(name, loc="left", fontsize="medium")
        fig.colorbar(mesh, ax=list(axes[row]), label="m/s")
    axes[0, 0].invert_yaxis()  # (once: every axis shares it)
    for ax in axes[0]:
        ax.tick_params(labelbottom=False)
    fig.supxlabel("profile time (UTC)" + (f"; {len(segments)} segments a day or more "
                                          "apart, each on its own axis"
                                          if len(segments) > 1 else ""))
    fig.suptitle(title)
    _save(fig, path)
