"""What a running graph says about itself: `surround-reid status`.

Every node of this package publishes /diagnostics once per ``diagnostics_period`` (its inputs,
its own work, its process). Where ROS 2 comes from PyPI there is no ``ros2 topic echo`` and no
rqt_robot_monitor to read them, so this listens for a few seconds and prints a node-by-node
summary (the worst level and every status that is not OK), the inputs' rates and losses, and
the nodes that discovery shows but that publish no diagnostics; ``--check`` turns the worst
level into the exit status, for scripts and health checks.

Two graphs on one domain have nodes of the same names: each of this package's diagnostics
messages carries its node's process status (its pid), so statuses are kept apart by the
process that sent them, and the nodes that report from more than one process are said.
"""

from __future__ import annotations

import json
import math
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from surround_reid_ros.core.errors import UserError
from surround_reid_ros.ros import diagnostic_names as diag
from surround_reid_ros.ros.diagnostic_names import DIAGNOSTICS_PERIOD_S, INPUT_INFIX, PID, PROCESS_SUFFIX, RSS_MIB
from surround_reid_ros.ros.topics import DIAGNOSTICS_TOPIC

LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
DISCOVERY_S = 5.0  # how long a listener waits to discover a first /diagnostics publisher (a loaded machine)
NOTHING_HEARD = 3  # exit status when no node answered (as monitoring plugins say "unknown")
TEXT_MAX = 300  # characters of a status message shown in a table
GONE_S = 3.0  # a process whose last diagnostics are this old at the end of the window has stopped sending
STALE_GRACE_S = 3.0  # more listening for a /diagnostics publisher not heard within the window
STALE = 3
# nodes that publish /diagnostics of others (a bag played): statuses named after them never come
RELAYS = ("/surround_reid_player", "/rosbag2_player")


def level_name(level: int) -> str:
    return LEVELS.get(level, f"level {level}")


def _one_line(text: str) -> str:
    text = " / ".join(part.strip() for part in str(text).splitlines() if part.strip())
    return text if len(text) <= TEXT_MAX else text[: TEXT_MAX - 3] + "..."


@dataclass(frozen=True)
class LiveStatus:
    """One status as last received: its level, message and values, and the process that sent it."""

    name: str
    level: int
    message: str
    hardware_id: str
    values: dict[str, str]
    age_s: float  # seconds since it was received, when the listening ended
    source: str = ""  # pid of the sending node's process (its process status), "" when it sent none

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
    seconds: float  # how long it listened
    statuses: dict[tuple[str, str], LiveStatus] = field(default_factory=dict)  # (source, name) -> status
    graph_nodes: list[str] = field(default_factory=list)  # every node discovery shows, this listener left out
    diagnostics_publishers: list[str] = field(default_factory=list)  # the nodes that publish /diagnostics
    interrupted: bool = False  # Ctrl-C ended the listening early

    def reporters(self) -> list[tuple[str, str]]:
        """(node, source) of every node heard, sorted."""
        return sorted({(s.node, s.source) for s in self.statuses.values()})

    def nodes(self) -> list[str]:
        """The names of the nodes that published /diagnostics, sorted."""
        return sorted({node for node, _ in self.reporters()})

    def quiet_for(self, node: str, source: str) -> float:
        """Seconds since the node's process last sent diagnostics, at the end of the window."""
        return min((s.age_s for s in self.statuses.values() if s.node == node and s.source == source),
                   default=float("inf"))

    def gone_after(self, node: str, source: str) -> float:
        """How long the node may be quiet before it has stopped sending: GONE_S, or twice its
        diagnostics period and a second where its process status says it (a slow period is no stop)."""
        periods = [s.values.get(DIAGNOSTICS_PERIOD_S, "") for s in self.statuses.values()
                   if s.node == node and s.source == source and s.name.endswith(PROCESS_SUFFIX)]
        try:
            period = max(float(p) for p in periods if p)
        except ValueError:  # none said, or not a number (another package's)
            return GONE_S
        return max(GONE_S, 2 * period + 1.0) if math.isfinite(period) else GONE_S

    def namesakes(self) -> dict[str, list[str]]:
        """Node names heard from more than one process that still sends -> those processes' pids:
        two graphs (a node restarted within the window has one process that stopped)."""
        sources: dict[str, list[str]] = {}
        for node, source in self.reporters():
            if self.quiet_for(node, source) < self.gone_after(node, source):
                sources.setdefault(node, []).append(source)
        return {node: pids for node, pids in sources.items() if len(pids) > 1}

    def silent_nodes(self) -> list[str]:
        """Nodes in the graph that publish no /diagnostics (players, recorders, other packages)."""
        publishing = set(self.diagnostics_publishers) | set(self.nodes())
        return [n for n in self.graph_nodes if n not in publishing]

    def not_heard(self) -> list[str]:
        """Nodes that publish /diagnostics but sent no status named after them in the window: a node
        stuck in a callback, or busy past its diagnostics period. (Statuses are named '<node>: ...'
        by this package and by diagnostic_updater, which leaves the namespace out.)"""
        named = set(self.nodes())
        return [p for p in self.diagnostics_publishers
                if p not in named and p.rsplit("/", 1)[-1] not in named and not p.startswith(RELAYS)]

    def stopped(self) -> list[tuple[str, str]]:
        """(node, source) of processes that stopped sending within the window with no other process of
        the node's name sending since (a node restarted has a newer one): stuck or gone."""
        quiet = [(node, source, self.quiet_for(node, source) >= self.gone_after(node, source))
                 for node, source in self.reporters()]
        fresh = {node for node, _, gone in quiet if not gone}
        return [(node, source) for node, source, gone in quiet if gone and node not in fresh]

    def worst(self, node: str | None = None, source: str | None = None) -> int:
        levels = [s.level for s in self.statuses.values()
                  if (node is None or s.node == node) and (source is None or s.source == source)]
        if node is None and source is None:
            if self.not_heard() or self.stopped():
                levels.append(STALE)
        elif (node, source) in self.stopped():
            levels.append(STALE)
        return max(levels, default=0)

    def to_json(self) -> dict:
        return {"domain": self.domain, "seconds": round(self.seconds, 3), "nodes": self.nodes(),
                "reported_from_several_processes": self.namesakes(),
                "nodes_without_diagnostics": self.silent_nodes(),
                "not_heard": self.not_heard(),
                "stopped_sending": [{"node": node, "pid": source} for node, source in self.stopped()],
                "worst_level": level_name(self.worst()) if self.statuses or self.not_heard() else None,
                "statuses": [{"name": s.name, "level": level_name(s.level), "message": s.message,
                              "hardware_id": s.hardware_id, "pid": s.source, "age_s": round(s.age_s, 3),
                              "values": s.values}
                             for s in sorted(self.statuses.values(), key=lambda s: (s.name, s.source))]}


def _level(raw: object) -> int:
    return int(raw[0]) if isinstance(raw, bytes | bytearray) else int(raw)  # rclpy gives byte-typed fields as bytes


def _source_of(array) -> str:
    """The pid in the array's process status (this package's nodes send one in every array)."""
    for st in array.status:
        if st.name.endswith(PROCESS_SUFFIX):
            for kv in st.values:
                if kv.key == PID:
                    return kv.value
    return ""


def listen(node, seconds: float, stop: Callable[[], bool] = lambda: False) -> GraphStatus:
    """Spin ``node`` (in no other executor) for ``seconds`` from the moment a first /diagnostics
    publisher is discovered (up to DISCOVERY_S, or ``seconds`` if longer, when none is), keeping
    the last of every status per sending process, and the graph's nodes as discovery shows them
    at the end."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor

    from surround_reid_ros.ros.qos import reliable_qos

    heard: dict[tuple[str, str], tuple[float, object]] = {}

    def on_array(msg: DiagnosticArray) -> None:
        now, source = time.monotonic(), _source_of(msg)
        for st in msg.status:
            heard[(source, st.name)] = (now, st)

    subscription = node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, on_array, reliable_qos())
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    start = time.monotonic()
    try:
        matched: float | None = None
        graced = False
        while not stop():
            executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            if matched is None and subscription.get_publisher_count() > 0:
                matched = now  # the window starts once a reporting node is seen, not while discovery runs
            if now >= (matched + seconds if matched is not None else start + max(seconds, DISCOVERY_S)):
                publishers = _diagnostics_publishers(node)
                heard_nodes = GraphStatus("", 0.0, {k: _live(k[0], st, 0.0) for k, (_, st) in heard.items()},
                                          diagnostics_publishers=publishers)
                if graced or not heard_nodes.not_heard():
                    break
                graced, seconds = True, seconds + STALE_GRACE_S  # once: a loaded node may be a little late
        me = (node.get_name(), node.get_namespace())
        graph = sorted(f"{ns.rstrip('/')}/{name}" for name, ns in node.get_node_names_and_namespaces()
                       if (name, ns) != me)
        publishers = _diagnostics_publishers(node)
    finally:
        executor.remove_node(node)
        node.destroy_subscription(subscription)
    now = time.monotonic()
    out = GraphStatus(os.environ.get("ROS_DOMAIN_ID", "") or "0", now - start, graph_nodes=graph,
                      diagnostics_publishers=publishers, interrupted=stop())
    for (source, name), (at, st) in heard.items():
        out.statuses[(source, name)] = _live(source, st, now - at)
    return out


def _live(source: str, st, age_s: float) -> LiveStatus:
    return LiveStatus(st.name, _level(st.level), st.message, st.hardware_id, {kv.key: kv.value for kv in st.values},
                      age_s, source)


def _diagnostics_publishers(node) -> list[str]:
    """The nodes publishing /diagnostics, by name (an endpoint whose node discovery has not named yet,
    or no longer can, which rmw gives as _NODE_NAME_UNKNOWN_, is left out)."""
    return sorted({f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                   for i in node.get_publishers_info_by_topic(DIAGNOSTICS_TOPIC) if "_UNKNOWN_" not in i.node_name})


def _mib(text: str) -> str:
    try:
        return f"{float(text):.0f}"
    except ValueError:  # another package's process status: as it came
        return _one_line(text)[:12]


def format_status(status: GraphStatus, every: bool = False) -> str:
    """The node table (worst level, process, and each status that is not OK, or every status with
    ``every``), the inputs table, and the nodes without diagnostics."""
    from surround_reid_ros.core.text import format_table

    reporters = status.reporters()
    twins = status.namesakes()
    unheard = status.not_heard()
    if not reporters and not unheard:
        return (f"status: ROS_DOMAIN_ID {status.domain}, {status.seconds:.1f} s of {DIAGNOSTICS_TOPIC}: "
                "no node reporting\n")
    head = (f"status: ROS_DOMAIN_ID {status.domain}, {status.seconds:.1f} s of {DIAGNOSTICS_TOPIC}"
            f"{' (interrupted)' if status.interrupted else ''}: {len(reporters)} node(s) reporting"
            f"{f', {len(unheard)} not heard from' if unheard else ''}, worst level {level_name(status.worst())}")
    out = [head]
    if twins:
        out.append("several processes report nodes of one name (two graphs on this domain and namespace?): "
                   + "; ".join(f"{node} (pids {', '.join(p or '?' for p in pids)})" for node, pids in twins.items()))

    several = {node for node, _ in reporters if sum(n == node for n, _ in reporters) > 1}

    def shown_name(node: str, source: str) -> str:
        return f"{node} [{source or '?'}]" if node in several else node

    rows = []
    for node, source in reporters:
        own = sorted((s for s in status.statuses.values() if s.node == node and s.source == source),
                     key=lambda s: s.name)
        process = next((s for s in own if s.name.endswith(PROCESS_SUFFIX)), None)
        memory = process.values.get(RSS_MIB, "") if process else ""
        detail = [f"{level_name(s.level)} {_one_line(s.what)}: {_one_line(s.message)}" for s in own
                  if every or (s.level > 0 and INPUT_INFIX not in s.name)]
        if not every:  # inputs that are not OK, by what they say (the inputs table names each)
            grouped: dict[tuple[int, str], list[str]] = {}  # by what they say, their numbers aside
            for s in own:
                if s.level > 0 and INPUT_INFIX in s.name:
                    text = _one_line(s.message)
                    grouped.setdefault((s.level, re.sub(r"\d+(\.\d+)?", "#", text)), []).append(text)
            detail += [f"{level_name(level)} {len(texts)} input{'s' if len(texts) > 1 else ''}: {texts[0]}"
                       + (" (or so)" if len(set(texts)) > 1 else "")
                       for (level, _), texts in sorted(grouped.items(), key=lambda g: (-g[0][0], g[0][1]))]
        detail = detail or ["ok"]
        quiet = status.quiet_for(node, source)
        if quiet >= status.gone_after(node, source):  # a process that stopped within the window (restarted, stopped)
            detail.insert(0, f"(stopped sending {quiet:.0f} s before the end)")
        for k, text in enumerate(detail):
            first = k == 0
            rows.append([shown_name(node, source) if first else "",
                         level_name(status.worst(node, source)) if first else "",
                         (process.values.get(PID, "") if process else "") if first else "",
                         (_mib(memory) if memory else "") if first else "", text])
    for node in unheard:  # discovery shows its /diagnostics publisher, and nothing of it came
        rows.append([node, level_name(STALE), "", "", f"publishes {DIAGNOSTICS_TOPIC} but sent nothing in "
                     f"{status.seconds:.1f} s: stuck in a callback, or busy past its diagnostics period"])
    out += ["", format_table(["node", "level", "pid", "MiB", "statuses" + ("" if every else " not OK")],
                             rows, left=(0, 1, 4)).rstrip()]
    inputs = []
    for s in sorted(status.statuses.values(), key=lambda s: (s.name, s.source)):
        if INPUT_INFIX not in s.name:
            continue
        node, topic = s.name.split(INPUT_INFIX, 1)
        v = s.values
        short = node.rsplit("/", 1)[-1]
        inputs.append([f"{short} [{s.source or '?'}]" if node in several else short, _one_line(topic),
                       *(_one_line(v.get(k, "?"))[:12] for k in (diag.RATE_HZ, diag.LATENCY_MS_MEAN, diag.RECEIVED,
                                                               diag.DROPPED, diag.LOST, diag.MISSING, diag.PUBLISHERS)),
                       _one_line(s.message)])
    if inputs:
        out += ["", format_table(["node", "input", "Hz", "ms", "received", "dropped", "lost", "missing", "publishers",
                                  "status"], inputs, "inputs", left=(0, 1, 9)).rstrip()]
    silent = status.silent_nodes()
    if silent:
        out += ["", f"in the graph without /diagnostics: {', '.join(silent)}"]
    return "\n".join(out) + "\n"


def check_json_path(path: str | Path) -> Path:
    """Where ``--json`` will write, refused before any listening when it cannot be written."""
    path = Path(path)
    if path.is_dir():
        raise UserError(f"--json {path}: that is a folder; name a file")
    if not path.parent.is_dir():
        raise UserError(f"--json {path}: the folder {path.parent} does not exist")
    existed = path.exists()
    try:  # the one test that holds for root and /proc alike: open it for writing, without truncating
        with path.open("a"):
            pass
    except OSError as exc:
        raise UserError(f"--json {path}: {exc.strerror or exc}") from None
    if not existed:
        path.unlink(missing_ok=True)
    return path


def write_status_json(status: GraphStatus, path: str | Path) -> Path:
    path = check_json_path(path)
    try:
        path.write_text(json.dumps(status.to_json(), indent=1) + "\n")
    except OSError as exc:
        raise UserError(f"--json {path}: {exc.strerror or exc}") from None
    return path
