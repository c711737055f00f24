"""What starting the graph of a params file needs beyond reading it (``pipeline.graph_file``): one
executable per node, the torch threads of each, the parameters the nodes must share.

"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from surround_reid_ros.pipeline.graph_file import GraphSpec, NodeEntry, load_params_yaml


@dataclass(frozen=True)
class ExecutableSpec:
    """How a ROS install starts one node (what launch/surround_reid.launch.py hands launch_ros)."""

    executable: str
    arguments: tuple[str, ...]
    name: str
    namespace: str


def executables(graph: GraphSpec) -> list[ExecutableSpec]:
    """One entry per node: its own console script for registry types, else ``surround-reid node``.

    Kept beside ``surround-reid launch --processes`` so that both start the same processes.
    """
    from surround_reid_ros.ros.nodes.registry import NODE_TYPES

    specs = []
    for entry in graph.nodes:
        if entry.type in NODE_TYPES:
            specs.append(ExecutableSpec(entry.type, (), entry.name, entry.namespace))
        else:
            specs.append(ExecutableSpec("surround-reid", ("node", entry.type), entry.name, entry.namespace))
    return specs


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity mask: a cpuset or ``taskset`` counts), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # no affinity call on this platform
        return max(1, os.cpu_count() or 1)


def network_threads(graph: GraphSpec, cpus: int | None = None) -> dict[str, int]:
    """Torch threads per node (by fully qualified name) for the graph as one process per node:
    the machine's CPUs shared among the nodes that run a network (a ``threads`` parameter), at
    least 1 each, for those whose params file leaves ``threads`` unset.

    In one process the nodes share torch's one thread pool; in a process each, every network
    node's default of 2 threads would put 8 threads on a 2-CPU machine, and the graph then kept
    up with 41 % of the frames at 18 frames per second against 96 % with 1 each (README, "Speed
    of the whole graph")."""
    from surround_reid_ros.ros.nodes.registry import NETWORK_NODE_TYPES, NODE_TYPES, resolve

    def runs_network(entry: NodeEntry) -> bool:
        if entry.type in NODE_TYPES:
            return entry.type in NETWORK_NODE_TYPES
        try:
            return any(spec.name == "threads" for spec in getattr(resolve(entry.type), "PARAMETERS", ()))
        except LookupError:
            return False

    networks = [e for e in graph.nodes if runs_network(e)]
    if not networks:
        return {}
    data = load_params_yaml(graph.params_file)

    def sets_threads(entry: NodeEntry) -> bool:
        return "threads" in data.node_parameters(entry.fqn)

    share = max(1, (cpus or usable_cpus()) // len(networks))
    return {e.fqn: share for e in networks if not sets_threads(e)}


SHARED_PARAMETERS = ("rig_file",)  # what every node that takes them must be given alike


def shared_parameter_conflicts(graph: GraphSpec) -> list[str]:
    """Parameters that several nodes of the graph take and must agree on (the rig the fusion
    projects with and the one the sensor monitor checks camera_info against), where the params
    file gives them different values: one line each, naming every node's value."""
    from surround_reid_ros.ros.nodes.registry import NODE_TYPES, RIG_NODE_TYPES, resolve

    data = load_params_yaml(graph.params_file)
    known = {"rig_file": RIG_NODE_TYPES}  # the registry's, without importing them (launch --processes stays light)

    def default_of(node_type: str, name: str) -> tuple[bool, object]:
        """(whether the node type takes the parameter, its default)."""
        if node_type in NODE_TYPES and name in known:
            return node_type in known[name], ""
        try:
            spec = next((s for s in getattr(resolve(node_type), "PARAMETERS", ()) if s.name == name), None)
        except LookupError:
            return False, None
        return spec is not None, spec.default if spec is not None else None

    lines = []
    for name in SHARED_PARAMETERS:
        values: dict[str, object] = {}
        for entry in graph.nodes:
            takes, default = default_of(entry.type, name)
            value = data.node_parameters(entry.fqn).get(name, default)
            if not takes or not isinstance(value, str):  # a value of the wrong type: the node itself says so
                continue
            try:
                values[entry.fqn] = str(Path(value).resolve()) if value else value
            except (ValueError, OSError):  # a path that cannot be (a NUL byte): compared as written
                values[entry.fqn] = value
        if len(set(map(repr, values.values()))) > 1:
            said = ", ".join(f"{node} {value!r}" if value != "" else f"{node} '' (the shipped default)"
                             for node, value in values.items())
            lines.append(f"params file {graph.params_file}: the nodes do not agree on {name}: {said}")
    return lines
