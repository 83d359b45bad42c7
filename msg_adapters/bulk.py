"""Vectorised decoding of many CDR messages of one topic (the bag reader's fast path).

A bag holds thousands of messages of a few types, and messages of one topic whose
serialized length is equal nearly always share one byte layout: the same frame_id,
the same PointCloud2 fields, only the values differ. `decode_many` takes one of them
as a *template*, decodes it the per-message way (rosbags deserialiser + the adapter of
`convert`), and when the adapter accepts it reads the values of every message whose
*structure bytes* (encapsulation, string lengths and characters, sequence lengths,
the numeric fields the adapter does not read as values: PointCloud2 sizes and field
definitions) equal the template's through one numpy structured dtype. The values get
the adapter's checks vectorised; a message that fails any of them, or differs in
structure, goes the per-message way, which gives its sample or its rejection reason.
So the result is the per-message result, message for message (test/test_bag_io.py).
"""

from __future__ import annotations

import math

import numpy as np

from glider_adcp_nav import frames, seawater
from glider_adcp_nav.errors import ValidationError
from glider_adcp_nav.types import (
    AdcpEnsemble,
    Attitude,
    DepthSample,
    TtwSample,
    samples_from_columns,
)

from . import convert
from . import fields as pc
from .bag import TYPESTORE, deserialize
from .errors import MessageAdapterError

_SIZES = {"bool": 1, "int8": 1, "uint8": 1, "byte": 1, "char": 1, "int16": 2, "uint16": 2,
          "int32": 4, "uint32": 4, "int64": 8, "uint64": 8, "float32": 4, "float64": 8}
_NUMPY = {"bool": "u1", "int8": "i1", "uint8": "u1", "byte": "u1", "char": "u1",
          "int16": "i2", "uint16": "u2", "int32": "i4", "uint32": "u4", "int64": "i8",
          "uint64": "u8", "float32": "f4", "float64": "f8"}
_STAMP = ("header.stamp.sec", "header.stamp.nanosec")

#: Per message type: the numeric fields read as values, and those the adapter never
#: reads (anything goes there); every other byte but padding is structure.
_VALUES = {
    convert.IMU: (_STAMP + ("orientation.x", "orientation.y", "orientation.z", "orientation.w",
                            "orientation_covariance"),
                  ("angular_velocity.", "angular_velocity_covariance",
                   "linear_acceleration.", "linear_acceleration_covariance")),
    convert.FLUID_PRESSURE: (_STAMP + ("fluid_pressure",), ("variance",)),
    convert.TWIST_COV_STAMPED: (_STAMP + ("twist.twist.linear.x", "twist.twist.linear.y",
                                          "twist.twist.linear.z"),
                                ("twist.twist.angular.", "twist.covariance")),
    pc.CLOUD_TYPE: (_STAMP + ("data",), ("is_dense",)),
}


class _Layout:
    """Where the fields of one serialized message are: `values` {path: (offset, numpy
    type, count)}, `structure` (bool mask over the bytes)."""

    def __init__(self, msgtype: str, data: bytes):
        self.values: dict[str, tuple[int, str, int]] = {}
        self.structure = np.zeros(len(data), dtype=bool)
        self.structure[:4] = True  # encapsulation: byte order
        self._data = data
        self._little = data[1] == 1
        value_paths, ignored = _VALUES[msgtype]
        self._value_paths, self._ignored = set(value_paths), ignored
        end = self._walk(msgtype, 4, "")
        self.structure[end:] = True  # trailing bytes, if any, must match too
        if set(self.values) != self._value_paths:
            raise ValueError(f"{msgtype}: value fields {sorted(self.values)} not found")

    def _uint32(self, pos: int) -> int:
        return int.from_bytes(self._data[pos:pos + 4], "little" if self._little else "big")

    def _align(self, pos: int, size: int) -> int:
        return 4 + (pos - 4 + size - 1) // size * size  # CDR aligns from the payload start

    def _numeric(self, path: str, pos: int, base: str, count: int) -> int:
        size = _SIZES[base]
        if count and size > 1:
            pos = self._align(pos, size)
        end = pos + size * count
        if end > len(self._data):
            raise ValueError("message shorter than its layout")
        if path in self._value_paths:
            self.values[path] = (pos, _NUMPY[base], count)
        elif not any(path.startswith(p) for p in self._ignored):
            self.structure[pos:end] = True
        return end

    def _walk(self, msgtype: str, pos: int, prefix: str) -> int:
        for name, (kind, spec) in TYPESTORE.fielddefs[msgtype][1]:
            path, kind = prefix + name, int(kind)
            if kind == 2:  # nested message
                pos = self._walk(spec, pos, path + ".")
            elif kind == 1 and spec[0] == "string":
                pos = self._align(pos, 4)
                end = pos + 4 + self._uint32(pos)
                self.structure[pos:end] = True
                pos = end
            elif kind == 1:
                pos = self._numeric(path, pos, spec[0], 1)
            else:  # 3 array, 4 sequence
                (sub_kind, sub_spec), length = spec
                if kind == 4:
                    pos = self._align(pos, 4)
                    self.structure[pos:pos + 4] = True
                    length, pos = self._uint32(pos), pos + 4
                if int(sub_kind) == 1 and sub_spec[0] != "string":
                    pos = self._numeric(path, pos, sub_spec[0], length)
                elif int(sub_kind) == 2:
                    for k in range(length):
                        pos = self._walk(sub_spec, pos, f"{path}[{k}].")
                else:
                    raise ValueError(f"{path}: string arrays are not laid out here")
        return pos

    def dtype(self) -> np.dtype:
        order = "<" if self._little else ">"
        names = sorted(self.values)
        formats = [order + t if n == 1 and p != "data" else (order + t, (n,))
                   for p in names for _o, t, n in [self.values[p]]]
        return np.dtype({"names": names, "formats": formats,
                         "offsets": [self.values[p][0] for p in names],
                         "itemsize": len(self._data)})


def decode_many(msgtype: str, datas, decode_one, *, latitude_deg: float = math.nan,
                pressure_offset_pa: float = math.nan) -> list:
    """The samples of the CDR messages `datas` of type `msgtype` (None where rejected).

    `decode_one(i)`: the per-message path for message i, returning its sample or None
    (the caller counts the rejection); used for the templates and for every message
    the vectorised path does not take. FluidPressure needs `latitude_deg` and
    `pressure_offset_pa` (as `convert.depth_from_msg`). Types without a vectorised
    reader go message by message.
    """
    out = [None] * len(datas)
    if msgtype not in _VALUES:
        return [decode_one(i) for i in range(len(datas))]
    by_length: dict[int, list[int]] = {}
    for i, data in enumerate(datas):
        by_length.setdefault(len(data), []).append(i)
    for length, indices in by_length.items():
        block = np.frombuffer(b"".join(datas[i] for i in indices),
                              dtype=np.uint8).reshape(len(indices), length)
        remaining = np.arange(len(indices))
        while remaining.size:
            first, rest = remaining[0], remaining[1:]
            template = indices[first]
            out[template] = decode_one(template)
            layout = _template_layout(msgtype, datas[template]) \
                if out[template] is not None else None
            if layout is None:
                remaining = rest
                continue
            mask = layout.structure
            same = rest[(block[rest][:, mask] == block[first][mask]).all(axis=1)]
            remaining = np.setdiff1d(rest, same, assume_unique=True)
            if not same.size:
                continue
            records = np.frombuffer(block[same].tobytes(), dtype=layout.dtype())
            samples = _READERS[msgtype](records, datas[template], latitude_deg,
                                        pressure_offset_pa)
            for k, sample in zip(same, samples):
                i = indices[k]
                out[i] = sample if sample is not None else decode_one(i)
    return out


def _template_layout(msgtype: str, data: bytes) -> _Layout | None:
    try:
        return _Layout(msgtype, data)
    except (ValueError, KeyError, IndexError):  # a layout this module does not read
        return None


def _times_s(records) -> tuple[list, np.ndarray]:
    """(time s per message or None, bool ok) of the header stamps (convert's rules)."""
    sec = records["header.stamp.sec"].astype(np.int64)
    nanosec = records["header.stamp.nanosec"].astype(np.int64)
    ns = sec * convert.NS_PER_S + nanosec
    ok = (nanosec < convert.NS_PER_S) & (ns > 0)
    # Python int / int: the correctly rounded division of convert.time_s_from_time_ns
    return [int(v) / convert.NS_PER_S for v in ns.tolist()], ok


def _build(kind, times, ok, *columns) -> list:
    """The `kind` samples of the messages that passed the checks (None otherwise or where
    the core type refuses the values: the per-message path then gives the reason)."""
    samples = samples_from_columns(kind, times, *columns)
    return [s if good else None for s, good in zip(samples, ok.tolist())]


def _attitudes(records, _template, _lat, _offset) -> list:
    times, ok = _times_s(records)
    x, y, z, w = (records[f"orientation.{c}"] for c in "xyzw")
    ok &= records["orientation_covariance"][:, 0] != convert.NOT_MEASURED
    ok &= frames.unit_quaternions(x, y, z, w)
    yaw, pitch, roll = (np.where(ok, a, 0.0) for a in frames.attitudes_from_quaternions(
        *(np.where(ok, c, 1.0 if c is w else 0.0) for c in (x, y, z, w))))
    return _build(Attitude, times, ok, yaw, pitch, roll)


def _depths(records, _template, latitude_deg, pressure_offset_pa) -> list:
    times, ok = _times_s(records)
    try:
        lat = convert.check_latitude(latitude_deg)
        offset = convert._pressure_offset(pressure_offset_pa)
    except MessageAdapterError:
        return [None] * len(times)  # every message is refused, for its own reason
    p = records["fluid_pressure"]
    ok &= np.isfinite(p)
    sea_pa = np.where(ok, p, 0.0) - offset
    with np.errstate(over="ignore", invalid="ignore"):  # absurd pressures: refused below
        depth = seawater.depth_from_pressure(sea_pa / seawater.PA_PER_DBAR, lat)
    return _build(DepthSample, times, ok, depth)


def _ttw(records, _template, _lat, _offset) -> list:
    times, ok = _times_s(records)
    east, north, up = (records[f"twist.twist.linear.{c}"] for c in "xyz")
    ok &= np.isfinite(east) & np.isfinite(north) & ~np.isinf(up)
    return _build(TtwSample, times, ok, east, north, up)


def _ensembles(records, template, _lat, _offset) -> list:
    times, ok = _times_s(records)
    layout = pc.point_layout(deserialize(template, pc.CLOUD_TYPE), convert.ENSEMBLE_FIELDS)
    points = pc.points_of(layout, records["data"])
    cols = {name: points[name].astype(np.float64) for name in convert.ENSEMBLE_FIELDS}
    out = []
    for k, (t, good) in enumerate(zip(times, ok.tolist())):
        try:
            out.append(AdcpEnsemble(
                time_s=t, cell_depth_m=cols["depth_m"][k], cell_range_m=cols["range_m"][k],
                velocity_east_m_s=cols["u_east"][k], velocity_north_m_s=cols["v_north"][k],
                velocity_up_m_s=cols["w_up"][k], quality=cols["quality"][k])
                if good else None)
        except ValidationError:
            out.append(None)
    return out


_READERS = {convert.IMU: _attitudes, convert.FLUID_PRESSURE: _depths,
            convert.TWIST_COV_STAMPED: _ttw, pc.CLOUD_TYPE: _ensembles}
