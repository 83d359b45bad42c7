"""The sliding window's state as values: snapshots for rollback, plain arrays for checkpoints.

`snapshot(obj, constant)` copies every attribute of an object except the `constant` ones
(configuration, grids) -- generic, so state a later change adds to the window (more
unknowns, more bookkeeping) is snapshotted and checkpointed without a list to keep up
to date. Arrays are copied into reusable buffers (no allocation per update), containers
shallowly (their items are immutable: tuples, frozen dataclasses).

`to_arrays(state)` / `from_arrays(arrays)` turn such a snapshot into a flat
{name: numpy array} mapping -- the arrays themselves plus one JSON document for
everything else (numbers, complex, tuples, deques, Counters, enums and the package's
frozen dataclasses, by class name from a fixed list) -- that `numpy.savez` stores and
`numpy.load(allow_pickle=False)` reads back: no pickle, so a checkpoint file cannot run
code. The file I/O belongs to the node (`nodes/checkpoint.py`).
"""

from __future__ import annotations

import copy
import dataclasses
import enum
import json
from collections import Counter, deque

import numpy as np

from .. import types
from ..errors import DataFileError, GliderAdcpNavError
from ..geodesy import LocalTangentPlane

FORMAT = "glider_adcp_nav.window_state/1"
_JSON_KEY = "__state_json__"
_CONFIG_KEY = "__config_json__"


def snapshot(obj, constant: frozenset, into: dict | None = None,
             unchanged: dict | None = None) -> dict:
    """{attribute: copy} of `obj`'s state (attributes not in `constant`); arrays go into
    the same-shaped arrays of a previous snapshot `into` when given. `unchanged`: {name:
    slice} of square arrays whose rows and columns in the slice are as in `into` (the
    caller's promise): the rest alone is copied."""
    out = {}
    for name, value in vars(obj).items():
        if name in constant:
            continue
        if isinstance(value, np.ndarray):
            buf = into.get(name) if into is not None else None
            if isinstance(buf, np.ndarray) and buf.shape == value.shape \
                    and buf.dtype == value.dtype:
                skip = unchanged.get(name) if unchanged else None
                if skip is None:
                    np.copyto(buf, value)
                else:
                    parts = (slice(0, skip.start), slice(skip.stop, value.shape[0]))
                    for rows in parts:
                        for cols in parts:
                            buf[rows, cols] = value[rows, cols]
                out[name] = buf
            else:
                out[name] = value.copy()
        else:
            out[name] = _copy(value)
    return out


def restore(obj, state: dict) -> None:
    """Put a `snapshot` back (arrays copied into the object's own arrays, so views and
    buffers stay valid; the snapshot stays usable for another restore)."""
    current = vars(obj)
    for name, value in state.items():
        mine = current.get(name)
        if isinstance(value, np.ndarray) and isinstance(mine, np.ndarray) \
                and mine.shape == value.shape and mine.dtype == value.dtype:
            np.copyto(mine, value)
        elif isinstance(value, np.ndarray):
            setattr(obj, name, value.copy())
        else:
            setattr(obj, name, _copy(value))


def _copy(value):
    if isinstance(value, (deque, list, dict, set)):
        return copy.copy(value)  # items are immutable (tuples, frozen dataclasses)
    if hasattr(value, "__dict__") and not dataclasses.is_dataclass(value) \
            and not isinstance(value, (type, enum.Enum)):
        clone = copy.copy(value)  # a helper object (the input gate): its own containers
        for k, v in vars(value).items():
            setattr(clone, k, _copy(v))
        return clone
    return value


# --- plain arrays -----------------------------------------------------------------------
#: Classes a checkpoint may hold (decoded by name; nothing else is ever constructed).
_CLASSES = {cls.__name__: cls for cls in (
    types.AdcpEnsemble, types.Attitude, types.DepthSample, types.TtwSample, types.GpsFix,
    types.CurrentProfile, LocalTangentPlane)}


def register(*classes) -> None:
    """Allow more frozen dataclasses / helper objects in checkpoints (by class name)."""
    for cls in classes:
        _CLASSES[cls.__name__] = cls


def to_arrays(state: dict) -> dict[str, np.ndarray]:
    """A snapshot as {name: array} (module docstring)."""
    arrays: dict[str, np.ndarray] = {}
    doc = {"format": FORMAT, "state": {k: _encode(v, arrays) for k, v in state.items()}}
    arrays[_JSON_KEY] = np.array(json.dumps(doc))
    return arrays


def from_arrays(arrays) -> dict:
    """The snapshot `to_arrays` encoded. Raises DataFileError on anything else."""
    try:
        doc = json.loads(str(arrays[_JSON_KEY][()]))
        if doc.get("format") != FORMAT:
            raise ValueError(f"format {doc.get('format')!r}, expected {FORMAT!r}")
        return {k: _decode(v, arrays) for k, v in doc["state"].items()}
    except DataFileError:
        raise
    except Exception as exc:  # KeyError, ValueError, TypeError of a foreign file
        raise DataFileError("<window state>", f"not a window state: {exc}") from exc


def checkpoint(obj, constant: frozenset, config) -> dict[str, np.ndarray]:
    """`to_arrays` of `obj`'s state (every attribute but `constant`; a cached estimate is
    left out) with `config` (a ConfigBase) as JSON beside it."""
    state = snapshot(obj, constant)
    state["_cache"] = None  # recomputed by the next estimate
    arrays = to_arrays(state)
    arrays[_CONFIG_KEY] = np.array(json.dumps(config.to_dict()))
    return arrays


def from_checkpoint(make, arrays, config_class, constant: frozenset, config=None):
    """The object `make(config)` with the state `checkpoint` saved put back. `config`
    must equal the saved one (the arrays' shapes depend on it; default: the saved one),
    and the saved state must hold every array of the new object but the `constant`
    ones, each of its shape. Raises DataFileError on a foreign or mismatched state."""
    try:
        saved = config_class.from_mapping(json.loads(str(arrays[_CONFIG_KEY][()])))
    except (KeyError, ValueError, TypeError, GliderAdcpNavError) as exc:
        raise DataFileError("<window state>", f"no usable configuration: {exc}") from exc
    if config is not None and config != saved:
        raise DataFileError("<window state>", "saved with another configuration")
    obj = make(saved if config is None else config)
    state = from_arrays(arrays)
    for name, value in vars(obj).items():  # its arrays are its structure: all of them
        if isinstance(value, np.ndarray) and name not in constant \
                and np.shape(state.get(name)) != value.shape:
            raise DataFileError("<window state>", f"{name} is missing or has the wrong "
                                                  "shape")
    restore(obj, state)
    return obj


def _encode(v, arrays):
    if v is None or isinstance(v, (bool, str)):
        return v
    if isinstance(v, enum.Enum):
        return {"__enum__": type(v).__name__, "v": _encode(v.value, arrays)}
    if isinstance(v, (int, float, np.integer, np.floating)):
        return v.item() if isinstance(v, np.generic) else v
    if isinstance(v, (complex, np.complexfloating)):
        return {"__c__": [float(v.real), float(v.imag)]}
    if isinstance(v, np.ndarray):
        key = f"a{len(arrays)}"
        arrays[key] = v
        return {"__a__": key}
    if isinstance(v, Counter):
        return {"__counter__": [[_encode(k, arrays), n] for k, n in v.items()]}
    if isinstance(v, dict):
        return {"__dict__": [[_encode(k, arrays), _encode(x, arrays)] for k, x in v.items()]}
    if isinstance(v, deque):
        return {"__deque__": [_encode(x, arrays) for x in v], "maxlen": v.maxlen}
    if isinstance(v, tuple):
        return {"__tuple__": [_encode(x, arrays) for x in v]}
    if isinstance(v, list):
        return [_encode(x, arrays) for x in v]
    name = type(v).__name__
    if _CLASSES.get(name) is type(v):
        # A helper object leaves out what its owner re-attaches (its configuration).
        skip = getattr(v, "STATE_EXCLUDE", ())
        fields = ({f.name: getattr(v, f.name) for f in dataclasses.fields(v)}
                  if dataclasses.is_dataclass(v) else
                  {k: x for k, x in vars(v).items() if k not in skip})
        return {"__obj__": name, "f": {k: _encode(x, arrays) for k, x in fields.items()}}
    raise TypeError(f"cannot store a {name} in a window state")


def _decode(v, arrays):
    if isinstance(v, list):
        return [_decode(x, arrays) for x in v]
    if not isinstance(v, dict):
        return v
    if "__a__" in v:
        return np.array(arrays[v["__a__"]])
    if "__c__" in v:
        return complex(*v["__c__"])
    if "__tuple__" in v:
        return tuple(_decode(x, arrays) for x in v["__tuple__"])
    if "__deque__" in v:
        return deque((_decode(x, arrays) for x in v["__deque__"]), maxlen=v["maxlen"])
    if "__counter__" in v:
        return Counter({_decode(k, arrays): n for k, n in v["__counter__"]})
    if "__dict__" in v:
        return {_hashable(_decode(k, arrays)): _decode(x, arrays) for k, x in v["__dict__"]}
    if "__enum__" in v:
        cls = _CLASSES[v["__enum__"]]
        return cls(_decode(v["v"], arrays))
    if "__obj__" in v:
        cls = _CLASSES[v["__obj__"]]
        fields = {k: _decode(x, arrays) for k, x in v["f"].items()}
        if dataclasses.is_dataclass(cls):
            return cls(**fields)
        obj = cls.__new__(cls)
        vars(obj).update(fields)
        return obj
    raise ValueError(f"unknown entry {sorted(v)!r}")


def _hashable(k):
    return tuple(k) if isinstance(k, list) else k
