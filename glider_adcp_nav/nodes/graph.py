"""Run the onboard graph as separate processes on a bag: what the demo and the graph
regression test do.

estimator_node, postdive_node and recorder_node are started from their console scripts
(beside the running Python, i.e. .venv/bin), on a private domain id with localhost-only
discovery; replay_node then publishes the bag at `rate`. A monitor node in this process
watches /diagnostics until both nodes report every input message of the bag received
and nothing held back (and the post-dive solve finished); then every process gets
SIGINT and the recorder closes its bag. Child processes are always cleaned up.
"""

from __future__ import annotations

import os
import random
import signal
import struct
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import GliderAdcpNavError
from .params import format_value

NODE_NAMES = ("estimator", "postdive")
#: Wall-clock skew between topics the nodes tolerate during a replay (s).
REORDER_WALL_S = 0.5
#: Outputs the recorder must be subscribed to before the replay starts.
RECORDED_OUTPUTS = ("current_profile", "odometry", "datum", "dive/profiles", "dive/path",
                    "prior_profile", "prior_handover")


class GraphError(GliderAdcpNavError):
    """The graph did not start or did not finish processing the bag."""


@dataclass
class GraphRun:
    recorded_bag: Path
    input_counts: Counter
    return_codes: dict
    logs: dict
    replay_wall_s: float
    processing_wall_s: float
    diagnostics: dict = field(default_factory=dict)
    nodes: tuple = NODE_NAMES
    #: node -> {"cpu_s", "peak_rss_mib"} read just before the processes were stopped
    process_usage: dict = field(default_factory=dict)
    #: with run_graph(latency=True): {ensemble stamp s: odometry arrival - ensemble
    #: arrival s}
    odometry_latency_s: dict = field(default_factory=dict)


def executable(name: str) -> str:
    """A console script installed beside the running interpreter (pip -e puts them in
    .venv/bin), else on PATH."""
    path = Path(sys.executable).parent / name
    return str(path) if path.exists() else name


def bag_input_counts(bag) -> Counter:
    """Messages per input topic (relative name) of a bag."""
    from msg_adapters import INPUT_STREAMS

    from ..io.bag import iter_bag_raw

    counts = Counter()
    for topic, _msgtype, _t, _data in iter_bag_raw(bag):
        name = topic.rsplit("/", 2)
        rel = "/".join(name[-2:]) if "/".join(name[-2:]) in INPUT_STREAMS else name[-1]
        if rel in INPUT_STREAMS:
            counts[rel] += 1
    return counts


def _ros_args(namespace: str, params: dict | None, params_files=(), node: str = "") -> list[str]:
    """``--ros-args`` of a node process; `node` prefixes each -p (``-p estimator:key:=v``)
    so that in a one-process graph a parameter reaches only its node."""
    args = ["--ros-args"]
    if namespace:
        args += ["-r", f"__ns:=/{namespace.strip('/')}"]
    for params_file in params_files:
        if params_file:
            args += ["--params-file", str(params_file)]
    for key, value in (params or {}).items():
        args += ["-p", f"{node + ':' if node else ''}{key}:={format_value(value)}"]
    return args


def reliable_input_overrides(namespace: str = "") -> dict:
    """QoS override parameters (``qos_overrides.<topic>.subscription.*``) making a
    node's input subscriptions reliable keep-all, as the replay offers: a replay flood
    then loses nothing (the default sensor-data subscriptions may drop under load)."""
    from msg_adapters import INPUT_STREAMS, topic_name

    overrides = {}
    for topic in INPUT_STREAMS:
        base = f"qos_overrides.{topic_name(topic, namespace)}.subscription."
        overrides[base + "reliability"] = "reliable"
        overrides[base + "history"] = "keep_all"
    return overrides


def write_overrides_file(path, overrides: dict) -> Path:
    """A --params-file applying `overrides` to every node (keys with '/' cannot go
    through ``-p``)."""
    import yaml

    path = Path(path)
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": overrides}}))
    return path


class _Monitor:
    """In-process node: latest diagnostics per node, and subscriber counts."""

    def __init__(self, domain_id: int, namespace: str):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor

        from msg_adapters import ros

        self._rclpy = rclpy
        self.domain_id = domain_id
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        ns = f"/{namespace.strip('/')}" if namespace else None
        self.node = rclpy.create_node("graph_monitor", context=self.context,
                                      **({"namespace": ns} if ns else {}))
        self.status: dict[str, dict] = {}
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag,
                                      ros.qos_profile("/diagnostics"))
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def track_latency(self, input_topic: str, output_topic: str) -> None:
        """Record the arrival (monotonic s) of each stamp on both topics, raw (the header
        stamp is the first field of both messages): `latencies_s()` pairs them."""
        from msg_adapters.ros import qos_profile

        from .replay_node import message_class

        self.arrivals = {input_topic: {}, output_topic: {}}
        self._latency_topics = (input_topic, output_topic)
        for topic in (input_topic, output_topic):
            types = {"adcp/ensemble": "sensor_msgs/msg/PointCloud2",
                     "odometry": "nav_msgs/msg/Odometry"}
            # The profile the nodes use on the topic: it matches its publishers.
            self.node.create_subscription(
                message_class(types[topic]), topic,
                lambda data, t=topic: self._arrived(t, data), qos_profile(topic), raw=True)

    def _arrived(self, topic: str, data: bytes) -> None:
        now = time.monotonic()
        sec, nanosec = struct.unpack_from("<iI", data, 4)  # after the CDR header
        self.arrivals[topic].setdefault(sec * 1_000_000_000 + nanosec, now)

    def latencies_s(self) -> dict[float, float]:
        """{stamp (s): output arrival minus input arrival (s)}, for the stamps seen on
        both."""
        inp, out = (self.arrivals[t] for t in self._latency_topics)
        return {k * 1e-9: out[k] - inp[k] for k in inp if k in out}

    def _on_diag(self, msg):
        from msg_adapters import ros as adapters

        for status in adapters.diagnostics_from_msg(msg):
            for name in NODE_NAMES:
                if f"/{name}:" in status["name"] or status["name"].startswith(name + ":"):
                    self.status[name] = status

    def spin_until(self, condition, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return condition()

    def subscribers(self, topic: str) -> int:
        return self.node.count_subscribers(self.node.resolve_topic_name(topic))

    def close(self):
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
        self._rclpy.try_shutdown(context=self.context)


def _quiet_domain_monitor(domain_id: int | None, namespace: str, tries: int = 10,
                          wait_s: float = 0.5) -> _Monitor:
    """A monitor on a domain id where no other node is seen within 0.5 s. Random domain
    ids (1-101, as the tests use) collide now and then on a machine shared by several
    engineers; a collision would mix two graphs' messages."""
    rng = random.SystemRandom()
    for _ in range(tries):
        monitor = _Monitor(domain_id or rng.randint(1, 101), namespace)
        monitor.spin_until(lambda: False, wait_s)
        others = [n for n, _ns in monitor.node.get_node_names_and_namespaces()
                  if n != "graph_monitor"]
        if not others or domain_id:
            return monitor
        monitor.close()
    raise GraphError(f"no quiet ROS domain found in {tries} tries")


def quiet_domain_id(wait_s: float = 0.5, tries: int = 10) -> int:
    """A random domain id (1-101) on which no node shows up within `wait_s`: for tests
    and benches sharing a machine (a collision mixes two graphs' messages)."""
    monitor = _quiet_domain_monitor(None, "", tries=tries, wait_s=wait_s)
    domain_id = monitor.domain_id
    monitor.close()
    return domain_id


def node_done(status: dict, counts: Counter) -> bool:
    """True when a node's diagnostics show every input received and none held back."""
    values = status.get("values", {})
    if values.get("held_for_ordering") != "0" or values.get("dives_solving", "0") != "0":
        return False
    return all(values.get(f"received.{topic}") == str(n) for topic, n in counts.items())


def run_graph(bag, out_dir, *, rate: float = 200.0, namespace: str = "",
              estimator_params: dict | None = None, postdive_params: dict | None = None,
              params_dir=None, clock: bool = False, domain_id: int | None = None,
              start_timeout_s: float = 60.0, finish_timeout_s: float = 120.0,
              nodes=NODE_NAMES, replay_params: dict | None = None,
              one_process: bool = False, reliable_inputs: bool = True,
              latency: bool = False, executor: str = "") -> GraphRun:
    """Replay `bag` through the graph; the outputs are recorded to out_dir/recorded.

    `nodes`: which of estimator/postdive to start (the demo runs what exists).
    `params_dir`: a folder with estimator.yaml / postdive.yaml passed as --params-file.
    `one_process`: both nodes in one `onboard_node` process (one executor).
    `reliable_inputs`: override the nodes' input QoS to reliable keep-all (what the
    replay offers), so that a flood loses nothing.
    `latency`: measure odometry latency (`GraphRun.odometry_latency_s`: the arrival of
    each odometry at this process minus that of the ADCP ensemble with its stamp).
    `executor`: the executor of every process started (nodes, recorder, replay: "single"
    or "events", `runtime.make_executor`); empty = this process's
    GLIDER_ADCP_NAV_EXECUTOR, else the default.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    recorded = out_dir / "recorded"
    log_dir = Path(tempfile.mkdtemp(prefix="graph_logs_", dir=out_dir))
    os.environ.setdefault("ROS_LOG_DIR", str(log_dir / "ros"))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    counts = bag_input_counts(bag)
    node_params = {"estimator": dict(estimator_params or {}),
                   "postdive": dict(postdive_params or {})}
    # A replay at rate R turns a wall-clock delay between topics into R times as much
    # measurement time: hold inputs for 0.5 s of wall time (the scheduling hiccups of a
    # loaded machine), unless the caller chose a window.
    for p in node_params.values():
        p.setdefault("reorder_window_s", max(10.0, REORDER_WALL_S * float(rate)))
    if clock:
        for p in node_params.values():
            p["use_sim_time"] = True
    procs: dict[str, subprocess.Popen] = {}

    def start(name, argv):
        with open(log_dir / f"{name}.log", "w") as log:
            procs[name] = subprocess.Popen(argv, env=env, stdout=log, stderr=subprocess.STDOUT)

    monitor = _quiet_domain_monitor(domain_id, namespace)
    domain_id = monitor.domain_id
    if latency:
        monitor.track_latency("adcp/ensemble", "odometry")
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_LOG_DIR=str(log_dir / "ros"),
               PYTHONUNBUFFERED="1")
    if executor:
        from .runtime import EXECUTOR_ENV

        env[EXECUTOR_ENV] = executor
    replay_wall = processing_wall = float("nan")
    try:
        start("recorder", [executable("recorder_node")] + _ros_args(
            namespace, {"output": str(recorded), "use_sim_time": clock}))
        overrides = write_overrides_file(log_dir / "qos_overrides.yaml",
                                         reliable_input_overrides(namespace)) \
            if reliable_inputs else None
        files = {name: [Path(params_dir) / f"{name}.yaml" if params_dir else None, overrides]
                 for name in nodes}
        if one_process:
            argv = [executable("onboard_node")] + _ros_args(
                namespace, {}, [f for name in nodes for f in files[name][:1]] + [overrides])
            for name in nodes:
                argv += _ros_args("", node_params[name], node=name)[1:]
            start("onboard", argv)
        else:
            for name in nodes:
                start(name, [executable(f"{name}_node")] + _ros_args(
                    namespace, node_params[name], files[name]))
        outputs = [t for t in RECORDED_OUTPUTS
                   if ("estimator" in nodes
                       or not t.startswith(("current", "odometry", "datum")))
                   and ("postdive" in nodes or not t.startswith(("dive", "prior")))]
        # The recorder subscribes once it sees a publisher; nodes must be up and reporting.
        ready = monitor.spin_until(
            lambda: all(n in monitor.status for n in nodes)
            and all(monitor.subscribers(t) >= 1 for t in outputs)
            or any(p.poll() is not None for p in procs.values()), start_timeout_s)
        dead = {n: p.returncode for n, p in procs.items() if p.poll() is not None}
        if not ready or dead:
            raise GraphError(f"graph did not start (exited: {dead}); logs in {log_dir}")
        started = time.monotonic()
        start("replay", [executable("replay_node")] + _ros_args(
            namespace, {"bag": str(bag), "rate": float(rate), "clock": clock,
                        "min_subscribers": len(nodes), "wait_for_subscribers_s": 30.0,
                        **(replay_params or {})}))
        finished = monitor.spin_until(
            lambda: procs["replay"].poll() is not None
            and all(node_done(monitor.status.get(n, {}), counts) for n in nodes),
            finish_timeout_s + sum(counts.values()) / 100.0)
        processing_wall = time.monotonic() - started
        replay_wall = processing_wall
        if not finished:
            raise GraphError(f"graph did not finish the bag in time; logs in {log_dir}: "
                             f"{ {n: monitor.status.get(n, {}).get('values') for n in nodes} }")
        # The last dive's prior reaches the estimator after the post-dive node reported
        # done, and is held for ordering until the estimator's idle flush: wait for both
        # nodes to report done again, then one more diagnostics period so the recorder
        # has the final counts too.
        monitor.spin_until(lambda: False, 1.5)
        monitor.spin_until(lambda: all(node_done(monitor.status.get(n, {}), counts)
                                       for n in nodes), 10.0)
        monitor.spin_until(lambda: False, 1.5)
    finally:
        usage = {n: process_usage(p.pid) for n, p in procs.items() if p.poll() is None}
        codes = stop_processes(procs)
        monitor_status = dict(monitor.status)
        latencies = monitor.latencies_s() if latency else {}
        monitor.close()
    logs = {n: (log_dir / f"{n}.log").read_text() for n in procs}
    return GraphRun(recorded, counts, codes, logs, replay_wall, processing_wall,
                    monitor_status, tuple(nodes), usage, latencies)


def process_usage(pid: int) -> dict:
    """CPU seconds (user + system) and peak RSS (MiB) of a live process, from /proc
    (empty where /proc is not available)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return {}
    ticks = os.sysconf("SC_CLK_TCK")
    hwm = next((int(line.split()[1]) for line in status.splitlines()
                if line.startswith("VmHWM:")), 0)
    return {"cpu_s": (int(stat[11]) + int(stat[12])) / ticks, "peak_rss_mib": hwm / 1024.0}


def stop_processes(procs: dict, timeout_s: float = 20.0) -> dict:
    """SIGINT every running process of `procs` (name -> Popen), wait up to `timeout_s`
    for each, kill what does not exit; name -> exit code."""
    for proc in procs.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    codes = {}
    for name, proc in procs.items():
        try:
            codes[name] = proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            codes[name] = proc.wait()
    return codes
