"""Configuration machinery shared by every estimator's config dataclass.

Each estimator owns one frozen dataclass deriving from `ConfigBase`, declared with
`setting(...)` so that every field carries its default (the only copy), units and a
one-line description. Nodes declare their ROS parameters from those fields, the CLI and
YAML files build the same dataclasses, so there is one source of defaults.

`__post_init__` of a config calls `self.check(...)`, which raises `ConfigError` naming
the field and value. Values are never silently corrected.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .errors import ConfigError, DataFileError


def setting(default, doc: str, units: str = "", *, minimum=None, maximum=None,
            dynamic: bool = False):
    """A config field with its default, a description and units (for docs and ROS).

    `minimum`/`maximum` (inclusive) become the ROS parameter's range (the dataclass's own
    check stays the authority); `dynamic`: the value may change while a node runs
    (otherwise the ROS parameter is read-only).
    """
    return dataclasses.field(default=default, metadata={
        "doc": doc, "units": units, "minimum": minimum, "maximum": maximum,
        "dynamic": dynamic})


@dataclasses.dataclass(frozen=True)
class ConfigBase:
    """Base of the configuration dataclasses."""

    def check(self, name: str, ok: bool, requirement: str) -> None:
        """Raise ConfigError for field `name` unless `ok`."""
        if not ok:
            raise ConfigError(f"{type(self).__name__}.{name}",
                              f"{getattr(self, name)!r} is invalid: {requirement}")

    def check_integer(self, *names: str, minimum: int = 0) -> None:
        """Each field an int (not a bool) of at least `minimum`."""
        for name in names:
            v = getattr(self, name)
            self.check(name, isinstance(v, int) and not isinstance(v, bool) and v >= minimum,
                       f"must be an integer >= {minimum}")

    def check_positive(self, *names: str, allow_zero: bool = False) -> None:
        for name in names:
            v = getattr(self, name)
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) \
                and (v >= 0 if allow_zero else v > 0)
            self.check(name, ok, "must be a finite number " + (">= 0" if allow_zero else "> 0"))

    @classmethod
    def fields(cls) -> list[dataclasses.Field]:
        return list(dataclasses.fields(cls))

    @classmethod
    def names(cls) -> frozenset[str]:
        """The settings' names (what a file or a parameter calls them)."""
        return frozenset(f.name for f in dataclasses.fields(cls))

    @classmethod
    def describe(cls) -> list[tuple[str, Any, str, str]]:
        """(name, default, units, doc) for every field, for docs and ROS parameters."""
        return [(f.name, f.default, f.metadata.get("units", ""), f.metadata.get("doc", ""))
                for f in dataclasses.fields(cls)]

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any] | None):
        """Build from a mapping; unknown keys and wrongly typed values raise ConfigError."""
        mapping = dict(mapping or {})
        known = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(mapping) - set(known))
        if unknown:
            raise ConfigError(f"{cls.__name__}.{unknown[0]}",
                              f"unknown setting (known: {', '.join(sorted(known))})")
        values = {}
        for name, value in mapping.items():
            default = known[name].default
            values[name] = _coerce(cls.__name__, name, value, default)
        return cls(**values)

    @classmethod
    def from_yaml(cls, path, section: str | None = None, *, section_required: bool = True):
        """Build from a YAML file, or from one top-level `section` of it.

        With ``section_required=False`` a file without that section is read whole (a
        file of just these settings, or one with a section per tool)."""
        data = read_yaml_mapping(path)
        if section is not None:
            if section in data:
                data = data[section] or {}
            elif section_required:
                raise DataFileError(path, f"no section {section!r}")
        if not isinstance(data, dict):
            raise DataFileError(path, "configuration must be a mapping of settings")
        return cls.from_mapping(data)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)


def read_yaml_mapping(path, what: str = "configuration") -> dict:
    """The top-level mapping of a YAML file; DataFileError naming `path` otherwise."""
    import yaml  # a soft dependency of the core: only config files need it

    try:
        data = yaml.safe_load(Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise DataFileError(path, f"cannot read {what}: {exc}") from exc
    if not isinstance(data, dict):
        raise DataFileError(path, f"{what} must be a mapping of settings")
    return data


def _coerce(cls_name: str, name: str, value, default):
    """Accept ints for float fields (YAML writes 1 for 1.0); refuse anything else."""
    field = f"{cls_name}.{name}"
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(field, f"{value!r} must be true or false")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(field, f"{value!r} must be a number")
        return float(value)
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(field, f"{value!r} must be an integer")
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(field, f"{value!r} must be a string")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(field, f"{value!r} must be a list")
        return tuple(value)
    return value
