"""What every node of the package shares: parameters from config dataclasses, the
`main()` pattern, counted rejections and QoS profiles.

Parameters: each config dataclass field (`glider_adcp_nav.config.setting`) becomes one
ROS parameter (optionally under a prefix such as ``estimator.``), declared with the
field's default, units and description, so node, YAML and CLI share one default.
Parameters are dynamically typed on purpose: YAML writes ``600`` for ``600.0`` and the
dataclass (`ConfigBase.from_mapping`) is the single place that checks and coerces, with
a `ConfigError` naming the parameter instead of rclpy's type exception.
"""

from __future__ import annotations

import math
import sys
import threading
from collections import Counter
from typing import Callable

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..config import ConfigBase
from ..errors import ConfigError, GliderAdcpNavError

#: Inputs: reliable and keep-all, so a replay flood or a long post-dive solve never
#: drops a measurement silently (the DDS history holds them until taken).
INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
#: Outputs: reliable, a short history (monitoring tools and the recorder keep up).
OUTPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                        reliability=ReliabilityPolicy.RELIABLE)
#: Latched outputs (the prior profile): a late-joining estimator still receives it.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def parameter_description(name: str, default, units: str, doc: str) -> str:
    """One line for a parameter descriptor or a YAML comment."""
    unit = f" [{units}]" if units else ""
    return f"{doc}{unit} (default {format_value(default)})"


def format_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and math.isnan(value):
        return ".nan"
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    if isinstance(value, str):
        return repr(value)
    return repr(value)


def declare_config(node: Node, config_cls: type[ConfigBase], prefix: str = ""):
    """Declare one parameter per field of `config_cls` and build the config from them.

    Raises ConfigError (naming the parameter) when an override is invalid.
    """
    values = {}
    for name, default, units, doc in config_cls.describe():
        descriptor = ParameterDescriptor(
            description=parameter_description(name, default, units, doc),
            dynamic_typing=True, read_only=True)
        ros_default = list(default) if isinstance(default, tuple) else default
        if isinstance(default, tuple) and not default:
            ros_default = None  # an empty array has no ROS type: NOT_SET means "default"
        value = node.declare_parameter(prefix + name, ros_default, descriptor).value
        if value is None:
            continue
        if isinstance(default, tuple):
            value = list(value) if not isinstance(value, (str, bytes)) else value
        values[name] = value
    try:
        return config_cls.from_mapping(values)
    except ConfigError as exc:
        raise ConfigError(f"parameter {prefix}{exc.field.split('.', 1)[-1]}", str(exc)) from exc


class RejectionCounter:
    """Counts rejected input messages by reason and logs them, throttled."""

    def __init__(self, node: Node, throttle_s: float = 5.0):
        self._logger = node.get_logger()
        self._throttle_s = throttle_s
        self.counts: Counter = Counter()
        self._lock = threading.Lock()  # the input worker thread counts too

    def reject(self, reason: str, error: Exception | str) -> None:
        with self._lock:
            self.counts[reason] += 1
            n = self.counts[reason]
        self._logger.warning(f"rejected ({reason}, {n} so far): {error}",
                             throttle_duration_sec=self._throttle_s)

    def add(self, reason: str, n: int) -> None:
        with self._lock:
            self.counts[reason] += n

    @property
    def total(self) -> int:
        return sum(self.counts.values())


def rejection_reason(stream: str, error: GliderAdcpNavError) -> str:
    """A short reason key for a rejected message: explicit `reason` attribute, else the
    error class (``adcp/ensemble: ValidationError`` -> ``adcp/ensemble:invalid``)."""
    reason = getattr(error, "reason", None)
    if not reason:
        reason = {"ValidationError": "invalid", "MessageAdapterError": "malformed"}.get(
            type(error).__name__, type(error).__name__)
    return f"{stream}:{reason}"


def spin_node(make_node: Callable[[], Node], args=None,
              spin: Callable[[SingleThreadedExecutor, Node], None] | None = None) -> int:
    """The main() of every node: init, build, spin on a SingleThreadedExecutor, exit 0
    on SIGINT/SIGTERM (ExternalShutdownException) and 2 on a configuration error."""
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        if spin is None:
            executor.spin()
        else:
            spin(executor, node)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except GliderAdcpNavError as exc:
        print(f"{getattr(node, 'get_name', lambda: 'node')()}: error: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
