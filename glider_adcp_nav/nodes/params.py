"""ROS parameter files (`config/*.yaml`) written from and read into config dataclasses.

Pure Python (no rclpy), so the offline CLI reads the same files as the nodes. A file is
in the `--params-file` format (``/**: ros__parameters: ...``); a prefixed section such
as ``estimator.`` is a nested mapping or dotted names (``estimator.window_s``), as rcl
reads them. `render_params_yaml` writes every key with a
comment (meaning, units, default) from the dataclass fields, the only copy of the
defaults; `python -m glider_adcp_nav.nodes.params` regenerates config/*.yaml and the
tests check the files are current.
"""

from __future__ import annotations

import math
import sys
import textwrap
from pathlib import Path

from ..config import ConfigBase
from ..errors import DataFileError

#: Nested parameter mappings of rclpy's own, allowed in a params file beside the
#: package's sections (docs/topics.md: QoS overrides).
ROS_SECTIONS = frozenset({"qos_overrides"})
#: Parameters every rclpy node has (not in the package's config classes).
ROS_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})


def format_value(value) -> str:
    """A parameter value as YAML text: what config/*.yaml, parameter descriptions and
    ``--ros-args -p name:=value`` use (the one formatter of parameter values)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    return repr(value)


def render_params_yaml(title: str, sections: list[tuple[str, type[ConfigBase]]],
                       node: str = "") -> str:
    """A commented parameter file: `sections` = [(prefix or "", config class), ...];
    `node`: the node name it is for (``/**/<node>:``, any namespace), else every node
    (``/**:``). Addressed to its node, a file does not set the same names of another
    node in the same process (onboard_node runs both with both files)."""
    lines = [f"# {title}", "#",
             "# Generated from the config dataclasses (the only copy of each default) by",
             "#   python -m glider_adcp_nav.nodes.params",
             "# Every value below is the default; edit a copy for a vehicle. Use with",
             "#   ros2 run glider_adcp_nav <node> --ros-args --params-file <this file>",
             f"/**/{node}:" if node else "/**:", "  ros__parameters:"]
    for prefix, cls in sections:
        indent = "    "
        if prefix:
            lines.append(f"{indent}# --- {cls.__name__} ---")
            lines.append(f"{indent}{prefix.rstrip('.')}:")
            indent += "  "
        else:
            lines.append(f"{indent}# --- {cls.__name__} ---")
        for name, default, units, doc in cls.describe():
            unit = f" [{units}]" if units else ""
            text = f"{doc}{unit}. Default: {format_value(default)}"
            lines += [f"{indent}# {line}" for line in
                      textwrap.wrap(text, width=92 - len(indent), break_on_hyphens=False)]
            if isinstance(default, tuple) and not default:
                lines.append(f"{indent}# {name}: []   (empty: leave unset)")
                continue
            lines.append(f"{indent}{name}: {format_value(default)}")
    return "\n".join(lines) + "\n"


def read_params_yaml(path, prefix: str = "") -> dict:
    """The ``ros__parameters`` mapping of a params file (merged over node names), or its
    nested `prefix` section, as {name: value}."""
    merged = _read_merged(path)
    for part in [p for p in prefix.split(".") if p]:
        merged = merged.get(part) or {}
        if not isinstance(merged, dict):
            raise DataFileError(path, f"section {prefix!r} is not a mapping")
    return _values(merged)


def node_configs_from_params(path, node: str) -> tuple[dict, list[str]]:
    """({prefix: config} of the `node`'s sections (config/<node>.yaml: "" and e.g.
    "estimator."), notes) from the entries of a params file for that node (``/**``,
    ``<node>``, ``/**/<node>``, and those of one namespace, ``/sg171/<node>``: a file
    for several namespaces is refused). A name no node has
    raises DataFileError (rcl would not say); the other node's names are listed in
    `notes` (they set nothing here)."""
    from ..errors import ConfigError

    files = node_param_files()
    sections = dict(files[f"{node}.yaml"][1])
    merged = _read_merged(path, node)
    if not merged:
        raise DataFileError(path, f"no parameters addressed to the {node} node (expected "
                                  f"'/**:' or '/**/{node}:', as config/{node}.yaml)")
    others = {(p, n): Path(name).stem for name, (_t, secs) in files.items()
              if name != f"{node}.yaml" for p, cls in secs for n in cls.names()}
    configs, notes = {}, []
    for prefix, cls in sections.items():
        section = merged.get(prefix.rstrip("."), {}) if prefix else merged
        nested = sorted(k for k, v in section.items() if isinstance(v, dict)) if prefix \
            else []
        if nested:  # (the top level's sections are checked below)
            raise DataFileError(path, f"{prefix}{nested[0]} is a section, but "
                                      f"{prefix.rstrip('.')} has none (a misplaced key?)")
        values = _values(section)
        own = cls.names()
        for k in sorted(k for k in values if k not in own and (prefix, k) in others):
            notes.append(f"{prefix}{k} is a parameter of the {others[prefix, k]} node")
        values = {k: v for k, v in values.items()
                  if k in own or ((prefix, k) not in others and k not in ROS_PARAMETERS)}
        try:
            configs[prefix] = cls.from_mapping(values)
        except ConfigError as exc:  # named by the file's key, not the class
            raise DataFileError(path, f"{prefix}{exc.setting}: {exc.reason}") from exc
    for k in sorted(k for k, v in merged.items() if isinstance(v, dict)
                    and k + "." not in sections and k not in ROS_SECTIONS):
        owner = next(n for (p, _), n in others.items() if p == k + ".")
        notes.append(f"section {k} is the {owner} node's")
    return configs, notes


def unknown_parameter_names(names, other_configs=()) -> list[str]:
    """The `names` (full, dotted) that no node of the package has (config/*.yaml's, and
    the `other_configs` classes: the replay and recorder nodes', which import rclpy) and
    rclpy does not read itself: misspelt ones, which rcl passes on without a word."""
    known = {prefix + name for _t, sections in node_param_files().values()
             for prefix, cls in sections for name in cls.names()}
    known.update(name for cls in other_configs for name in cls.names())
    return sorted(n for n in names if n not in known and n not in ROS_PARAMETERS
                  and n.split(".", 1)[0] not in ROS_SECTIONS)


def _namespace_of(key, node: str) -> str | None:
    """The namespace an entry `key` of a params file is for, when it is for `node`: ""
    for any (``/**``, ``/**/node``, ``node``, ``/node``, ``/*``), else its namespace
    (``/sg171/node``, ``/*/node``, ``/sg171/*``); None when it is for another node."""
    key = str(key).rstrip("/")
    ns, _, name = key.rpartition("/")
    if name not in (node, "*", "**"):
        return None
    return "" if ns in ("", "/**") or name == "**" else ns


def _read_merged(path, node: str | None = None) -> dict:
    """The nested ``ros__parameters`` of the file's entries (those addressed to `node`
    when given) merged; a section no node has raises DataFileError."""
    import yaml

    try:
        data = yaml.safe_load(Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise DataFileError(path, f"cannot read parameters: {exc}") from exc
    merged: dict = {}
    if not isinstance(data, dict):
        raise DataFileError(path, "not a ROS parameter file (expected a mapping)")
    namespaces = set()
    for node_name, content in data.items():
        if not isinstance(content, dict) or "ros__parameters" not in content:
            raise DataFileError(path, (
                f"not in the --params-file format: top-level key {node_name!r} has no "
                "ros__parameters (expected '/**:' or a node name, then "
                "'ros__parameters:' and the parameters under it, as config/*.yaml)"))
        ns = "" if node is None else _namespace_of(node_name, node)
        if ns is None:
            continue
        if ns:
            namespaces.add(ns)
        _merge(merged, _nested(path, content["ros__parameters"] or {}))
    if len(namespaces) > 1:  # a fleet's file: which glider's is meant is not ours to guess
        raise DataFileError(path, f"entries for the {node} node in several namespaces "
                                  f"({', '.join(sorted(namespaces))}): give one glider's "
                                  "parameters")
    # the config sections, and the nested parameters rclpy itself reads
    known = {p.rstrip(".") for _t, sections in node_param_files().values()
             for p, _cls in sections if p} | ROS_SECTIONS
    unknown = sorted(k for k, v in merged.items() if isinstance(v, dict) and k not in known)
    if unknown:  # a misspelt section would otherwise be ignored
        raise DataFileError(path, f"unknown section(s) {', '.join(map(repr, unknown))} "
                                  f"(known: {', '.join(sorted(known))})")
    return merged


def _values(mapping: dict) -> dict:
    return {k: v for k, v in mapping.items() if not isinstance(v, dict)}


def _nested(path, mapping: dict) -> dict:
    """`mapping` with dotted names (``estimator.window_s: 200``, which rcl reads as the
    parameter estimator.window_s, as it does the nested form) written as nested
    sections, so that both forms configure the same setting."""
    if not isinstance(mapping, dict):
        raise DataFileError(path, "ros__parameters is not a mapping")
    out: dict = {}
    for key, value in mapping.items():
        *sections, name = str(key).split(".")
        if not name or not all(sections):
            raise DataFileError(path, f"bad parameter name {key!r}")
        node = out
        for part in sections:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise DataFileError(path, f"{key!r}: {part!r} is both a value and a section")
        if isinstance(value, dict):
            value = _nested(path, value)
            if isinstance(node.get(name), dict):
                _merge(node[name], value)
                continue
        elif isinstance(node.get(name), dict):
            raise DataFileError(path, f"{key!r} is both a value and a section")
        node[name] = value
    return out


def _merge(into: dict, other: dict) -> None:
    """Nested `other` over nested `into` (sections merged, values replaced)."""
    for key, value in other.items():
        if isinstance(value, dict) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = value


def config_from_params(path, cls: type[ConfigBase], prefix: str = ""):
    """Build `cls` from the `prefix` section of a params file (ConfigError on bad keys)."""
    return cls.from_mapping(read_params_yaml(path, prefix))


def node_param_files() -> dict[str, tuple[str, list]]:
    """{file name: (title, sections)} of every config/*.yaml the package ships."""
    from ..estimators.inverse import InverseConfig
    from ..estimators.sliding_window import SlidingWindowConfig
    from ..estimators.statespace import StateSpaceConfig
    from ..input_checks import InputCheckConfig
    from .settings import EstimatorNodeConfig, PostDiveNodeConfig

    return {
        "estimator.yaml": ("estimator_node parameters (sliding-window estimator)",
                           [("", EstimatorNodeConfig), ("estimator.", SlidingWindowConfig)]),
        "postdive.yaml": ("postdive_node parameters (end-of-dive inverse and smoother)",
                          [("", PostDiveNodeConfig), ("inverse.", InverseConfig),
                           ("statespace.", StateSpaceConfig), ("checks.", InputCheckConfig)]),
    }


def write_param_files(config_dir) -> list[Path]:
    out = []
    for name, (title, sections) in node_param_files().items():
        path = Path(config_dir) / name
        # (each file is named after its node: estimator, postdive)
        path.write_text(render_params_yaml(title, sections, node=Path(name).stem))
        out.append(path)
    return out


if __name__ == "__main__":
    root = Path(__file__).resolve().parents[2]
    for p in write_param_files(root / "config"):
        print(p.relative_to(root), file=sys.stderr)
