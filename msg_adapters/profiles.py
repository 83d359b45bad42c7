"""Current profiles <-> sensor_msgs/PointCloud2 and std_msgs/Float64MultiArray.

Cloud (``current_profile``, ``prior_profile``, ``dive/profiles``): one point per depth
bin per profile, fields `PROFILE_FIELDS`: float32 ``depth_m``, ``u_east``, ``v_north``,
``u_std``, ``v_std`` (m/s, ocean velocity over ground, ENU; NaN = bin not constrained),
uint32 ``n_obs``, uint8 ``profile`` (index of the label in
`glider_adcp_nav.types.PROFILE_LABELS`: 0 descent, 1 ascent, 2 combined, 3 window,
4 prior). Several profiles are concatenated, each in increasing depth. The header stamp
is the newest ``time_s`` of the profiles (a reader gives every profile that time).

Table (``*/table``): the readable companion, rows = bins, columns `TABLE_COLUMNS`
(float64, ``time_s`` = the profile's own time, so the table is lossless), row-major;
``layout.dim[0]`` = ("bin", rows, rows*cols), ``layout.dim[1]`` = (comma-separated
column labels, cols, cols).
"""

from __future__ import annotations

import numpy as np

from glider_adcp_nav.types import PROFILE_LABELS, CurrentProfile

from . import fields as pc
from .convert import adapts, expect_type, float_array, header, header_time_s
from .errors import MessageAdapterError
from .topics import MAP_FRAME

PROFILE_FIELDS = ("depth_m", "u_east", "v_north", "u_std", "v_std", "n_obs", "profile")
TABLE_COLUMNS = ("time_s",) + PROFILE_FIELDS
TABLE_TYPE = "std_msgs/msg/Float64MultiArray"
_CORE = {"depth_m": "depth_m", "u_east": "velocity_east_m_s",
         "v_north": "velocity_north_m_s", "u_std": "std_east_m_s",
         "v_std": "std_north_m_s", "n_obs": "observation_count"}
_U32_MAX = 2**32 - 1


def _check_profiles(profiles) -> tuple[CurrentProfile, ...]:
    profiles = tuple(profiles)
    if not profiles or not all(isinstance(p, CurrentProfile) for p in profiles):
        raise MessageAdapterError("expected one or more CurrentProfile", reason="empty")
    for p in profiles:
        if p.observation_count.size and p.observation_count.max() > _U32_MAX:
            raise MessageAdapterError(f"observation count {p.observation_count.max()} "
                                      "exceeds uint32", reason="invalid_value")
    return profiles


def _rows(profiles) -> dict[str, np.ndarray]:
    cols = {name: np.concatenate([getattr(p, core) for p in profiles]).astype(float)
            for name, core in _CORE.items()}
    cols["profile"] = np.concatenate(
        [np.full(p.n_bins, PROFILE_LABELS.index(p.label), dtype=float) for p in profiles])
    cols["time_s"] = np.concatenate([np.full(p.n_bins, p.time_s) for p in profiles])
    return cols


def profiles_to_cloud(kit, profiles, frame_id: str = MAP_FRAME):
    """PointCloud2 of several labelled profiles (concatenated, field `profile`)."""
    from .convert import cloud_msg

    profiles = _check_profiles(profiles)
    cols = _rows(profiles)
    types = {"n_obs": pc.UINT32, "profile": pc.UINT8}
    columns = [(name, types.get(name, pc.FLOAT32), cols[name]) for name in PROFILE_FIELDS]
    stamp_s = max(p.time_s for p in profiles)
    return cloud_msg(kit, header(kit, stamp_s, frame_id), columns)


def profile_to_cloud(kit, profile: CurrentProfile, frame_id: str = MAP_FRAME):
    """PointCloud2 of one profile (its label in field `profile`)."""
    return profiles_to_cloud(kit, [profile], frame_id=frame_id)


def _split(cols: dict, times, default_label: str | None, msgtype: str):
    """Group the rows by `profile` index (order of first appearance) into profiles."""
    n = cols["depth_m"].size
    if n == 0:
        raise MessageAdapterError("no bins", reason="empty", msgtype=msgtype)
    if "profile" in cols:
        index = cols["profile"]
        valid = np.isfinite(index) & (index == np.round(index)) & (index >= 0) \
            & (index < len(PROFILE_LABELS))
        if not valid.all():
            bad = float(index[~valid][0])
            raise MessageAdapterError(f"profile index {bad!r} is not one of 0..."
                                      f"{len(PROFILE_LABELS) - 1} {PROFILE_LABELS}",
                                      reason="invalid_value", msgtype=msgtype)
        index = index.astype(int)
    else:
        if default_label not in PROFILE_LABELS:
            raise MessageAdapterError(f"no `profile` field and label {default_label!r} is "
                                      f"not one of {PROFILE_LABELS}", reason="wrong_fields",
                                      msgtype=msgtype)
        index = np.full(n, PROFILE_LABELS.index(default_label))
    _, first = np.unique(index, return_index=True)
    out = []
    for k in index[np.sort(first)]:
        rows = index == k
        out.append(CurrentProfile(
            time_s=float(times[rows][0]) if np.ndim(times) else times,
            **{core: cols[name][rows] for name, core in _CORE.items()},
            label=PROFILE_LABELS[k]))
    return tuple(out)


@adapts(pc.CLOUD_TYPE)
def profiles_from_cloud(msg, frame_id: str | None = MAP_FRAME,
                        label: str | None = None) -> tuple[CurrentProfile, ...]:
    """Profiles of a profile cloud, grouped by the `profile` field (or all rows as one
    profile labelled `label` when the cloud has no `profile` field)."""
    expect_type(msg, pc.CLOUD_TYPE)
    t = header_time_s(msg, pc.CLOUD_TYPE, frame_id)
    cols = pc.read_columns(msg, PROFILE_FIELDS[:-1], optional=("profile",))
    return _split(cols, t, label, pc.CLOUD_TYPE)


def profile_from_cloud(msg, frame_id: str | None = MAP_FRAME,
                       label: str | None = None) -> CurrentProfile:
    """The single profile of a profile cloud; a cloud of several profiles raises."""
    profiles = profiles_from_cloud(msg, frame_id=frame_id, label=label)
    if len(profiles) != 1:
        raise MessageAdapterError(f"cloud holds {len(profiles)} profiles "
                                  f"{[p.label for p in profiles]}, expected one",
                                  reason="invalid_value", msgtype=pc.CLOUD_TYPE)
    return profiles[0]


# --- readable table ----------------------------------------------------------------------

def profiles_to_table(kit, profiles):
    """Float64MultiArray table of several profiles (rows = bins, TABLE_COLUMNS)."""
    profiles = _check_profiles(profiles)
    cols = _rows(profiles)
    table = np.column_stack([cols[c] for c in TABLE_COLUMNS])
    rows, ncols = table.shape
    dim = "std_msgs/msg/MultiArrayDimension"
    layout = kit.make("std_msgs/msg/MultiArrayLayout", dim=[
        kit.make(dim, label="bin", size=rows, stride=rows * ncols),
        kit.make(dim, label=",".join(TABLE_COLUMNS), size=ncols, stride=ncols)],
        data_offset=0)
    return kit.make(TABLE_TYPE, layout=layout, data=table.reshape(-1))


def profile_to_table(kit, profile: CurrentProfile):
    """Float64MultiArray table of one profile."""
    return profiles_to_table(kit, [profile])


@adapts(TABLE_TYPE)
def profiles_from_table(msg) -> tuple[CurrentProfile, ...]:
    expect_type(msg, TABLE_TYPE)
    dims = list(msg.layout.dim)
    if len(dims) != 2:
        raise MessageAdapterError(f"layout has {len(dims)} dimensions, expected 2 "
                                  "(bin, column)", reason="wrong_fields", msgtype=TABLE_TYPE)
    labels = tuple(str(dims[1].label).split(","))
    missing = [c for c in TABLE_COLUMNS if c not in labels]
    if missing:
        raise MessageAdapterError(f"column label(s) {missing} missing from {labels}",
                                  reason="wrong_fields", msgtype=TABLE_TYPE)
    rows, ncols = int(dims[0].size), int(dims[1].size)
    if ncols != len(labels):
        raise MessageAdapterError(f"{len(labels)} column labels but size {ncols}",
                                  reason="length_mismatch", msgtype=TABLE_TYPE)
    offset = int(msg.layout.data_offset)
    data = np.asarray(msg.data, dtype=np.float64)
    if offset < 0 or data.size != offset + rows * ncols:
        raise MessageAdapterError(f"data has {data.size} values, layout needs "
                                  f"{offset} + {rows} x {ncols}", reason="length_mismatch",
                                  msgtype=TABLE_TYPE)
    table = float_array(TABLE_TYPE, "data", data[offset:], rows * ncols).reshape(rows, ncols)
    cols = {name: table[:, labels.index(name)] for name in TABLE_COLUMNS}
    times = cols.pop("time_s")
    if not np.all(np.isfinite(times)):
        raise MessageAdapterError("time_s column has non-finite values",
                                  reason="bad_stamp", msgtype=TABLE_TYPE)
    return _split(cols, times, None, TABLE_TYPE)


def profile_from_table(msg) -> CurrentProfile:
    profiles = profiles_from_table(msg)
    if len(profiles) != 1:
        raise MessageAdapterError(f"table holds {len(profiles)} profiles, expected one",
                                  reason="invalid_value", msgtype=TABLE_TYPE)
    return profiles[0]
