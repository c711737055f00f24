"""What a running graph says about itself: `surround-reid status`.

Every node of this package publishes /diagnostics once per ``diagnostics_period`` (its inputs,
its own work, its process). Where ROS 2 comes from PyPI there is no ``ros2 topic echo`` and no
rqt_robot_monitor to read them, so this listens for a few seconds and prints a node-by-node
summary (the worst level and every status that is not OK), the inputs' rates and losses, and
the nodes that discovery shows but that publish no diagnostics; ``--check`` turns the worst
level into the exit status, for scripts and health checks.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from surround_reid_ros.io.diagnostics import INPUT_INFIX, PROCESS_SUFFIX
from surround_reid_ros.io.topics import DIAGNOSTICS_TOPIC

LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
DISCOVERY_S = 5.0  # how long a listener waits to discover a first /diagnostics publisher (a loaded machine)
NOTHING_HEARD = 3  # exit status when no node answered (as monitoring plugins say "unknown")


@dataclass(frozen=True)
class LiveStatus:
    """One status as last received: its level, message and values."""

    name: str
    level: int
    message: str
    hardware_id: str
    values: dict[str, str]
    age_s: float  # seconds since it was received, when the listening ended

    @property
    def node(self) -> str:
        """The node that reports it: a status is named '<node fully qualified name>: <what>'."""
        return self.name.split(": ", 1)[0]

    @property
    def what(self) -> str:
        return self.name.split(": ", 1)[1] if ": " in self.name else self.name


@dataclass
class GraphStatus:
    """The statuses heard in a listening window, and what discovery showed meanwhile."""

    domain: str
    seconds: float
    statuses: dict[str, LiveStatus] = field(default_factory=dict)
    graph_nodes: list[str] = field(default_factory=list)  # every node discovery shows, this listener left out

    def nodes(self) -> list[str]:
        """The nodes that published /diagnostics, sorted."""
        return sorted({s.node for s in self.statuses.values()})

    def silent_nodes(self) -> list[str]:
        """Nodes in the graph that published no /diagnostics (players, recorders, other packages)."""
        reporting = set(self.nodes())
        return [n for n in self.graph_nodes if n not in reporting]

    def worst(self, node: str | None = None) -> int:
        levels = [s.level for s in self.statuses.values() if node is None or s.node == node]
        return max(levels, default=0)

    def to_json(self) -> dict:
        return {"domain": self.domain, "seconds": self.seconds, "nodes": self.nodes(),
                "nodes_without_diagnostics": self.silent_nodes(), "worst_level": LEVELS.get(self.worst(), "?"),
                "statuses": [{"name": s.name, "level": LEVELS.get(s.level, str(s.level)), "message": s.message,
                              "hardware_id": s.hardware_id, "age_s": round(s.age_s, 3), "values": s.values}
                             for s in sorted(self.statuses.values(), key=lambda s: s.name)]}


def _level(raw: object) -> int:
    return int(raw[0]) if isinstance(raw, bytes | bytearray) else int(raw)  # rclpy gives byte-typed fields as bytes


def listen(node, seconds: float, stop: Callable[[], bool] = lambda: False) -> GraphStatus:
    """Spin ``node`` (in no other executor) for ``seconds`` from the moment a first /diagnostics
    publisher is discovered (up to DISCOVERY_S, or ``seconds`` if longer, when none is), keeping
    the last of every status, and the graph's nodes as discovery shows them at the end."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor

    from surround_reid_ros.io.qos import reliable_qos

    heard: dict[str, tuple[float, object]] = {}

    def on_array(msg: DiagnosticArray) -> None:
        now = time.monotonic()
        for st in msg.status:
            heard[st.name] = (now, st)

    subscription = node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, on_array, reliable_qos())
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        start = time.monotonic()
        matched: float | None = None
        while not stop():
            executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            if matched is None and subscription.get_publisher_count() > 0:
                matched = now  # the window starts once a reporting node is seen, not while discovery runs
            if now >= (matched + seconds if matched is not None else start + max(seconds, DISCOVERY_S)):
                break
        me = (node.get_name(), node.get_namespace())
        graph = sorted(f"{ns.rstrip('/')}/{name}" for name, ns in node.get_node_names_and_namespaces()
                       if (name, ns) != me)
    finally:
        executor.remove_node(node)
        node.destroy_subscription(subscription)
    now = time.monotonic()
    out = GraphStatus(os.environ.get("ROS_DOMAIN_ID", "") or "0", seconds, graph_nodes=graph)
    for name, (at, st) in heard.items():
        out.statuses[name] = LiveStatus(name, _level(st.level), st.message, st.hardware_id,
                                        {kv.key: kv.value for kv in st.values}, now - at)
    return out


def format_status(status: GraphStatus, every: bool = False) -> str:
    """The node table (worst level, process, and each status that is not OK, or every status with
    ``every``), the inputs table, and the nodes without diagnostics."""
    from surround_reid_ros.evaluation.report import format_table

    nodes = status.nodes()
    head = (f"status: ROS_DOMAIN_ID {status.domain}, {status.seconds:g} s of {DIAGNOSTICS_TOPIC}: "
            f"{len(nodes)} node(s) reporting, worst level {LEVELS.get(status.worst(), '?')}")
    if not nodes:
        return head + "\n"
    rows = []
    for node in nodes:
        own = sorted((s for s in status.statuses.values() if s.node == node), key=lambda s: s.name)
        process = next((s for s in own if s.name.endswith(PROCESS_SUFFIX)), None)
        memory = process.values.get("rss_mib", "") if process else ""
        detail = [f"{LEVELS.get(s.level, s.level)} {s.what}: {s.message}" for s in own
                  if every or (s.level > 0 and INPUT_INFIX not in s.name)]
        if not every:  # inputs that are not OK, by what they say (the inputs table names each)
            grouped: dict[tuple[int, str], int] = {}
            for s in own:
                if s.level > 0 and INPUT_INFIX in s.name:
                    grouped[(s.level, s.message)] = grouped.get((s.level, s.message), 0) + 1
            detail += [f"{LEVELS.get(level, level)} {n} input{'s' if n > 1 else ''}: {message}"
                       for (level, message), n in sorted(grouped.items(), key=lambda g: (-g[0][0], g[0][1]))]
        detail = detail or ["ok"]
        for k, text in enumerate(detail):
            first = k == 0
            rows.append([node if first else "", LEVELS.get(status.worst(node), "?") if first else "",
                         (process.values.get("pid", "") if process else "") if first else "",
                         (f"{float(memory):.0f}" if memory else "") if first else "", text])
    out = [head, "", format_table(["node", "level", "pid", "MiB", "statuses" + ("" if every else " not OK")],
                                  rows, left=(0, 1, 4)).rstrip()]
    inputs = []
    for s in sorted(status.statuses.values(), key=lambda s: s.name):
        if INPUT_INFIX not in s.name:
            continue
        node, topic = s.name.split(INPUT_INFIX, 1)
        v = s.values
        inputs.append([node.rsplit("/", 1)[-1], topic, v.get("rate_hz", "?"), v.get("latency_ms_mean", "?"),
                       v.get("received", "?"), v.get("dropped", "?"), v.get("lost", "?"), v.get("missing", "?"),
                       v.get("publishers", "?"), s.message])
    if inputs:
        out += ["", format_table(["node", "input", "Hz", "ms", "received", "dropped", "lost", "missing", "publishers",
                                  "status"], inputs, "inputs", left=(0, 1, 9)).rstrip()]
    silent = status.silent_nodes()
    if silent:
        out += ["", f"in the graph without /diagnostics: {', '.join(silent)}"]
    return "\n".join(out) + "\n"


def write_status_json(status: GraphStatus, path: str | Path) -> Path:
    path = Path(path)
    path.write_text(json.dumps(status.to_json(), indent=1) + "\n")
    return path
