"""What every node of the package shares: parameters from config dataclasses, the
`main()` pattern, counted rejections, and publishers/subscriptions built from the topic
table (`msg_adapters.TOPICS`, QoS `msg_adapters.ros.qos_profile`).

Parameters: each config dataclass field (`glider_adcp_nav.config.setting`) becomes one
ROS parameter (optionally under a prefix such as ``estimator.``), declared with the
field's default, units and description, so node, YAML and CLI share one default.
Parameters are dynamically typed on purpose: YAML writes ``600`` for ``600.0`` and the
dataclass (`ConfigBase.from_mapping`) is the single place that checks and coerces, with
a `ConfigError` naming the parameter instead of rclpy's type exception.
"""

from __future__ import annotations

import os
import sys
import threading
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos_overriding_options import QoSOverridingOptions

from ..config import ConfigBase
from ..errors import ConfigError, GliderAdcpNavError
from .params import format_value


def parameter_description(name: str, default, units: str, doc: str) -> str:
    """One line for a parameter descriptor or a YAML comment."""
    unit = f" [{units}]" if units else ""
    return f"{doc}{unit} (default {format_value(default)})"


def _descriptor(field, prefix: str) -> ParameterDescriptor:
    meta = field.metadata
    descriptor = ParameterDescriptor(
        description=parameter_description(field.name, field.default, meta.get("units", ""),
                                          meta.get("doc", "")),
        dynamic_typing=True, read_only=not meta.get("dynamic", False))
    low, high = meta.get("minimum"), meta.get("maximum")
    if low is not None or high is not None:
        if isinstance(field.default, float):
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(-1e300 if low is None else low),
                to_value=float(1e300 if high is None else high), step=0.0)]
        elif isinstance(field.default, int) and not isinstance(field.default, bool):
            descriptor.integer_range = [IntegerRange(
                from_value=int(-2**63 if low is None else low),
                to_value=int(2**63 - 1 if high is None else high), step=1)]
    return descriptor


def declare_config(node: Node, config_cls: type[ConfigBase], prefix: str = ""):
    """Declare one parameter per field of `config_cls` and build the config from them.

    Each descriptor carries the field's description, units, default, range and
    read-only flag (`config.setting`). Raises ConfigError (naming the parameter) when
    an override is invalid.
    """
    values = {}
    for field in config_cls.fields():
        default = field.default
        ros_default = list(default) if isinstance(default, tuple) else default
        if isinstance(default, tuple) and not default:
            ros_default = None  # an empty array has no ROS type: NOT_SET means "default"
        try:
            value = node.declare_parameter(prefix + field.name, ros_default,
                                           _descriptor(field, prefix)).value
        except InvalidParameterValueException as exc:
            raise ConfigError(f"parameter {prefix}{field.name}", str(exc)) from exc
        if value is None:
            continue
        if isinstance(default, tuple):
            value = list(value) if not isinstance(value, (str, bytes)) else value
        values[field.name] = value
    try:
        return config_cls.from_mapping(values)
    except ConfigError as exc:
        raise ConfigError(f"parameter {prefix}{exc.setting}", exc.reason) from exc


def watch_dynamic_parameters(node: Node, get: Callable[[], ConfigBase],
                             apply: Callable[[ConfigBase], None], prefix: str = "") -> None:
    """Accept run-time changes of the config's dynamic fields (`setting(dynamic=True)`):
    the new config is built and checked by the dataclass first; an invalid value is
    refused with the ConfigError's text, the running config untouched."""
    def on_set(parameters) -> SetParametersResult:
        changes = {}
        names = {f.name for f in get().fields()}
        for p in parameters:
            if p.name.startswith(prefix) and p.name[len(prefix):] in names:
                changes[p.name[len(prefix):]] = p.value
        if not changes:
            return SetParametersResult(successful=True)
        try:
            config = type(get()).from_mapping({**get().to_dict(), **changes})
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        apply(config)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)


# --- topics: built from the table of docs/topics.md (msg_adapters.TOPICS) -----------------

def topic_publisher(node: Node, topic: str, *, offered: bool = False):
    """A publisher of `topic` with the type and QoS of msg_adapters.TOPICS.

    Without rclpy's default event handlers (incompatible QoS / type warnings): each is a
    waitable the executor walks on every wake, and the eight publishers' 16 made a spin
    of estimator_node cost 450 instead of 270 us, once per input message. A subscriber
    with an incompatible QoS still reports it on its side (RViz, ``ros2 topic``); the
    inputs keep theirs, since there the warning is this node's to give."""
    from rclpy.event_handler import PublisherEventCallbacks

    from msg_adapters import TOPICS, ros

    return node.create_publisher(
        ros.message_class(TOPICS[topic].msgtype), topic, ros.qos_profile(topic, offered=offered),
        event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))


def topic_subscription(node: Node, topic: str, callback, *, overridable: bool = False):
    """A subscription to `topic` with the type and QoS of msg_adapters.TOPICS;
    `overridable`: its history, depth and reliability may be overridden by the
    standard ``qos_overrides.<topic>.subscription.*`` parameters (inputs)."""
    from msg_adapters import TOPICS, ros

    options = QoSOverridingOptions.with_default_policies() if overridable else None
    return node.create_subscription(ros.message_class(TOPICS[topic].msgtype), topic, callback,
                                    ros.qos_profile(topic), qos_overriding_options=options)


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


#: Environment variable choosing the executor of a node process (docs/topics.md,
#: "Executors"): "single" (the default) or "events".
EXECUTOR_ENV = "GLIDER_ADCP_NAV_EXECUTOR"


def make_executor():
    """The process's executor (`EXECUTOR_ENV`): rclpy's SingleThreadedExecutor, or its
    EventsExecutor (rclpy.experimental, C++), which does not rebuild a wait set for every
    message: a third less estimator CPU in a 30-dive replay at 400x (bench_replay.py
    --executor). The vehicle default stays the mature one: at 1x the executor costs
    about 0.5 % of a core. Raises ConfigError for an unknown name or an rclpy without
    the EventsExecutor."""
    choice = os.environ.get(EXECUTOR_ENV, "") or "single"
    if choice == "single":
        return SingleThreadedExecutor()
    if choice != "events":
        raise ConfigError(EXECUTOR_ENV, f"{choice!r} is not 'single' or 'events'")
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError as exc:
        raise ConfigError(EXECUTOR_ENV, "this rclpy has no rclpy.experimental."
                                        "EventsExecutor; use 'single'") from exc
    return EventsExecutor()


def spin_executor(executor) -> None:
    """Spin until shutdown. (The EventsExecutor's own spin() busy-waits, a core at 100 %,
    in rclpy 7.1; spin_once with a timeout blocks as it should.)"""
    if isinstance(executor, SingleThreadedExecutor):
        executor.spin()
        return
    while rclpy.ok():
        executor.spin_once(timeout_sec=0.5)


def _warn_unknown_parameters(node: Node) -> None:
    """Log the parameters given to `node` (file, -p) that it does not declare and no
    node of the package has: rcl ignores a misspelt name without a word."""
    from .params import unknown_parameter_names
    from .recorder_node import RecorderConfig
    from .replay_node import ReplayConfig

    given = getattr(node, "_parameter_overrides", None) or {}  # (rclpy keeps them there)
    unknown = [n for n in unknown_parameter_names(given, (RecorderConfig, ReplayConfig))
               if not node.has_parameter(n)]
    if unknown:
        node.get_logger().warning(
            f"ignored parameter(s) that no glider_adcp_nav node has (misspelt?): "
            f"{', '.join(unknown)}")


def spin_node(make_node: Callable[[], Node] | tuple, args=None,
              spin: Callable[[SingleThreadedExecutor, Node], None] | None = None) -> int:
    """The main() of every node: init, build, spin on the executor of `make_executor`,
    exit 0 on SIGINT/SIGTERM (ExternalShutdownException) and 2 on a configuration error.
    `make_node` may be a tuple of node factories: they share the process and the one
    executor (`onboard`)."""
    factories = make_node if isinstance(make_node, tuple) else (make_node,)
    try:
        rclpy.init(args=args)
    except _rclpy.RCLError as exc:  # a bad --params-file, -p or remapping: a usage error
        name = Path(sys.argv[0]).name or "node"  # (the executable: no node exists yet)
        why = str(exc).split(", at /")[0]  # (without rcl's source locations)
        print(f"{name}: error: {why}", file=sys.stderr)
        return 2
    nodes = []
    try:
        executor = make_executor()
        for factory in factories:
            nodes.append(factory())
            executor.add_node(nodes[-1])
        for node in nodes:  # operators (and tests) see when start-up is over
            _warn_unknown_parameters(node)
            node.get_logger().info("ready")
        if spin is None:
            spin_executor(executor)
        else:
            spin(executor, nodes[0])
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except _rclpy.RCLError:
        # SIGINT/SIGTERM shut the context down between the executor's ok() check and
        # its wait set ("the given context is not valid"): the same clean stop.
        if rclpy.ok():
            raise
        return 0
    except GliderAdcpNavError as exc:
        name = nodes[-1].get_name() if len(nodes) == len(factories) and nodes else \
            getattr(factories[len(nodes)], "__name__", "node")
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 2
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
