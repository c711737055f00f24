"""Start the node graph of a params file, supervise it, stop it cleanly.

Two modes, as ``ros2 launch`` setups usually offer: all nodes in one process on
one executor (cheapest, the default), or one process per node (isolation; a
crash takes only its own process). Either way a node that dies is reported by
name and ends the launch with a non-zero status; Ctrl-C / SIGTERM stops every
node and returns 0, after each node has worked off and published what it had received
(``drain``, within the nodes' ``drain_timeout_s``).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections import deque
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from rclpy.duration import Duration
from rclpy.exceptions import NameValidationException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.validate_namespace import validate_namespace
from rclpy.validate_node_name import validate_node_name

from surround_reid_ros.core.errors import ParameterError, UserError, first_line
from surround_reid_ros.pipeline.graph_file import GraphSpec, NodeEntry, load_graph, load_params_yaml
from surround_reid_ros.ros.nodes.base import NodeFailure, SurroundNode
from surround_reid_ros.ros.nodes.registry import resolve
from surround_reid_ros.ros.runtime.graph import network_threads, usable_cpus
from surround_reid_ros.ros.runtime.session import StopFlag, ros_context


def ros_args(params_file: Path | None, use_sim_time: bool) -> list[str]:
    args = ["--ros-args"]
    if params_file is not None:
        args += ["--params-file", str(params_file)]
    if use_sim_time:
        args += ["-p", "use_sim_time:=true"]
    return args


def _log(text: str) -> None:
    print(f"launch: {text}", file=sys.stderr, flush=True)


def create_node(entry: NodeEntry) -> Node:
    try:
        cls = resolve(entry.type)
    except LookupError as exc:
        raise ParameterError(f"node {entry.fqn}: {exc}") from None
    try:  # before the node exists: rcl warns about a half-made node otherwise
        validate_node_name(entry.name)
        validate_namespace(entry.namespace if entry.namespace.startswith("/") else f"/{entry.namespace}")
    except NameValidationException as exc:  # rclpy's own messages run over several lines
        raise UserError(f"node {entry.fqn}: {first_line(exc).rstrip(':')}") from None
    return cls(entry.name, namespace=entry.namespace)


QUIET_S = 0.25  # no input for this long: what the upstream nodes had to send has come
UPSTREAM_WAIT = 3  # a node waiting for its upstream node processes to stop gives them this many drain_timeout_s
# (an upstream node overruns its own by the frame it is working on; the launcher kills after 15 s)
ACK_S = 0.5  # least time given to the subscribers' acknowledgements of the last messages


@dataclass
class Drained:
    """What stopping did: frames published per node meanwhile, seconds taken, whether inputs settled."""

    frames: dict[str, int]
    seconds: float
    settled: bool
    limit_s: float = 0.0  # the time stopping had: drain_timeout_s, or UPSTREAM_WAIT times it with peers
    upstream: tuple[str, ...] = ()  # the graph's nodes in other processes still there at the end

    def line(self) -> str:
        done = ", ".join(f"{name} {n}" for name, n in self.frames.items() if n)
        text = (f"published {sum(self.frames.values())} more frame(s) of what the nodes had received ({done})"
                if done else "nothing was left to publish")
        if not self.settled:
            why = (f"{', '.join(self.upstream)} had not stopped yet" if self.upstream
                   else "inputs were still coming")
            text += f"; {why} when the {self.limit_s:.1f} s for stopping ran out"
        return f"stopping: {text}, in {self.seconds:.1f} s"


def _upstream_alive(nodes: Sequence[SurroundNode], peers: Collection[str]) -> tuple[str, ...]:
    """The nodes of the graph in other processes (``peers``, fully qualified names) that still
    publish one of these nodes' inputs: they are still stopping, and their last messages may come."""
    alive: set[str] = set()
    if not peers:
        return ()
    for node in nodes:
        for topic in node._input_subscriptions:
            for info in node.get_publishers_info_by_topic(topic):
                name = f"{info.node_namespace.rstrip('/')}/{info.node_name}"
                if name in peers:
                    alive.add(name)
    return tuple(sorted(alive))


def _spin_until_quiet(executor: SingleThreadedExecutor, nodes: Sequence[SurroundNode], deadline: float,
                      peers: Collection[str] = ()) -> bool:
    """Spin (the nodes' timers do their usual work) until for QUIET_S no input came and no node
    published a frame (what one node publishes is another's input), and no upstream node of the
    graph in another process is still there; False at the deadline."""

    def activity() -> int:
        return sum(n.received() + n.frames_out() for n in nodes)

    seen, quiet_since = activity(), time.monotonic()
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
        now, count = time.monotonic(), activity()
        if count != seen:
            seen, quiet_since = count, now
        elif now - quiet_since >= QUIET_S and not _upstream_alive(nodes, peers):
            return True
    return False


def drain(executor: SingleThreadedExecutor, nodes: Sequence[Node], peers: Collection[str] = ()) -> Drained:
    """Stop without losing what the nodes received: spin until the inputs settle (upstream nodes,
    in this process or another, send their last), have each node work off what it holds
    (``SurroundNode.drain``), and again until a round has nothing to do; then publish a last
    /diagnostics and wait for the subscribers to acknowledge the reliable outputs. All within the
    nodes' ``drain_timeout_s``; nodes whose inputs come from ``peers`` (the graph's other node
    processes, stopping at the same time) wait for those to leave first, up to three times as long: an
    upstream node leaves once its subscribers have acknowledged its last messages, so when its
    publishers are gone, all it had has arrived."""
    start = time.monotonic()
    ours = [n for n in nodes if isinstance(n, SurroundNode)]
    timeout = max((float(n.params["drain_timeout_s"]) for n in ours), default=0.0)
    before = {n: n.frames_out() for n in ours}
    if timeout <= 0:
        return Drained({n.get_fully_qualified_name(): 0 for n in ours}, 0.0, True)
    limit = timeout * (UPSTREAM_WAIT if peers else 1)
    deadline = start + limit
    while True:
        settled = _spin_until_quiet(executor, ours, deadline, peers)
        worked = 0
        for node in ours:
            try:
                worked += node.drain()
            except Exception as exc:
                raise NodeFailure(node.get_fully_qualified_name(), exc) from exc
        if (settled and not worked) or time.monotonic() >= deadline:
            break
    for node in ours:
        node.publish_diagnostics()
    acked_by = max(deadline, time.monotonic() + ACK_S)  # the last /diagnostics has just gone out
    for node in nodes:
        for publisher in node.publishers:
            if publisher.topic_name not in ("/parameter_events", "/rosout"):  # rclpy's own
                left = max(acked_by - time.monotonic(), 0.0)
                publisher.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
    frames = {n.get_fully_qualified_name(): n.frames_out() - before[n] for n in ours}
    return Drained(frames, time.monotonic() - start, settled, limit, () if settled else _upstream_alive(ours, peers))


def _spin(nodes: Sequence[Node], stop: StopFlag, ending: str = "stopping the graph",
          peers: Collection[str] = ()) -> int:
    executor = SingleThreadedExecutor()
    for node in nodes:
        executor.add_node(node)
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
        drained = drain(executor, nodes, peers)
        if any(drained.frames.values()) or not drained.settled:
            _log(drained.line())
    except NodeFailure as exc:
        _log(f"{exc}; {ending}")
        return 1
    finally:
        executor.shutdown(timeout_sec=1.0)
    return 0


def launch_in_process(graph: GraphSpec, stop: StopFlag, use_sim_time: bool = False) -> int:
    with ros_context(ros_args(graph.params_file, use_sim_time)):
        nodes: list[Node] = []
        try:
            for entry in graph.nodes:
                nodes.append(create_node(entry))
            _log(f"graph up: {len(nodes)} node(s) in one process: {', '.join(e.fqn for e in graph.nodes)}")
            status = _spin(nodes, stop)
        finally:
            for node in nodes:
                node.destroy_node()
    if status == 0:
        _log("stopped")
    return status


def _describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f"was killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"was killed by signal {-code}"
    return f"exited with status {code}"


def _prctl() -> Callable[..., int] | None:
    """libc's prctl on Linux, looked up in the launcher (not in a freshly forked child)."""
    if not sys.platform.startswith("linux"):
        return None
    import ctypes

    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


def _node_process_setup(launcher_pid: int, prctl: Callable[..., int] | None) -> None:
    """In a node process before it runs (``preexec_fn``): ignore Ctrl-C until the node's own
    handler is in place (a node still importing torch must not die with a traceback; the
    shutdown repeats the signal), and on Linux end with the launcher: a SIGTERM when it dies,
    even by SIGKILL, so that no node outlives it and goes on publishing into the graph."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if prctl is not None:
        prctl(1, signal.SIGTERM)  # 1: PR_SET_PDEATHSIG
        if os.getppid() != launcher_pid:  # the launcher died before the line above
            os._exit(1)


RESPAWN_WINDOW_S = 60.0  # a node that dies more than ``respawn`` times within this is in a crash loop
RESPAWN_DELAY_S = 1.0  # wait before a dead node is started again


def launch_processes(graph: GraphSpec, stop: StopFlag, use_sim_time: bool = False, grace_s: float = 15.0,
                     respawn: int = 0) -> int:
    """One process per node. ``respawn`` > 0: a node process that dies is started again, up to that
    many times within RESPAWN_WINDOW_S; one that dies more often is a crash loop and ends the launch."""
    procs: dict[NodeEntry, subprocess.Popen[bytes]] = {}
    deaths: dict[NodeEntry, deque[float]] = {entry: deque() for entry in graph.nodes}
    status = 0
    threads = network_threads(graph)
    setup = partial(_node_process_setup, os.getpid(), _prctl())

    def start(entry: NodeEntry) -> subprocess.Popen[bytes]:
        cmd = [sys.executable, "-m", "surround_reid_ros", "node", entry.type, "--name", entry.name,
               "--namespace", entry.namespace, "--params", str(graph.params_file)]
        if use_sim_time:
            cmd.append("--use-sim-time")
        if entry.fqn in threads:
            cmd += ["--ros-args", "-p", f"threads:={threads[entry.fqn]}"]
        return subprocess.Popen(cmd, env=dict(os.environ), preexec_fn=setup)

    try:
        for entry in graph.nodes:
            procs[entry] = start(entry)
        _log(f"graph up: {len(procs)} node process(es): "
             + ", ".join(f"{e.fqn} (pid {p.pid})" for e, p in procs.items())
             + (f"; torch threads {', '.join(f'{n}: {k}' for n, k in threads.items())} "
                f"({usable_cpus()} CPUs shared; a params file's threads is kept)" if threads else ""))
        while not stop.is_set():
            for entry, proc in procs.items():
                code = proc.poll()
                if code is None:
                    continue
                what = f"node {entry.fqn} (pid {proc.pid}) {_describe_exit(code)}"
                now = time.monotonic()
                recent = deaths[entry]
                recent.append(now)
                while now - recent[0] > RESPAWN_WINDOW_S:
                    recent.popleft()
                if len(recent) <= respawn:
                    _log(f"{what}; respawning it in {RESPAWN_DELAY_S:.0f} s ({len(recent)} of {respawn} within "
                         f"{RESPAWN_WINDOW_S:.0f} s)")
                    if stop.wait(RESPAWN_DELAY_S):
                        break
                    procs[entry] = start(entry)
                    _log(f"node {entry.fqn} respawned (pid {procs[entry].pid})")
                    break  # procs changed: look again
                if respawn:
                    what += f", dead {len(recent)} times within {RESPAWN_WINDOW_S:.0f} s (a crash loop)"
                _log(f"{what}; stopping the graph")
                status = code if code > 0 else 1
                break
            if status:
                break
            stop.wait(0.1)
    finally:
        deadline = time.monotonic() + grace_s
        while time.monotonic() < deadline and any(p.poll() is None for p in procs.values()):
            for proc in procs.values():
                if proc.poll() is None:
                    proc.send_signal(signal.SIGINT)
            time.sleep(0.25)
        for entry, proc in procs.items():
            if proc.poll() is None:
                _log(f"node {entry.fqn} did not stop within {grace_s:.0f} s; killing it")
                proc.kill()
                proc.wait()
    if status == 0:
        _log("stopped")
    return status


def parameter_help(cls: type) -> str:
    """The node's ROS parameters, for --help."""
    from surround_reid_ros.ros.nodes.base import BASE_PARAMETERS

    specs = BASE_PARAMETERS + tuple(getattr(cls, "PARAMETERS", ()))
    lines = ["ROS parameters (set them in the params file or with --ros-args -p name:=value):"]
    for spec in specs:
        limits = "".join(f", {k} {v}" for k, v in (("min", spec.min), ("max", spec.max)) if v is not None)
        lines.append(f"  {spec.name} ({spec.type_name}, default {spec.default!r}{limits}): {spec.description}")
    return "\n".join(lines)


def _graph_peers(params: Path | None, entry: NodeEntry) -> list[str]:
    """The other nodes of the graph in ``params`` (launch --processes passes the graph file), whose
    last messages this node waits for when it stops; none for a params file that names no graph."""
    if params is None:
        return []
    try:
        graph = load_graph(params)
    except UserError:
        return []
    return [e.fqn for e in graph.nodes if e.fqn != entry.fqn]


def run_single_node(node_type: str, argv: Sequence[str] | None = None) -> int:
    """Run one node until Ctrl-C / SIGTERM (``surround-reid node`` and ``ros2 run``)."""
    import argparse

    try:
        cls = resolve(node_type)
    except LookupError as exc:
        raise UserError(str(exc)) from None
    parser = argparse.ArgumentParser(
        prog=f"surround-reid node {node_type}", allow_abbrev=False,
        description=f"Run one {node_type} node until Ctrl-C or SIGTERM.\n\n{(cls.__doc__ or '').strip()}",
        epilog=parameter_help(cls), formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--name", default=node_type, help="node name (default: the node type)")
    parser.add_argument("--namespace", default="/surround_reid", help="node namespace")
    parser.add_argument("--params", type=Path, help="ROS 2 params file")
    parser.add_argument("--use-sim-time", action="store_true", help="follow /clock")
    args, extra = parser.parse_known_args(argv)
    before_ros = extra[:extra.index("--ros-args")] if "--ros-args" in extra else extra
    if before_ros:
        parser.error(f"unrecognized arguments: {' '.join(before_ros)} (ROS arguments go after --ros-args)")
    stop = StopFlag()
    stop.install()
    entry = NodeEntry(name=args.name, type=node_type, namespace=args.namespace)
    if args.params is not None:
        load_params_yaml(args.params)  # a clear line for a missing, binary or invalid file, before rclpy's
    rargs = ros_args(args.params, args.use_sim_time) + [a for a in extra if a != "--ros-args"]
    with ros_context(rargs):
        node = create_node(entry)
        node.get_logger().info("ready")
        try:
            status = _spin([node], stop, ending="the node process exits", peers=_graph_peers(args.params, entry))
        finally:
            node.destroy_node()
    return status
