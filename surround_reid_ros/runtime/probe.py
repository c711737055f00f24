"""What a running graph reads, as its nodes tell on /diagnostics.

Every node publishes one status per input (``<node>: input <topic>``) once it is built and
spinning, so a probe that has heard from every node of the graph file knows that their
subscriptions exist and how many readers each topic has: a replay then waits for exactly those
(``PlayOptions.subscribers``), whatever the params file starts. Which of those topics the graph
also publishes (a bag recorded with everything holds the trackers' tracklets too) the DDS graph
tells: a replay must not feed those back.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable

from rclpy.node import Node

from surround_reid_ros.io.qos import reliable_qos
from surround_reid_ros.io.topics import DIAGNOSTICS_TOPIC


class GraphInputs:
    """Subscribes ``node`` to /diagnostics and collects, per graph node (fully qualified names
    ``nodes``), the topics it reads; the callbacks run wherever ``node`` is spun."""

    def __init__(self, node: Node, nodes: Iterable[str]) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        self.node = node
        self.nodes = set(nodes)
        self._inputs: dict[str, set[str]] = {}
        self._lock = threading.Lock()
        self.subscription = node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics,
                                                     reliable_qos(100))

    def _on_diagnostics(self, msg: object) -> None:
        with self._lock:
            for status in msg.status:
                name, _, what = status.name.partition(": ")
                if name in self.nodes:
                    topics = self._inputs.setdefault(name, set())
                    if what.startswith("input "):
                        topics.add(what[len("input "):])

    def complete(self) -> bool:
        """Whether every node of the graph has reported (so it is built and spinning)."""
        with self._lock:
            return len(self._inputs) == len(self.nodes)

    def missing(self) -> list[str]:
        with self._lock:
            return sorted(self.nodes - set(self._inputs))

    def readers(self, topics: Iterable[str]) -> dict[str, int]:
        """How many of the graph's nodes read each of ``topics``."""
        with self._lock:
            return {t: sum(t in inputs for inputs in self._inputs.values()) for t in topics}

    def writers(self, topics: Iterable[str]) -> dict[str, list[str]]:
        """The graph's nodes that publish each of ``topics`` (only topics with one), from the DDS
        graph: a node's publishers are made before its first report, so once ``complete()`` they
        are known."""
        found: dict[str, list[str]] = {}
        for topic in topics:
            names = sorted({_fqn(info.node_namespace, info.node_name)
                            for info in self.node.get_publishers_info_by_topic(topic)} & self.nodes)
            if names:
                found[topic] = names
        return found


def _fqn(namespace: str, name: str) -> str:
    return f"{namespace.rstrip('/')}/{name}"
