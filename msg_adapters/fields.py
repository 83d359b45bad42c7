"""PointCloud2 packing and unpacking with numpy (no sensor_msgs_py on PyPI).

A cloud's points are read through a numpy structured dtype built from `msg.fields`,
honouring each field's offset and datatype, `point_step`, `row_step`, `height` and
`is_bigendian`, so clouds written by other tools (padded, big-endian, extra fields,
other numeric datatypes) read correctly. Every inconsistency (a field running past
`point_step`, too little data, duplicate names, a missing required field) raises
`MessageAdapterError`, never an IndexError or a numpy error from deep inside.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .errors import MessageAdapterError

# sensor_msgs/PointField datatype constants -> numpy type (native size, no byte order).
INT8, UINT8, INT16, UINT16, INT32, UINT32, FLOAT32, FLOAT64 = range(1, 9)
POINTFIELD_NUMPY = {INT8: "i1", UINT8: "u1", INT16: "i2", UINT16: "u2", INT32: "i4",
                    UINT32: "u4", FLOAT32: "f4", FLOAT64: "f8"}
POINTFIELD_NAMES = {INT8: "INT8", UINT8: "UINT8", INT16: "INT16", UINT16: "UINT16",
                    INT32: "INT32", UINT32: "UINT32", FLOAT32: "FLOAT32", FLOAT64: "FLOAT64"}

CLOUD_TYPE = "sensor_msgs/msg/PointCloud2"


def as_uint8(data) -> np.ndarray:
    """A message byte sequence (bytes, array('B'), numpy uint8, list) as a uint8 array."""
    try:
        return np.frombuffer(data, dtype=np.uint8)
    except (TypeError, ValueError, BufferError):
        try:
            return np.asarray(data, dtype=np.uint8).reshape(-1)
        except (TypeError, ValueError, OverflowError) as exc:
            raise MessageAdapterError(f"data is not a byte sequence: {exc}",
                                      reason="invalid_value", msgtype=CLOUD_TYPE) from exc


def pack_columns(columns) -> tuple[list[tuple[str, int, int]], int, np.ndarray]:
    """Pack equal-length columns into little-endian point records.

    Args:
        columns: sequence of (name, pointfield_datatype, values) with 1-D values.
    Returns:
        (fields as (name, offset, datatype), point_step, data as a uint8 array).
    """
    names, formats, offsets, fields = [], [], [], []
    offset = 0
    n = None
    for name, datatype, values in columns:
        values = np.asarray(values)
        if n is None:
            n = values.shape[0]
        if values.shape != (n,):
            raise MessageAdapterError(f"column {name!r} has shape {values.shape}, expected ({n},)",
                                      reason="length_mismatch", msgtype=CLOUD_TYPE)
        fmt = "<" + POINTFIELD_NUMPY[datatype]
        names.append(name)
        formats.append(fmt)
        offsets.append(offset)
        fields.append((name, offset, datatype))
        offset += np.dtype(fmt).itemsize
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets,
                      "itemsize": offset})
    records = np.zeros(n or 0, dtype=dtype)
    for (name, datatype, values) in columns:
        records[name] = np.asarray(values).astype(POINTFIELD_NUMPY[datatype])
    return fields, offset, records.view(np.uint8).reshape(-1)


class PointLayout(NamedTuple):
    """How the points of a PointCloud2 sit in its data (`point_layout`)."""

    dtype: np.dtype  # one point: the wanted fields at their offsets, itemsize point_step
    height: int
    width: int
    point_step: int
    row_step: int


def point_layout(msg, required, optional=()) -> PointLayout:
    """The validated layout of the named fields of a PointCloud2 (`read_columns`); also
    checks that `msg.data` holds height * row_step bytes."""
    try:
        height, width = int(msg.height), int(msg.width)
        point_step, row_step = int(msg.point_step), int(msg.row_step)
        big = bool(msg.is_bigendian)
        fields = [(str(f.name), int(f.offset), int(f.datatype), int(f.count)) for f in msg.fields]
        raw = msg.data
    except AttributeError as exc:
        raise MessageAdapterError(f"not a PointCloud2 ({exc})", reason="missing_field",
                                  msgtype=CLOUD_TYPE) from exc
    except (TypeError, ValueError) as exc:
        raise MessageAdapterError(f"malformed header fields ({exc})", reason="invalid_value",
                                  msgtype=CLOUD_TYPE) from exc
    names = [f[0] for f in fields]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise MessageAdapterError(f"duplicate field names {dupes}", reason="wrong_fields",
                                  msgtype=CLOUD_TYPE)
    missing = [n for n in required if n not in names]
    if missing:
        raise MessageAdapterError(f"missing field(s) {missing}; has {names}",
                                  reason="wrong_fields", msgtype=CLOUD_TYPE)
    if height < 0 or width < 0 or point_step < 0 or row_step < 0:
        raise MessageAdapterError("negative size field", reason="invalid_value",
                                  msgtype=CLOUD_TYPE)
    wanted = [f for f in fields if f[0] in set(required) | set(optional)]
    order = ">" if big else "<"
    for name, offset, datatype, count in wanted:
        if datatype not in POINTFIELD_NUMPY:
            raise MessageAdapterError(f"field {name!r} has unknown datatype {datatype}",
                                      reason="wrong_fields", msgtype=CLOUD_TYPE)
        if count != 1:
            raise MessageAdapterError(f"field {name!r} has count {count}, expected 1",
                                      reason="wrong_fields", msgtype=CLOUD_TYPE)
        size = np.dtype(POINTFIELD_NUMPY[datatype]).itemsize
        if offset < 0 or offset + size > point_step:
            raise MessageAdapterError(
                f"field {name!r} (offset {offset}, {size} bytes) does not fit in "
                f"point_step {point_step}", reason="wrong_fields", msgtype=CLOUD_TYPE)
    if width * point_step > row_step and height > 0:
        raise MessageAdapterError(f"row_step {row_step} < width {width} * point_step "
                                  f"{point_step}", reason="length_mismatch", msgtype=CLOUD_TYPE)
    size = as_uint8(raw).size
    if size < height * row_step:
        raise MessageAdapterError(f"data has {size} bytes, height {height} * row_step "
                                  f"{row_step} needs {height * row_step}",
                                  reason="length_mismatch", msgtype=CLOUD_TYPE)
    dtype = np.dtype({"names": [f[0] for f in wanted],
                      "formats": [order + POINTFIELD_NUMPY[f[2]] for f in wanted],
                      "offsets": [f[1] for f in wanted], "itemsize": point_step})
    return PointLayout(dtype, height, width, point_step, row_step)


def points_of(layout: PointLayout, data: np.ndarray) -> np.ndarray:
    """The points of clouds of one `layout`: (k, height * width) records of its dtype
    from (k, >= height * row_step) uint8 data (row padding dropped)."""
    k = data.shape[0]
    rows = data[:, :layout.height * layout.row_step].reshape(k, layout.height, layout.row_step)
    points = np.ascontiguousarray(rows[:, :, :layout.width * layout.point_step])
    return np.frombuffer(points.tobytes(), dtype=layout.dtype,
                         count=k * layout.height * layout.width).reshape(k, -1)


def read_columns(msg, required, optional=()) -> dict[str, np.ndarray]:
    """Unpack the named fields of a PointCloud2 as float64 arrays (n points).

    Args:
        msg: an rclpy or rosbags sensor_msgs/PointCloud2.
        required: field names that must be present (else reason "wrong_fields").
        optional: field names returned when present.
    Extra fields are ignored. Every field read must have count 1.
    """
    layout = point_layout(msg, required, optional)
    if layout.height * layout.width == 0:
        return {name: np.zeros(0) for name in layout.dtype.names}
    records = points_of(layout, as_uint8(msg.data)[None, :])[0]
    return {name: records[name].astype(np.float64) for name in layout.dtype.names}
