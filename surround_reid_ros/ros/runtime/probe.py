"""What a running graph reads, as its nodes tell on /diagnostics.

Every node publishes one status per input (``<node>: input <topic>``) once it is built and
spinning, so a probe that has heard from every node of the graph file knows that their
subscriptions exist and how many readers each topic has: a replay then waits for exactly those
(``PlayOptions.subscribers``), whatever the params file starts. Which of those topics the graph
also publishes (a bag recorded with everything holds the trackers' tracklets too) the DDS graph
tells: a replay must not feed those back.

A publisher sees a subscription matched before the subscription has matched it: data sent in
between is lost to a best-effort reader (the images, under sensor-data QoS), so a replay that
starts as soon as its publishers count their readers can lose its first frames. Each input status
also says how many publishers the input has matched (``publishers``, the reader's side), and
``reader_side``, taken before the replay's publishers are made, gives the wait (the player's
``before_start``) until every reader of the replayed topics has reported one more.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Iterable

from rclpy.node import Node

from surround_reid_ros.ros.qos import reliable_qos
from surround_reid_ros.ros.topics import DIAGNOSTICS_TOPIC


class GraphInputs:
    """Subscribes ``node`` to /diagnostics and collects, per graph node (fully qualified names
    ``nodes``; None: every node that reports), the topics it reads; the callbacks run wherever
    ``node`` is spun."""

    def __init__(self, node: Node, nodes: Iterable[str] | None) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        self.node = node
        self.nodes = set(nodes) if nodes is not None else None
        self._inputs: dict[str, set[str]] = {}
        self._publishers: dict[tuple[str, str], tuple[int, float]] = {}  # (node, topic) -> (matched, reported at)
        self._lock = threading.Lock()
        self.subscription = node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics,
                                                     reliable_qos(100))

    def _on_diagnostics(self, msg: object) -> None:
        with self._lock:
            for status in msg.status:
                name, _, what = status.name.partition(": ")
                if self.nodes is None or name in self.nodes:
                    topics = self._inputs.setdefault(name, set())
                    if what.startswith("input "):
                        topic = what[len("input "):]
                        topics.add(topic)
                        matched = next((kv.value for kv in status.values if kv.key == "publishers"), None)
                        if matched is not None:
                            self._publishers[(name, topic)] = (int(matched), time.monotonic())

    def complete(self) -> bool:
        """Whether every node of the graph has reported (so it is built and spinning)."""
        with self._lock:
            return self.nodes is not None and len(self._inputs) == len(self.nodes)

    def missing(self) -> list[str]:
        with self._lock:
            return sorted((self.nodes or set()) - set(self._inputs))

    def readers(self, topics: Iterable[str]) -> dict[str, int]:
        """How many of the graph's nodes read each of ``topics``."""
        with self._lock:
            return {t: sum(t in inputs for inputs in self._inputs.values()) for t in topics}

    def publishers(self, topics: Iterable[str] | None = None) -> dict[tuple[str, str], int]:
        """Per (node, topic) of the graph's readers of ``topics`` (None: of every topic): the
        publishers the input has matched, as last reported (0 before any report)."""
        wanted = set(topics) if topics is not None else None
        with self._lock:
            return {(n, t): self._publishers.get((n, t), (0, 0.0))[0]
                    for n, inputs in self._inputs.items() for t in inputs if wanted is None or t in wanted}

    def wait_for_publishers(self, before: dict[tuple[str, str], int], since: float, timeout_s: float,
                            should_stop: Callable[[], bool] = lambda: False) -> list[str]:
        """Wait until every (node, topic) of ``before`` has reported, after ``since`` (monotonic
        seconds), more matched publishers than ``before`` says; the ones still short at the
        timeout, as ``node: topic``."""
        deadline = time.monotonic() + timeout_s
        while True:
            with self._lock:
                short = [f"{n}: {t}" for (n, t), count in sorted(before.items())
                         if not (self._publishers.get((n, t), (0, 0.0))[1] > since
                                 and self._publishers[(n, t)][0] > count)]
            if not short or time.monotonic() > deadline or should_stop():
                return short
            time.sleep(0.05)

    def reader_side(self, who: str, should_stop: Callable[[], bool] = lambda: False,
                    timeout_s: float = 30.0) -> Callable[[Iterable[str]], None]:
        """Call before the replay's publishers are made: the counts now, and the wait for the
        ``BagPlayer.play`` ``before_start`` hook, which gives it the topics played; a line on
        stderr names the inputs still short after ``timeout_s``."""
        known, since = self.publishers(), time.monotonic()

        def wait(topics: Iterable[str]) -> None:
            played = set(topics)
            before = {key: n for key, n in known.items() if key[1] in played}
            short = self.wait_for_publishers(before, since, timeout_s, should_stop)
            if short and not should_stop():
                print(f"{who}: after {timeout_s:.0f} s these inputs still report no publisher of the replay: "
                      f"{', '.join(short)}; replaying anyway", file=sys.stderr)

        return wait

    def writers(self, topics: Iterable[str]) -> dict[str, list[str]]:
        """The graph's nodes that publish each of ``topics`` (only topics with one), from the DDS
        graph: a node's publishers are made before its first report, so once ``complete()`` they
        are known."""
        found: dict[str, list[str]] = {}
        with self._lock:
            graph = self.nodes if self.nodes is not None else set(self._inputs)
        for topic in topics:
            names = sorted({_fqn(info.node_namespace, info.node_name)
                            for info in self.node.get_publishers_info_by_topic(topic)} & graph)
            if names:
                found[topic] = names
        return found


def _fqn(namespace: str, name: str) -> str:
    return f"{namespace.rstrip('/')}/{name}"
