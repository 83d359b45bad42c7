"""Message factories: one conversion code path builds rclpy or rosbags messages.

`convert.py` builds every message through a *kit*: ``kit.make("sensor_msgs/msg/Imu",
header=..., orientation=...)``. Numeric arrays are always passed as numpy arrays; the
kit adapts them to what its message classes want:

- `RclpyKit`: rclpy classes (``sensor_msgs.msg.Imu``). Unset fields keep the class
  defaults; numpy arrays for ``sequence<...>`` fields become `array.array` (rclpy's own
  storage, much faster to assign), fixed-size arrays stay numpy; ``octet`` (byte) fields
  take `bytes`.
- `RosbagsKit`: rosbags type-store dataclasses, which need every field at construction:
  unset fields are filled with the message's defaults (0, "", False, empty arrays,
  nested default messages) from the type store's field definitions; numeric arrays are
  numpy arrays of the field's dtype (PointCloud2.data is a uint8 array); ``byte`` is int.

Reading needs no kit: both kinds of message have the same attribute names, and readers
go through numpy (`np.asarray`, `np.frombuffer`) which accepts both storages.
"""

from __future__ import annotations

import array
import importlib
from functools import cache

import numpy as np

_ARRAY_CODES = {"double": "d", "float": "f", "uint8": "B", "octet": "B", "int8": "b",
                "int16": "h", "uint16": "H", "int32": "i", "uint32": "I",
                "int64": "q", "uint64": "Q"}
_NUMPY_OF_ROS = {"float64": np.float64, "float32": np.float32, "uint8": np.uint8,
                 "byte": np.uint8, "char": np.uint8, "int8": np.int8, "int16": np.int16,
                 "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32,
                 "int64": np.int64, "uint64": np.uint64, "bool": np.bool_}
_BASE_DEFAULTS = {"string": "", "bool": False, "float32": 0.0, "float64": 0.0}


def msgtype_of(msg) -> str:
    """ROS type name ("pkg/msg/Name") of an rclpy or rosbags message object."""
    name = getattr(msg, "__msgtype__", None)
    if isinstance(name, str):
        return name
    cls = type(msg)
    parts = cls.__module__.split(".")
    if len(parts) >= 2 and parts[1] == "msg":
        return f"{parts[0]}/msg/{cls.__name__}"
    return cls.__name__


class RclpyKit:
    """Builds rclpy message objects."""

    name = "rclpy"

    @staticmethod
    @cache
    def _class(msgtype: str):
        pkg, _, name = msgtype.split("/")
        return getattr(importlib.import_module(f"{pkg}.msg"), name)

    @staticmethod
    @cache
    def _field_types(msgtype: str) -> dict:
        return RclpyKit._class(msgtype).get_fields_and_field_types()

    def make(self, msgtype: str, **fields):
        cls = self._class(msgtype)
        types = self._field_types(msgtype)
        for key, value in fields.items():
            if isinstance(value, np.ndarray):
                ftype = types[key]
                if ftype.startswith("sequence<"):
                    code = _ARRAY_CODES[ftype[len("sequence<"):].split(",")[0].rstrip(">")]
                    fields[key] = array.array(code, np.ascontiguousarray(
                        value, dtype=np.dtype(code)).tobytes())
        return cls(**fields)

    def points(self, x, y, z) -> list:
        """geometry_msgs/Point messages from three equal-length sequences (m): the
        class called directly, half the cost of `make` per point (marker outlines)."""
        cls = self._class("geometry_msgs/msg/Point")
        return [cls(x=a, y=b, z=c) for a, b, c in zip(x, y, z)]

    @staticmethod
    def byte(value: int):
        return bytes([int(value)])


class RosbagsKit:
    """Builds rosbags type-store message objects (default: the ROS 2 Jazzy store)."""

    name = "rosbags"

    def __init__(self, typestore=None):
        if typestore is None:
            from rosbags.typesys import Stores, get_typestore
            typestore = get_typestore(Stores.ROS2_JAZZY)
        self.typestore = typestore
        self._defaults_cache: dict[str, dict] = {}

    def _default_of(self, node):
        kind, spec = node
        kind = int(kind)
        if kind == 1:  # BASE
            base = spec[0]
            if base in _BASE_DEFAULTS:
                return _BASE_DEFAULTS[base]
            return 0
        if kind == 2:  # NAME (nested message)
            return self.make(spec)
        sub, length = spec
        if int(sub[0]) == 1 and sub[1][0] != "string":  # numeric array / sequence
            return np.zeros(length if kind == 3 else 0, dtype=_NUMPY_OF_ROS[sub[1][0]])
        if kind == 3:
            return [self._default_of(sub) for _ in range(length)]
        return []

    def _fielddefs(self, msgtype: str):
        return self.typestore.fielddefs[msgtype][1]

    def make(self, msgtype: str, **fields):
        cls = self.typestore.types[msgtype]
        values = {}
        for name, node in self._fielddefs(msgtype):
            kind, spec = node
            if name in fields:
                value = fields.pop(name)
                if int(kind) in (3, 4) and int(spec[0][0]) == 1 and spec[0][1][0] != "string":
                    value = np.asarray(value, dtype=_NUMPY_OF_ROS[spec[0][1][0]]).reshape(-1)
                values[name] = value
            else:
                values[name] = self._default_of(node)
        if fields:
            raise TypeError(f"{msgtype} has no field(s) {sorted(fields)}")
        return cls(**values)

    def points(self, x, y, z) -> list:
        """geometry_msgs/Point messages from three equal-length sequences (m)."""
        cls = self.typestore.types["geometry_msgs/msg/Point"]
        return [cls(x=a, y=b, z=c) for a, b, c in zip(x, y, z)]

    @staticmethod
    def byte(value: int):
        return int(value)
